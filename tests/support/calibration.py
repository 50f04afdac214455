"""A hand and a voice for the calibration flow: turns the emulated servos between samples the way a
person would (torque off), and answers questions from a script."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from armctl.arm.connect import make_bus
from armctl.calibration.flow import SUPPORT
from armctl.config import loader as config

Moves = list[dict[int, int]]  # each dict: servo id -> ticks to turn by hand, then one sample

ROOT = Path(__file__).resolve().parents[2]


class ScriptedOperator:
    """``waits``: one list of moves per Enter prompt (in order); ``answers``: confirmations."""

    def __init__(self, bus: Any, waits: Iterable[Moves], answers: Iterable[bool] = (),
                 interrupt_at: int | None = None) -> None:
        self.bus = bus
        self.waits = list(waits)
        self.answers = list(answers)
        self.interrupt_at = interrupt_at
        self.said: list[str] = []
        self.prompts: list[str] = []
        self.support_prompts: list[str] = []
        self.questions: list[str] = []

    def say(self, text: str) -> None:
        self.said.append(text)

    def confirm(self, question: str) -> bool:
        self.questions.append(question)
        assert self.answers, f"unexpected question: {question}"
        return self.answers.pop(0)

    def wait_for_enter(self, prompt: str, sample: Callable[[], str]) -> None:
        if prompt.endswith(SUPPORT):  # "support the arm" before torque goes off: just Enter
            self.support_prompts.append(prompt)
            sample()
            return
        self.prompts.append(prompt)
        if self.interrupt_at is not None and len(self.prompts) - 1 == self.interrupt_at:
            raise KeyboardInterrupt
        assert self.waits, f"unexpected prompt: {prompt}"
        sample()
        for move in self.waits.pop(0):
            for sid, delta in move.items():
                self.bus.sim.servos[sid].turn_by_hand(delta)
            sample()
        sample()


def sweep(sid: int, lo: int, hi: int, step: int = 150) -> Moves:
    """Moves that take servo ``sid`` from where it is by ``lo`` (negative) then to ``hi`` and back
    to the start, in steps well under half a turn."""
    out: Moves = []
    pos = 0
    for target in (lo, hi, 0):
        while pos != target:
            d = max(-step, min(step, target - pos))
            out.append({sid: d})
            pos += d
    return out


def open_sim(path: Path) -> tuple[config.ArmConfig, Any]:
    cfg = config.load(path)
    bus = make_bus(cfg, simulate=True)
    bus.open()
    return cfg, bus


#: the SO-101's [geometry] as shipped (its URDF), and as segments: for tests of the calibration's
#: mechanics in LeRobot's convention, where the URDF's limits (which bound a recorded range)
#: and its zero (which makes a LeRobot import complete) are not the subject
SO101_URDF_GEOMETRY = (
    '[geometry]\n'
    'urdf = "armctl:so101.urdf"      # shipped with armctl; your own: a path relative to '
    'this file\n'
    'base_frame = "mount"            # targets, the floor and the keep-outs are in this frame\n'
    'tip_frame = "gripperframe"      # the fixed jaw\'s tip: where move-to-xy puts the target'
)
SO101_SEGMENTS = "[geometry]\nshoulder_height_mm = 116.6\nsegments_mm = [116, 135, 100]"


def so101_segments(text: str) -> str:
    """An SO-101 config text with its geometry as segments instead of its URDF."""
    assert SO101_URDF_GEOMETRY in text
    return text.replace(SO101_URDF_GEOMETRY, SO101_SEGMENTS)
