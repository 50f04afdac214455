"""The manual's Safety promises of the trust work, as written there (docs/safety.md, and the
config reference for the keys)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from armctl.config import loader as config
from armctl.errors import JointLimitError
from armctl.plan.joints import Joint, JointMap
from tests.support.trust import PLANAR2, ROOT, SO101, error_lines, run

SAFETY = (ROOT / "docs" / "safety.md").read_text(encoding="utf-8")
CONFIG_REF = (ROOT / "docs" / "config-reference.md").read_text(encoding="utf-8")


def test_the_workspace_refusal_in_the_readme_is_what_armctl_prints() -> None:
    block = SAFETY[SAFETY.index("## Workspace"):SAFETY.index("## Calibration gate")]
    shown = re.search(r"```text\n(.*?)\n```", block, re.S)
    assert shown is not None
    res = run("--config", str(SO101), "--dry-run", "move-to-xy", "200", "0", "--z", "-80")
    assert res.exit_code == 4
    assert error_lines(res) == [shown.group(1)]


def test_the_precision_example_in_the_readme() -> None:
    j = Joint("x", 1, 2048, 1, 4096.0, math.radians(-105.5), math.radians(105.5), 0, 4095)
    try:
        JointMap([j]).check(np.array([math.radians(-105.52)]))
    except JointLimitError as exc:
        assert "-105.52 deg, outside its range -105.50..105.50 deg" in exc.message
        assert "-105.52 deg, outside its range -105.50..105.50 deg" in SAFETY
    else:
        raise AssertionError("not refused")


def test_the_readme_toml_workspace_and_motion_keys_load(tmp_path: Path) -> None:
    block = CONFIG_REF
    toml = block[block.index("```toml\n") + 8:block.index("```", block.index("```toml\n") + 8)]
    motion = toml[toml.index("[motion]"):toml.index("[workspace]")]
    workspace = toml[toml.index("[workspace]"):toml.index("[[joints]]")]
    text = PLANAR2.read_text()
    start, end = text.index("[motion]"), text.index("[[joints]]")
    p = tmp_path / "readme.toml"
    p.write_text(text[:start] + motion + workspace + text[end:])
    cfg = config.load(p)
    assert cfg.workspace is not None and cfg.workspace.floor == -0.05
    assert [k.name for k in cfg.workspace.keep_out] == ["camera mount", "post"]
    assert abs(math.degrees(cfg.motion.rest_pose["elbow"]) - 149.0) < 1e-9
    assert abs(math.degrees(cfg.motion.jog_step_max) - 10.0) < 1e-9


def test_a_gripper_keeps_no_margin_by_default() -> None:
    cfg = config.load(SO101)
    g = cfg.gripper
    assert g is not None and g.margin_rad == 0.0
    assert cfg.joint("elbow_flex").margin_rad == math.radians(1.0)
