"""``replay`` and ``export-lerobot``: a recording (``armctl record``) played back within the
arm's limits, or written as a LeRobot dataset. The logic is in ``armctl.record.take`` and
``armctl.record.lerobot`` (LeRobot v3.0); this module checks the command line and the file
before any arm is opened, and reports."""

from __future__ import annotations

from pathlib import Path

import typer

from armctl.bounds import DATASET_FPS, REPLAY_SPEED
from armctl.cli.app import app, emit, state, user_errors
from armctl.cli.checks import bounded, plot_file
from armctl.cli.commands_dataset import replay_dataset
from armctl.cli.common import load_config
from armctl.cli.playback import play
from armctl.errors import UsageError
from armctl.record import take as recmod
from armctl.record.lerobot import export
from armctl.record.units import UNITS, default_units

#: replay's pace factor (--speed) and a dataset's frame rate (--fps), as the library checks them
SPEED_FACTOR = REPLAY_SPEED
FPS = DATASET_FPS


@app.command("replay")
@user_errors
def replay(
    ctx: typer.Context,
    file: Path = typer.Argument(..., help="A recording (CSV from armctl record), or a LeRobot "
                                "dataset directory with --episode."),
    speed: float = typer.Option(1.0, "--speed", help="Pace factor: 2 plays twice as fast, "
                                "0.5 at half (never beyond the joints' limits).",
                                callback=bounded("--speed", SPEED_FACTOR,
                                                 "1 plays at the recorded pace, 0.5 at half")),
    plot: Path | None = typer.Option(None, "--plot", help="Draw the replayed tip path to this "
                                     "PNG file (needs armctl[plot]).", callback=plot_file),
    episode: int | None = typer.Option(None, "--episode", help="A dataset's episode to replay "
                                       "(its actions, mapped back through the arm's "
                                       "calibration)."),
) -> None:
    """Play a recording back: a planned approach to its first pose, then the recording,
    re-timed within every joint's limits and checked whole before the first byte."""
    st = state(ctx)

    if file.is_dir() or episode is not None:
        if episode is None:
            raise UsageError("replaying a dataset needs --episode K",
                             hint="armctl replay DATASET --episode 0")
        replay_dataset(st, file, episode, speed, plot)
        return
    rec = recmod.load(file)  # a bad file is refused before any port is opened
    # so is a recording of another arm's joints, and an arm that may not move
    rec.check_replayable([j.name for j in load_config(st).joints])
    play(st, rec, str(file), speed, plot)


@app.command("export-lerobot")
@user_errors
def export_lerobot(
    ctx: typer.Context,
    files: list[Path] = typer.Argument(..., metavar="TAKE.csv... OUTDIR", help="Recordings "
                                       "(CSV from armctl record), one episode each, then the "
                                       "dataset directory (created, or added to)."),
    fps: int = typer.Option(30, "--fps", help="Frames per second of the dataset (each frame "
                            "takes the take's nearest sample).", callback=bounded("--fps", FPS)),
    task: str = typer.Option("teleoperated with armctl", "--task", help="The task, in words "
                             "(what a language-conditioned policy is told)."),
    robot_type: str | None = typer.Option(None, "--robot-type", help="LeRobot's robot type "
                                          "(so101_follower, so100_follower, koch_follower; its "
                                          "motor names are checked)."),
    units: str | None = typer.Option(None, "--units", help="range: LeRobot's RANGE_M100_100 "
                                     "(gripper RANGE_0_100); degrees: LeRobot's use_degrees; "
                                     "default: the robot type's LeRobot default "
                                     "(so10x_follower: degrees; else range)."),
) -> None:
    """Write takes as a LeRobot v3.0 dataset, in LeRobot's units from the arm's calibration
    (--config), for training a LeRobot policy. Needs pyarrow: pip install 'armctl[lerobot]'."""
    st = state(ctx)

    units = units or default_units(robot_type)
    if len(files) < 2:
        raise UsageError("export-lerobot needs at least one take and the dataset directory",
                         hint="armctl export-lerobot TAKE.csv [TAKE.csv...] OUTDIR")
    if units not in UNITS:
        raise UsageError(f"--units must be one of {', '.join(UNITS)}, not {units!r}")
    *takes, outdir = files
    cfg = load_config(st)
    info = export(takes, outdir, cfg=cfg, fps=fps, task=task, robot_type=robot_type,
                  units=units)  # type: ignore[arg-type]
    emit(st, info, f"wrote {len(info['episodes'])} episode(s) ({sum(info['frames'])} frames at "
         f"{fps} fps, {units} units) to the LeRobot v3.0 dataset {info['dataset']}: now "
         f"{info['total_episodes']} episode(s), {info['total_frames']} frames")
