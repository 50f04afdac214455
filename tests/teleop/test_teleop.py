"""Teleop on two simulated buses: a scripted hand moves the leader's emulated servos over virtual
time; what the follower does is read from its own wire's packet trace (goal writes decoded through
the config, not through the teleop code)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np
import pytest

from armctl.errors import BusError, CalibrationError, ConfigError
from armctl.teleop.loop import Teleop, TeleopMap, settings_for
from tests.support.teleop import Hand, follower_goals, pair, segment_so101, so101, wide_leader

CYCLE = 0.004  # s of virtual time per teleop cycle (a 250 Hz loop)


def run(tele: Teleop, clock: object, seconds: float,
        between: Callable[[float], None] | None = None, cycle: float = CYCLE) -> None:
    t_end = clock.now() + seconds  # type: ignore[attr-defined]
    while clock.now() < t_end:  # type: ignore[attr-defined]
        if between is not None:
            between(clock.now())  # type: ignore[attr-defined]
        tele.cycle()
        clock.advance(cycle)  # type: ignore[attr-defined]


def smooth(t: float) -> np.ndarray:
    """A slow hand: every joint a sine of 20 deg around 0 (gripper around 40), period 6 s."""
    w = 2 * math.pi * t / 6.0
    q = np.radians(20.0) * np.sin(w + np.arange(6) * 0.7)
    q[5] += math.radians(40)
    return q


def jerky(t: float) -> np.ndarray:
    """A hand that snaps between poses 40 deg apart every 1.2 s."""
    q = np.zeros(6)
    q[:5] = math.radians(20.0) * (1 if int(t / 1.2) % 2 else -1)
    q[5] = math.radians(40)
    return q


def expected(tele: Teleop, q_leader: np.ndarray) -> np.ndarray:
    return np.clip(tele.map(q_leader), tele.stream.lo, tele.stream.hi)


def check_limits(fa: object, goals: list[tuple[float, np.ndarray]]) -> None:
    """Every goal in range; no step above the cap; no step faster than the speed limit."""
    jm = fa.joints  # type: ignore[attr-defined]
    cap = fa.config.motion.max_step  # type: ignore[attr-defined]
    vmax = fa.vmax  # type: ignore[attr-defined]
    tick = jm.tick_step()
    half = 0.5 * tick + 1e-9  # a goal is whole ticks: an edge rounds to the nearest one
    for _, q in goals:
        assert np.all(q >= jm.lower - half) and np.all(q <= jm.upper + half)
    for (t0, q0), (t1, q1) in itertools.pairwise(goals):
        step = np.abs(q1 - q0)
        assert np.all(step <= cap + tick), step
        dt = min(t1 - t0, 1.0 / fa.config.motion.control_hz)  # type: ignore[attr-defined]
        assert np.all(step <= vmax * dt + 1.01 * tick), (step, vmax * dt)


@pytest.mark.parametrize("pipelined", [False, True], ids=["read", "asked-ahead"])
@pytest.mark.parametrize("path", [smooth, jerky], ids=["smooth", "jerky"])
def test_follower_tracks_the_leader_within_limits(path: Callable[[float], np.ndarray],
                                                  pipelined: bool) -> None:
    la, fa, clock = pair()
    with la, fa:
        hand = Hand(la, lambda t: path(t - t0))
        t0 = clock.now()
        tele = Teleop(la, fa, leader_hook=hand)
        tele.prepare()  # the planned approach move, then torque on and following
        # asked ahead: each reading requested as the last one is in, as on a real port, whose
        # replies take time (Bus.replies_take_time; the in-process emulator's do not)
        tele.reader.pipelined = pipelined
        approach_end = clock.now()
        fa.bus.sim.clear_trace()
        run(tele, clock, 4.0 if path is smooth else 5.0)
        goals = follower_goals(fa)
        assert len(goals) > 600
        check_limits(fa, goals)
        if path is smooth:
            # after the ramp, goals track the leader (at the moment it was read) closely
            errs = [np.max(np.abs(q - expected(tele, path(t - t0))))
                    for t, q in goals if t > approach_end + 1.0]
            assert math.degrees(max(errs)) < 2.0
        else:
            # a snap of the leader: the follower gets there along the ramp, not in a jump,
            # and is there well before the next snap
            checked = 0
            for k in range(1, 6):
                t_snap = t0 + 1.2 * k
                at = [q for t, q in goals if t_snap + 1.05 < t < t_snap + 1.15]
                if at:
                    err = np.max(np.abs(at[-1] - expected(tele, path(t_snap + 1.1 - t0))))
                    assert math.degrees(err) < 0.5
                    checked += 1
            assert checked >= 3
        # and the emulated follower servos really got there (present positions)
        final = fa.read_vector()
        assert math.degrees(np.max(np.abs(final - goals[-1][1]))) < 3.0


def test_approach_is_a_planned_move_before_following() -> None:
    la, fa, _clock = pair()
    with la, fa:
        pose = np.radians([30, -20, 25, 10, -40, 50])
        tele = Teleop(la, fa, leader_hook=Hand(la, lambda t: pose))
        tele.prepare()
        goals = follower_goals(fa)
        check_limits(fa, goals)
        assert len(goals) > 20  # a path, not a jump
        assert math.degrees(np.max(np.abs(goals[-1][1] - pose))) < 0.2
        # the leader's torque is off
        for sid in la.joints.ids:
            assert la.bus.sim.servo(sid).get("torque_enable") == 0


def test_saturation_holds_at_the_edge_and_says_why() -> None:
    la, fa, clock = pair(leader_cfg=wide_leader())
    with la, fa:
        elbow = fa.names.index("elbow_flex")
        target = np.zeros(6)
        target[5] = math.radians(40)

        def path(t: float) -> np.ndarray:
            q = target.copy()
            q[elbow] = math.radians(min(120.0, 40.0 * t))  # beyond the follower's 97
            return q

        t0 = clock.now()
        tele = Teleop(la, fa, leader_hook=Hand(la, lambda t: path(t - t0)))
        seen = []
        tele.on_status = seen.append
        tele.prepare()
        fa.bus.sim.clear_trace()
        run(tele, clock, 3.5)
        goals = follower_goals(fa)
        check_limits(fa, goals)
        edge = fa.joints.upper[elbow] - tele.settings.margin  # the usable range's edge
        half_tick = 0.5 * fa.joints.tick_step()[elbow]  # goals are whole ticks
        top = max(q[elbow] for _, q in goals)
        assert top <= edge + half_tick + 1e-9
        assert math.degrees(abs(edge - goals[-1][1][elbow])) < 0.1  # held at the edge
        held = [h for s in seen for h in s.held]
        assert held and held[-1].joint == "elbow_flex"
        assert "max" in str(held[-1]) and "margin" in str(held[-1])
        assert tele.summary().saturated.get("elbow_flex", 0) > 0


def test_silent_leader_holds_then_resumes() -> None:
    # no retries on the leader: each silent read costs its reply timeout in real time
    la, fa, clock = pair(so101(**{"baudrate = 1000000": "baudrate = 1000000\nretries = 0"}))
    with la, fa:
        t0 = clock.now()
        hand = Hand(la, lambda t: smooth(t - t0))
        tele = Teleop(la, fa, leader_hook=hand)
        tele.prepare()
        run(tele, clock, 1.5)
        # the hand snaps the leader 30 deg away and, a moment later, the leader falls silent:
        # the follower is then far from the last pose it read, still ramping toward it
        snap = smooth(clock.now() - t0) + np.radians([30, 0, 0, 0, 0, 0])
        hand.path = lambda t: snap
        run(tele, clock, 0.02)
        wire = la.bus.sim
        fa.bus.sim.clear_trace()
        t_mute = clock.now()
        for sid in la.joints.ids:
            wire.faults.mute(sid)
        # a silent read waits its reply timeout in real time: fewer, longer cycles meanwhile
        run(tele, clock, 0.4, cycle=0.02)
        t_unmute = clock.now()
        held_at = fa.read_vector()
        for sid in la.joints.ids:
            wire.faults.unmute(sid)
        hand.path = lambda t: smooth(t - t0)
        run(tele, clock, 1.6)
        goals = follower_goals(fa)
        timeout = tele.settings.leader_timeout
        silent = [t for t, _ in goals if t_mute + timeout + 0.02 < t < t_unmute]
        assert silent == []  # no goal written while the leader is silent ...
        assert math.degrees(abs(snap[0] - held_at[0])) > 10  # ... though it had not arrived
        assert tele.summary().holds == 1
        after = [(t, q) for t, q in goals if t >= t_unmute]
        assert len(after) > 250  # it resumed
        check_limits(fa, goals)
        late = [np.max(np.abs(q - expected(tele, smooth(t - t0)))) for t, q in after
                if t > t_unmute + 1.0]
        assert math.degrees(max(late)) < 2.0  # caught up and tracking again


def test_follower_fault_stops_and_names_the_servo() -> None:
    la, fa, clock = pair()
    with la, fa:
        tele = Teleop(la, fa, leader_hook=Hand(la, lambda t: smooth(t)))
        tele.prepare()
        run(tele, clock, 0.2)
        fa.bus.sim.faults.mute(3)
        with pytest.raises(BusError, match=r"servo 3.*elbow_flex"):
            run(tele, clock, 0.5)
        fa.bus.sim.clear_trace()
        with pytest.raises(BusError):  # the session is over: the next cycle refuses too
            tele.cycle()
        assert follower_goals(fa) == []  # and writes nothing


def test_uncalibrated_configs_are_refused() -> None:
    bad = so101(**{'kind = "yaw"': 'kind = "yaw"\nneeds_calibration = true'})
    for leader, follower in ((bad, so101()), (so101(), bad)):
        la, fa, _ = pair(leader, follower)
        with pytest.raises(CalibrationError, match="needing calibration"):
            Teleop(la, fa)


def test_mapping_renames_scales_offsets_and_maps_grippers() -> None:
    # a leader whose joints are named otherwise is not the SO-101's URDF: segments describe it
    leader = segment_so101(**{'name = "wrist_roll"': 'name = "wrist_rotate"',
                              "open_deg = 80": "open_deg = 90"})
    follower = so101(
        "[teleop]\nleader_timeout_ms = 250\n"
        "[teleop.joints.wrist_roll]\nleader = \"wrist_rotate\"\nscale = -1.0\n"
        "[teleop.joints.shoulder_pan]\noffset_deg = 10\n",
        **{"open_deg = 80\nclosed_deg = 0": "open_deg = 60\nclosed_deg = -5"},
    )
    s = settings_for(leader, follower)
    assert s.leader_timeout == pytest.approx(0.25)
    m = TeleopMap(leader, follower, s.links)
    q = np.radians([5, 6, 7, 8, 30, 90])  # leader: gripper open (90)
    out = np.degrees(m(q))
    assert out[0] == pytest.approx(15)
    assert out[1:4] == pytest.approx([6, 7, 8])
    assert out[4] == pytest.approx(-30)
    assert out[5] == pytest.approx(60)  # open to open
    q[5] = 0.0
    assert np.degrees(m(q))[5] == pytest.approx(-5)  # closed to closed


def test_a_follower_joint_without_a_leader_is_refused() -> None:
    leader = segment_so101(**{'name = "wrist_roll"': 'name = "wrist_rotate"'})
    with pytest.raises(ConfigError, match="no leader joint named 'wrist_roll'"):
        settings_for(leader, so101())
    with pytest.raises(ConfigError, match="unknown key"):
        settings_for(so101(), so101("[teleop]\nspeed = 3\n"))


def test_a_teleop_margin_holds_the_follower_further_inside() -> None:
    # [teleop] margin_deg = 5: the edge is the usable range (stop less range_margin_deg) less
    # 5 deg more, by the goals on the follower's wire
    la, fa, clock = pair(leader_cfg=wide_leader(), follower_cfg=so101("[teleop]\nmargin_deg = 5\n"))
    with la, fa:
        elbow = fa.names.index("elbow_flex")
        pose = np.zeros(6)
        pose[5] = math.radians(40)
        pose[elbow] = math.radians(120.0)  # beyond the follower's range
        tele = Teleop(la, fa, leader_hook=Hand(la, lambda t: pose))
        tele.prepare()
        run(tele, clock, 2.0)
        goals = follower_goals(fa)
        check_limits(fa, goals)
        edge = fa.joints.upper[elbow] - math.radians(5.0)
        half_tick = 0.5 * fa.joints.tick_step()[elbow]
        assert max(q[elbow] for _, q in goals) <= edge + half_tick + 1e-9
        assert math.degrees(abs(goals[-1][1][elbow] - edge)) < 0.1
        assert tele.status().held[0].joint == "elbow_flex"


def test_a_leader_port_gone_does_not_spin_the_loop() -> None:
    # the port vanished: every read fails at once. Without --hz the loop must still wait a
    # little between attempts (it spun a core at 100 %; on a virtual clock it never ended)
    la, fa, _clock = pair()
    with la, fa:
        tele = Teleop(la, fa, leader_hook=Hand(la, smooth))
        tele.prepare()
        calls = [0]

        def gone(ids: object) -> object:
            calls[0] += 1
            if calls[0] > 100_000:
                raise RuntimeError("the loop spins without waiting")  # fail, never hang
            raise BusError("port /dev/ttyACM1 vanished")

        la.bus.read_positions = gone  # type: ignore[method-assign]
        tele.prepare = lambda: None  # type: ignore[method-assign]  # already done above
        summary = tele.run(seconds=0.5)
        assert summary.holds == 1
        assert 50 <= calls[0] <= 1000  # about one attempt a millisecond


def test_hz_paces_the_goals_after_a_stall_without_a_burst() -> None:
    # a stalled cycle (a slow read, the machine busy) must not be made up for by a burst of
    # goals at once: --hz is the most goals a second, also right after
    la, fa, clock = pair()
    with la, fa:
        hand = Hand(la, smooth)
        stalled = [False]

        def hook(t: float) -> None:
            hand(t)
            if not stalled[0] and t > t_stall:
                stalled[0] = True
                clock.advance(0.5)

        tele = Teleop(la, fa, hz=100, leader_hook=hook)
        t_stall = clock.now() + 1e9
        tele.prepare()
        tele.prepare = lambda: None  # type: ignore[method-assign]
        fa.bus.sim.clear_trace()
        t_stall = clock.now() + 0.3
        tele.run(seconds=1.2)
        times = [t for t, _ in follower_goals(fa)]
        assert stalled[0] and len(times) > 50
        gaps = np.diff(times)
        assert gaps.min() >= 0.5 / 100, gaps.min()  # never two goals at once


def test_a_follower_fault_while_holding_for_a_silent_leader_stops_teleop() -> None:
    # the follower holds (no goals) while the leader is silent, but is still read back and
    # watched: a follower servo that stops answering then ends the session, naming it, without
    # waiting for the leader to come back
    la, fa, clock = pair()
    with la, fa:
        t_mute = [math.inf]
        real_read = la.bus.read_positions

        def leader_read(ids: object) -> object:
            if clock.now() >= t_mute[0]:
                raise BusError("no reply from the leader")  # silent from here on, at once
            return real_read(ids)  # type: ignore[arg-type]

        la.bus.read_positions = leader_read  # type: ignore[method-assign]

        def hook(t: float) -> None:
            if t >= t_mute[0] + 0.3:
                fa.bus.sim.faults.mute(3)

        tele = Teleop(la, fa, hz=250, leader_hook=hook)
        tele.prepare()
        tele.prepare = lambda: None  # type: ignore[method-assign]
        t_mute[0] = clock.now() + 0.2
        with pytest.raises(BusError, match=r"servo 3.*elbow_flex"):
            tele.run(seconds=3.0)
        assert tele.holding and clock.now() < t_mute[0] + 0.6  # found while holding


@pytest.mark.parametrize("cycle,fresh", [(0.004, False), (0.006, True)],
                         ids=["recent", "too-old"])
def test_a_reading_asked_ahead_is_used_only_while_recent(cycle: float, fresh: bool) -> None:
    from armctl.teleop.loop import PIPELINE_MAX_AGE

    la, fa, clock = pair()
    with la, fa:
        tele = Teleop(la, fa, leader_hook=Hand(la, smooth))
        tele.prepare()
        tele.reader.pipelined = True
        used = []
        for _ in range(40):
            t = clock.now()
            assert tele.cycle()
            used.append((t, tele.reader.t_read, tele.reader.ticks))
            clock.advance(cycle)
        assert (cycle > PIPELINE_MAX_AGE) == fresh
        jm = la.joints
        for t, t_read, ticks in used[2:]:
            # asked at the end of the cycle before, or (too old by now) read afresh
            assert t_read == pytest.approx(t if fresh else t - cycle)
            # and the reading is the leader where the hand had it when it was asked for
            want = jm.zero + jm.sign * jm.scale * smooth(t_read)
            assert ticks is not None
            got = np.array([ticks[sid] for sid in jm.ids], dtype=float)
            assert np.max(np.abs(got - np.round(want))) <= 1
