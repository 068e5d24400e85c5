"""``swarmnav view``: a run as an interactive replay, one self-contained HTML file; ``swarmnav
export``: the same run as a ROS 2 bag in MCAP."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from swarmnav.cli.app import app, check_out_file, fail, say

#: The page ``swarmnav view`` and ``swarmnav run --view`` write in the run folder.
VIEW_FILE = "view.html"


def open_in_browser(path: Path) -> None:
    """Open ``path`` in the user's web browser (a warning if none can be started)."""
    import warnings
    import webbrowser

    if not webbrowser.open(path.resolve().as_uri()):
        warnings.warn(f"no web browser could be started: open {path} yourself", stacklevel=2)


@app.command()
def view(
    run_dir: Annotated[str, typer.Argument(help="A run folder (written by swarmnav run).")],
    out_file: Annotated[
        str | None, typer.Option("--out", help="The page to write (default: RUN_DIR/view.html).")
    ] = None,
    open_: Annotated[bool, typer.Option("--open", help="Open the page in a browser.")] = False,
) -> None:
    """Write an interactive replay of a run: one HTML file that needs no server or network."""
    from swarmnav.viz.viewer import RunFolderError, load_run, write_viewer

    folder = _run_folder(run_dir)
    out = check_out_file(out_file if out_file is not None else folder / VIEW_FILE, "--out")
    try:
        run = load_run(folder)
    except RunFolderError as exc:
        fail(f"RUN_DIR: {exc}")
    write_viewer(run, out)
    say(f"replay in {out} ({out.stat().st_size / 1e6:.1f} MB)")
    if open_:
        open_in_browser(out)


def _run_folder(run_dir: str) -> Path:
    """``RUN_DIR`` checked as a run folder, or the one-line error naming what is wrong."""
    from swarmnav.viz.viewer import RunFolderError, check_run_folder

    if not run_dir.strip():
        fail("RUN_DIR: give a run folder, not an empty name")
    try:
        return check_run_folder(run_dir)
    except RunFolderError as exc:
        fail(f"RUN_DIR: {exc}")


@app.command()
def export(
    run_dir: Annotated[str, typer.Argument(help="A run folder (written by swarmnav run).")],
    mcap_file: Annotated[
        str, typer.Option("--mcap", help="The ROS 2 bag to write, in MCAP (FILE.mcap).")
    ],
) -> None:
    """Write a run as a ROS 2 bag in MCAP (robots, ellipses, paths, map), for Foxglove,
    Lichtblick, Rerun or ros2 bag."""
    from swarmnav.viz.viewer import RunFolderError, load_run

    folder = _run_folder(run_dir)
    out = check_out_file(mcap_file, "--mcap")
    import importlib.util

    if importlib.util.find_spec("mcap") is None:  # pragma: no cover - without the mcap extra
        fail("--mcap: needs the mcap package: pip install 'swarmnav[mcap]'")
    from swarmnav.viz.bag import write_bag

    try:
        run = load_run(folder)
    except RunFolderError as exc:
        fail(f"RUN_DIR: {exc}")
    counts = write_bag(run, out)
    listed = ", ".join(f"{topic} {n}" for topic, n in counts.items())
    say(f"bag in {out} ({out.stat().st_size / 1e6:.1f} MB; messages: {listed})")
