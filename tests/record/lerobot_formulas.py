"""LeRobot's normalisation, transcribed for the tests from LeRobot's
``src/lerobot/motors/motors_bus.py`` (``MotorsBus._normalize`` / ``_unnormalize``), scalar
Python as there; none of armctl's code."""

from __future__ import annotations


def lr_normalize(val: int, mode: str, min_: int, max_: int, drive_mode: bool, max_res: int
                 ) -> float:
    bounded_val = min(max_, max(min_, val))
    if mode == "range_m100_100":
        norm = (((bounded_val - min_) / (max_ - min_)) * 200) - 100
        return -norm if drive_mode else norm
    if mode == "range_0_100":
        norm = ((bounded_val - min_) / (max_ - min_)) * 100
        return 100 - norm if drive_mode else norm
    mid = (min_ + max_) / 2
    return (val - mid) * 360 / max_res


def lr_unnormalize(val: float, mode: str, min_: int, max_: int, drive_mode: bool,
                   max_res: int) -> int:
    if mode == "range_m100_100":
        val = -val if drive_mode else val
        bounded_val = min(100.0, max(-100.0, val))
        return int(((bounded_val + 100) / 200) * (max_ - min_) + min_)
    if mode == "range_0_100":
        val = 100 - val if drive_mode else val
        bounded_val = min(100.0, max(0.0, val))
        return int((bounded_val / 100) * (max_ - min_) + min_)
    mid = (min_ + max_) / 2
    return int((val * max_res / 360) + mid)
