"""Benchmark armctl's IK side by side with ikpy (and roboticstoolbox's ik_LM if importable).

All solvers get the same seeded random targets (forward kinematics of random postures, so every
target is reachable). Success means the returned angles put the tip within 1e-9 m of the target,
checked with armctl's forward kinematics. Figures are medians per solve; ratios are X / armctl.

Run:
    python scripts/bench_ik.py [--quick]
    python scripts/bench_ik.py --urdf [--quick]   # only the URDF chains (SO-101, 6 joints)

To compare with another checkout in the same minutes, run this script with ``PYTHONPATH`` at
that checkout and at this one, alternately; the ``YawArm.ik`` row printed first is the load
gauge (38.4 us on the quiet 2026-12-16).
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

TOL = 1e-9
SEED = 20240601


def _median_us(fn: Callable[[int], Any], count: int, reps: int = 3) -> tuple[float, list[Any]]:
    """Time fn(i) for each i, per call; median over calls of the best of ``reps`` rounds."""
    best = np.full(count, np.inf)
    out: list[Any] = [None] * count
    for _ in range(reps):
        for i in range(count):
            t0 = time.perf_counter_ns()
            r = fn(i)
            dt = time.perf_counter_ns() - t0
            best[i] = min(best[i], dt)
            out[i] = r
    return float(np.median(best)) / 1e3, out


def _wall(fn: Callable[[], Any]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _errors(fk: Callable[[Any], np.ndarray], sols: list[Any], targets: np.ndarray) -> np.ndarray:
    err = np.full(len(sols), np.inf)
    for i, q in enumerate(sols):
        if q is not None:
            err[i] = float(np.linalg.norm(fk(q) - targets[i]))
    return err


def row(name: str, n: int, err: np.ndarray, us: float, ref_us: float | None = None) -> str:
    ok = float(np.mean(err <= TOL)) * 100
    finite = err[np.isfinite(err)]
    mx = float(finite.max()) if finite.size else math.nan
    ratio = "" if ref_us is None else f"{us / ref_us:8.1f}x"
    return f"  {name:<34} {n:>6} {ok:7.1f}% {mx:10.1e} {us:11.1f} {ratio}"


HEADER = (
    f"  {'solver':<34} {'n':>6} {'success':>8} {'max err m':>10} {'median us':>11} {'vs armctl':>9}"
)


def ikpy_planar(lengths: list[float]) -> Any:
    from ikpy.chain import Chain
    from ikpy.link import OriginLink, URDFLink

    links: list[Any] = [OriginLink()]
    offset = 0.0
    for i, length in enumerate(lengths):
        links.append(
            URDFLink(
                name=f"j{i}",
                origin_translation=np.array([offset, 0.0, 0.0]),
                origin_orientation=np.array([0.0, 0.0, 0.0]),
                rotation=np.array([0.0, 0.0, 1.0]),
            )
        )
        offset = length
    links.append(
        URDFLink(
            name="tip",
            origin_translation=np.array([offset, 0.0, 0.0]),
            origin_orientation=np.array([0.0, 0.0, 0.0]),
            joint_type="fixed",
        )
    )
    mask = [False] + [True] * len(lengths) + [False]
    return Chain(links, active_links_mask=mask)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer targets")
    ap.add_argument("--urdf", action="store_true", help="only the URDF chains (SO-101, 6-joint)")
    ap.add_argument("--closed-form-only", action="store_true",
                    help="with --urdf: stop after the SO-101 closed-form rows (the run's child "
                         "that times the interpreted modules)")
    args = ap.parse_args()
    if args.urdf:
        urdf_section(args.quick, args.closed_form_only)
        return
    n_single = 300 if args.quick else 2000
    n_ikpy = 50 if args.quick else 200

    # ikpy is imported before any timing: on import it may try a network request (a version check),
    # which must not count against it.
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import ikpy

        import armctl.kinematics as kin
    print(
        f"imports (ikpy {ikpy.__version__} + armctl.kinematics): {time.perf_counter() - t0:.2f} s,"
        " done before timing (ikpy may make a network request on import)"
    )
    try:
        import roboticstoolbox as rtb  # noqa: F401

        have_rtb = True
    except ImportError:
        have_rtb = False
    rng = np.random.default_rng(SEED)

    # --- 2 segments ------------------------------------------------------------------------------
    lengths = [0.3, 0.2]
    chain = kin.PlanarChain(lengths)
    q = rng.uniform(-math.pi, math.pi, (n_single, 2))
    targets = chain.fk_batch(q)
    cur = rng.uniform(-math.pi, math.pi, (n_single, 2))
    print("\n2-segment planar arm (0.3 + 0.2 m), random reachable targets")
    print(HEADER)
    us_a, sols = _median_us(lambda i: chain.ik(targets[i]), n_single)
    print(row("armctl ik (closed form)", n_single, _errors(chain.fk, sols, targets), us_a))
    us_c, sols = _median_us(lambda i: chain.ik(targets[i], cur[i]), n_single)
    print(
        row(
            "armctl ik, nearest to a current pose", n_single, _errors(chain.fk, sols, targets), us_c
        )
    )
    ik2 = ikpy_planar(lengths)

    def ikpy_solve(i: int, ch: Any = ik2) -> np.ndarray:
        t = targets[i]
        full = ch.inverse_kinematics(target_position=[t[0], t[1], 0.0])
        return np.asarray(full[1:-1])

    us_i, sols = _median_us(ikpy_solve, n_ikpy, reps=1)
    print(row("ikpy inverse_kinematics", n_ikpy, _errors(chain.fk, sols, targets), us_i, us_a))
    if have_rtb:
        print("  (roboticstoolbox importable: ik_LM not wired in this script yet)")
    else:
        print("  roboticstoolbox: not installed (ik_LM skipped)")

    # --- batch ------------------------------------------------------------------------------------
    nb = 100_000
    qb = rng.uniform(-math.pi, math.pi, (nb, 2))
    pb = chain.fk_batch(qb)
    lim_chain = kin.PlanarChain(lengths, [(-2.6, 2.6), (-2.6, 2.6)])
    print(f"\nbatch: {nb} two-segment targets in one call")
    for name, ch in (("no limits", chain), ("limits +-2.6 rad", lim_chain)):
        best = math.inf
        for _ in range(5):
            t0 = time.perf_counter()
            qs, ok = ch.ik_batch(pb)
            best = min(best, time.perf_counter() - t0)
        err = np.linalg.norm(ch.fk_batch(qs[ok]) - pb[ok], axis=1)
        print(
            f"  {name:<18} {best * 1e3:7.2f} ms  ({nb / best / 1e6:5.1f} M targets/s), "
            f"{ok.mean() * 100:5.1f}% within limits, max err {err.max():.1e} m"
        )

    # --- 3 segments -------------------------------------------------------------------------------
    l3 = [0.3, 0.2, 0.1]
    c3 = kin.PlanarChain(l3)
    q = rng.uniform(-math.pi, math.pi, (n_single, 3))
    t3 = c3.fk_batch(q)
    cur3 = rng.uniform(-math.pi, math.pi, (n_single, 3))
    print("\n3-segment planar arm (0.3 + 0.2 + 0.1 m), current pose unrelated to the target")
    print(HEADER)
    us3, sols = _median_us(lambda i: c3.ik(t3[i], cur3[i]), n_single)
    print(row("armctl exact, pitch free (default)", n_single, _errors(c3.fk, sols, t3), us3))
    usp, sols = _median_us(lambda i: c3.ik(t3[i], cur3[i], pitch=float(q[i].sum())), n_single)
    print(row("armctl exact, given pitch", n_single, _errors(c3.fk, sols, t3), usp))
    usb, sols = _median_us(lambda i: c3.ik(t3[i], cur3[i], method="blend"), n_single)
    print(row("armctl tutorial blend (approximate)", n_single, _errors(c3.fk, sols, t3), usb))
    ik3 = ikpy_planar(l3)

    def ikpy3(i: int) -> np.ndarray:
        t = t3[i]
        return np.asarray(ik3.inverse_kinematics(target_position=[t[0], t[1], 0.0])[1:-1])

    us_i3, sols = _median_us(ikpy3, n_ikpy, reps=1)
    print(row("ikpy inverse_kinematics", n_ikpy, _errors(c3.fk, sols, t3), us_i3, us3))

    # --- 5-joint yaw arm --------------------------------------------------------------------------
    lim5 = [(-2.0, 2.0), (-1.8, 1.8), (-1.7, 1.7), (-1.8, 1.8), (-2.8, 2.8)]
    arm = kin.YawArm([0.116, 0.135, 0.061], 0.12, lim5, wrist_roll=True)
    lo, hi = arm.limits[:, 0], arm.limits[:, 1]
    q5 = lo + rng.random((n_single, 5)) * (hi - lo)
    t5 = arm.fk_batch(q5)
    cur5 = lo + rng.random((n_single, 5)) * (hi - lo)
    print(
        "\n5-joint yaw arm (SO-101-like: yaw, shoulder, elbow, wrist pitch, roll; limits), "
        "position only, from an unrelated start"
    )
    print(HEADER)
    us5, sols = _median_us(lambda i: arm.ik(t5[i], cur5[i]), n_single)
    err5 = _errors(arm.fk, sols, t5)
    print(row("armctl YawArm.ik", n_single, err5, us5))
    p90 = []
    for i in range(n_single):
        t0 = time.perf_counter_ns()
        arm.ik(t5[i], cur5[i])
        p90.append(time.perf_counter_ns() - t0)
    print(
        f"  (single pass: median {np.median(p90) / 1e3:.1f} us, p90 "
        f"{np.percentile(p90, 90) / 1e3:.1f} us, max {max(p90) / 1e3:.0f} us; the slow rows "
        "search both yaws, or densely where limits leave only a narrow window)"
    )
    # the stream (arm.follow, teleop by tip): each target a small step from the last solution
    walk = [q5[0]]
    for _ in range(n_single - 1):
        walk.append(np.clip(walk[-1] + rng.normal(0.0, 0.002, 5), lo, hi))
    tw = arm.fk_batch(np.array(walk))
    seeds = [walk[0], *walk[:-1]]
    print("\n5-joint yaw arm, a stream: each target 0.002 rad per joint from the last solution")
    print(HEADER)
    us_s, sols_s = _median_us(lambda i: arm.ik(tw[i], seeds[i]), n_single)
    print(row("armctl YawArm.ik (seeded)", n_single, _errors(arm.fk, sols_s, tw), us_s))
    us_t, sols_t = _median_us(lambda i: arm.ik_track(tw[i], seeds[i]), n_single)
    print(row("armctl YawArm.ik_track", n_single, _errors(arm.fk, sols_t, tw), us_t, us_s))
    t0 = time.perf_counter()
    _, ok5 = arm.ik_batch(t5, cur5)
    dt = time.perf_counter() - t0
    print(f"  batch of {n_single}: {dt * 1e3:.1f} ms, {ok5.mean() * 100:.1f}% solved")

    # --- general N: DLS vs CCD --------------------------------------------------------------------
    print("\nN-segment chains, numeric solvers (limits +-2.5 rad, unrelated start)")
    print(HEADER)
    n_num = 100 if args.quick else 300
    for n in (4, 6):
        ln = list(np.linspace(0.25, 0.08, n))
        cn = kin.PlanarChain(ln, [(-2.5, 2.5)] * n)
        qn = rng.uniform(-2.5, 2.5, (n_num, n))
        tn = cn.fk_batch(qn)
        curn = rng.uniform(-2.5, 2.5, (n_num, n))
        res = {}
        for m in ("numeric", "ccd"):

            def solve(
                i: int, m: str = m, cn: Any = cn, tn: Any = tn, curn: Any = curn
            ) -> np.ndarray | None:
                try:
                    return cn.ik(tn[i], curn[i], method=m)
                except ValueError:
                    return None

            us, sols = _median_us(solve, n_num, reps=1)
            res[m] = us
            label = "armctl DLS (default)" if m == "numeric" else "armctl CCD"
            print(
                row(
                    f"{label}, {n} segments",
                    n_num,
                    _errors(cn.fk, sols, tn),
                    us,
                    None if m == "numeric" else res["numeric"],
                )
            )
        ikn = ikpy_planar(ln)

        def ikpyn(i: int, ch: Any = ikn, tn: Any = tn) -> np.ndarray:
            t = tn[i]
            return np.asarray(ch.inverse_kinematics(target_position=[t[0], t[1], 0.0])[1:-1])

        us, sols = _median_us(ikpyn, min(n_ikpy, n_num), reps=1)
        print(
            row(
                f"ikpy, {n} segments (no limits)",
                min(n_ikpy, n_num),
                _errors(cn.fk, sols, tn),
                us,
                res["numeric"],
            )
        )


    urdf_section(args.quick)


def _random_revolute_urdf(n: int, seed: int) -> str:
    """A 6-joint revolute chain with offsets and tilted axes (no closed form): the numeric case."""
    rng = np.random.default_rng(seed)
    out = ['<?xml version="1.0"?>', '<robot name="bench6">', '<link name="l0"/>']
    for i in range(n):
        out.append(f'<link name="l{i + 1}"/>')
        xyz = " ".join(f"{v:.6f}" for v in rng.uniform(-0.08, 0.08, 3) + np.array([0.0, 0.0, 0.06]))
        rpy = " ".join(f"{v:.6f}" for v in rng.uniform(-1.0, 1.0, 3))
        ax = rng.normal(size=3)
        ax /= np.linalg.norm(ax)
        out.append(f'<joint name="j{i}" type="revolute"><origin xyz="{xyz}" rpy="{rpy}"/>'
                   f'<parent link="l{i}"/><child link="l{i + 1}"/>'
                   f'<axis xyz="{ax[0]:.6f} {ax[1]:.6f} {ax[2]:.6f}"/>'
                   '<limit effort="1" velocity="1" lower="-2.5" upper="2.5"/></joint>')
    out.append(f'<link name="tip"/><joint name="tipj" type="fixed"><origin xyz="0.05 0 0"/>'
               f'<parent link="l{n}"/><child link="tip"/></joint></robot>')
    return "\n".join(out)


def _interpreted_rows(quick: bool) -> list[str]:
    """The SO-101 closed-form rows timed in a child process whose kinematics run as Python
    (``ARMCTL_NO_NATIVE=1``): the same seeded targets, in the same minutes as the compiled ones."""
    from armctl.kinematics import native

    cmd = [sys.executable, __file__, "--urdf", "--closed-form-only", *(["--quick"] * quick)]
    env = {**os.environ, native.ENV: "1"}
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
    return [ln for ln in out.splitlines() if ln.startswith(("  armctl ChainArm closed form",
                                                            "  armctl YawArm.ik"))]


def urdf_section(quick: bool, closed_only: bool = False) -> None:
    """Chains from URDFs: armctl's closed form (SO-101) and numeric solver (6 joints) beside
    ikpy (which loads URDFs) and a pinocchio CLIK loop (pinocchio has no IK of its own), on the
    same targets; success is the tip within 1e-9 m by armctl's FK (checked against pinocchio's
    to 1e-15 m in the tests)."""
    import tempfile
    from importlib import resources
    from pathlib import Path

    from armctl.errors import KinematicsError
    from armctl.kinematics import urdf
    from armctl.kinematics.serial import ChainArm

    def safe(fn: Callable[[int], Any]) -> Callable[[int], Any]:
        def run(i: int) -> Any:
            try:
                return fn(i)
            except KinematicsError:
                return None  # counted as a failure
        return run

    count = 200 if quick else 1000
    rng = np.random.default_rng(SEED)
    # the load gauge: the 5-joint yaw arm of the full run (38.4 us on a quiet day, 2026-12-16),
    # so that a figure taken on the shared machine can be read against a quiet one
    import armctl.kinematics as kin
    from armctl.kinematics import native

    lim5 = [(-2.0, 2.0), (-1.8, 1.8), (-1.7, 1.7), (-1.8, 1.8), (-2.8, 2.8)]
    yaw = kin.YawArm([0.116, 0.135, 0.061], 0.12, lim5, wrist_roll=True)
    ylo, yhi = yaw.limits[:, 0], yaw.limits[:, 1]
    yq = ylo + rng.random((count, 5)) * (yhi - ylo)
    yt = yaw.fk_batch(yq)
    yc = ylo + rng.random((count, 5)) * (yhi - ylo)
    us_y, sols = _median_us(lambda i: yaw.ik(yt[i], yc[i]), count)
    gauge = ("the load gauge" if not native.decision()[0] else
             "its pitch search runs compiled here, so the load gauge is the interpreted child's "
             "below")
    print(f"\n5-joint yaw arm (as in the full run), unrelated start: {gauge}")
    print(HEADER)
    print(row("armctl YawArm.ik", count, _errors(yaw.fk, sols, yt), us_y))
    text = resources.files("armctl").joinpath("data/so101.urdf").read_text(encoding="utf-8")
    so = ChainArm(urdf.parse(text).chain(None, "gripperframe"))
    lim = so.limits
    q_true = rng.uniform(lim[:, 0], lim[:, 1], (count, so.n))
    cur = rng.uniform(lim[:, 0], lim[:, 1], (count, so.n))
    cur[:, -1] = q_true[:, -1]  # the roll is the present one: a position target does not set it
    targets = so.fk_batch(q_true)
    print("\nSO-101 from its URDF (armctl:so101.urdf), jaw tip on random reachable targets,")
    print("present posture unrelated to the target; the single solve's modules: "
          f"{native.decision()[1]}")
    print(HEADER)
    us_c, sols = _median_us(safe(lambda i: so.ik(targets[i], cur[i])), count)
    print(row("armctl ChainArm closed form", count, _errors(so.fk, sols, targets), us_c))
    # the tool pitch given (what the planner asks along a line), single and batch
    pitches = np.array([so.tool_pitch(q) for q in q_true])
    us_p1, sols = _median_us(safe(lambda i: so.ik(targets[i], cur[i], pitch=float(pitches[i]))),
                             count)
    print(row("armctl ChainArm closed form, pitch given", count,
              _errors(so.fk, sols, targets), us_p1))
    if closed_only:
        return
    if native.decision()[0]:
        gauge, *rows = _interpreted_rows(quick)
        print(f"  the same, interpreted (ARMCTL_NO_NATIVE=1, a child process; its load gauge "
              f"{gauge.split()[-1]} us):")
        for ln in rows:
            print(ln.replace("closed form", "closed form (Python)", 1))
    # batches: forward kinematics is one numpy pass over all postures (the fused chain, one
    # column per quantity); ik_batch is numpy over the targets for the closed form
    # (``serial_batch``), the rows it cannot settle solved one by one
    qb = rng.uniform(lim[:, 0], lim[:, 1], (100_000, so.n))
    t_fk = min(_wall(lambda: so.fk_batch(qb)) for _ in range(5))
    t_ik = min(_wall(lambda: so.ik_batch(targets, cur)) for _ in range(3))
    t_ikp = min(_wall(lambda: so.ik_batch(targets, cur, pitch=pitches)) for _ in range(3))
    one = safe(lambda i: so.ik(targets[i], cur[i]))
    t_one = min(_wall(lambda: [one(i) for i in range(count)]) for _ in range(2))
    qbat, okb = so.ik_batch(targets, cur)
    errb = np.linalg.norm(so.fk_batch(qbat[okb]) - targets[okb], axis=1)
    print(f"  batch: fk_batch of {len(qb)} postures {t_fk * 1e3:.1f} ms "
          f"({t_fk / len(qb) * 1e6:.2f} us each); ik_batch of {count} targets "
          f"{t_ik * 1e3:.1f} ms ({t_ik / count * 1e6:.1f} us each, {okb.mean() * 100:.1f}% "
          f"solved, max err {errb.max():.1e} m); with the pitch given {t_ikp * 1e3:.1f} ms "
          f"({t_ikp / count * 1e6:.1f} us each)")
    print(f"  (the same {count} targets solved one by one with ik: {t_one * 1e3:.1f} ms, "
          f"{t_one / count * 1e6:.1f} us each on average: rows that fall through to the numeric "
          "solver weigh on both totals, not on the median)")
    n_num = max(50, count // 5)
    us_n, sols = _median_us(safe(lambda i: so.ik(targets[i], cur[i], method="numeric")),
                             n_num, 1)
    print(row("armctl ChainArm numeric (DLS)", n_num, _errors(so.fk, sols[:n_num],
                                                              targets[:n_num]), us_n, us_c))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "so101.urdf"
        path.write_text(text)
        try:
            import ikpy.chain

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ik_chain = ikpy.chain.Chain.from_urdf_file(str(path), base_elements=["mount"])
            mask = [lk.name in so.names for lk in ik_chain.links]
            ik_chain.active_links_mask = np.array(mask)

            def ikpy_solve(i: int) -> np.ndarray:
                full = np.zeros(len(ik_chain.links))
                full[np.array(mask)] = cur[i]
                out = ik_chain.inverse_kinematics(targets[i], initial_position=full)
                return np.asarray(out)[np.array(mask)]

            n_ik = min(count, 100)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                us_i, sols = _median_us(ikpy_solve, n_ik, 1)
            print(row("ikpy inverse_kinematics", n_ik, _errors(so.fk, sols, targets[:n_ik]),
                      us_i, us_c))
        except ImportError:
            print("  ikpy: not installed (pip install -e '.[bench]')")
        try:
            import pinocchio as pin

            model = pin.buildModelFromUrdf(str(path))
            data = model.createData()
            fid = model.getFrameId("gripperframe")
            idx = [model.idx_qs[model.getJointId(nm)] for nm in so.names]

            def pin_solve(i: int) -> np.ndarray:
                q = np.zeros(model.nq)
                q[idx] = cur[i]
                for _ in range(100):
                    pin.framesForwardKinematics(model, data, q)
                    err = targets[i] - data.oMf[fid].translation
                    if err @ err < TOL * TOL:
                        break
                    jac = pin.computeFrameJacobian(model, data, q, fid,
                                                   pin.LOCAL_WORLD_ALIGNED)[:3]
                    dq = jac.T @ np.linalg.solve(jac @ jac.T + 1e-12 * np.eye(3), err)
                    q = np.clip(q + dq, model.lowerPositionLimit, model.upperPositionLimit)
                return q[idx]

            us_p, sols = _median_us(pin_solve, n_num, 1)
            print(row("pinocchio CLIK (damped pseudo-inverse)", n_num,
                      _errors(so.fk, sols, targets[:n_num]), us_p, us_c))
        except ImportError:
            print("  pinocchio: not installed (pip install pin)")

    six = ChainArm(urdf.parse(_random_revolute_urdf(6, 7)).chain(None, "tip"))
    q6 = rng.uniform(-2.4, 2.4, (n_num, 6))
    t6 = six.fk_batch(q6)
    c6 = np.clip(q6 + rng.normal(0, 0.6, q6.shape), -2.5, 2.5)
    print("\n6-joint revolute chain (tilted axes, offsets: no closed form), start 0.6 rad off")
    print(HEADER)
    us6, sols = _median_us(safe(lambda i: six.ik(t6[i], c6[i])), n_num, 1)
    print(row("armctl ChainArm numeric (DLS)", n_num, _errors(six.fk, sols, t6), us6))
    c6r = rng.uniform(-2.5, 2.5, q6.shape)
    us6r, sols = _median_us(safe(lambda i: six.ik(t6[i], c6r[i])), n_num, 1)
    print(row("  ... start unrelated (seeds)", n_num, _errors(six.fk, sols, t6), us6r, us6))


if __name__ == "__main__":
    main()
