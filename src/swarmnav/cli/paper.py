"""``swarmnav paper`` and ``swarmnav demo``: every experiment of the paper, and a report."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

from swarmnav.cli.app import app, check_out_dir, err, fail, say
from swarmnav.scenario import ScenarioError


@app.command()
def paper(
    out_dir: Annotated[str, typer.Option("--out", help="Output folder.")] = "results/paper",
    quick: Annotated[bool, typer.Option("--quick", help="A smaller scalability sweep.")] = False,
    workers: Annotated[
        int | None, typer.Option(help="Processes for the sweep (default: cores).", min=1)
    ] = None,
    views: Annotated[
        bool, typer.Option("--views/--no-views", help="Each run's replay (view.html), linked.")
    ] = True,
    gifs: Annotated[bool, typer.Option("--gifs", help="Also each run's animation.gif.")] = False,
) -> None:
    """Run every experiment of the paper; write DIR/report.html (resumable), which links each
    run's interactive replay."""
    from swarmnav.experiments.paper import run_paper

    out = check_out_dir(out_dir)
    with Progress(
        TextColumn("[bold]scalability sweep"), BarColumn(),
        TextColumn("{task.completed}/{task.total} runs"), TimeRemainingColumn(),
        console=err, transient=True, disable=not err.is_terminal,
    ) as bar:  # fmt: skip
        task = bar.add_task("sweep", total=None)

        def progress(done: int, total: int, eta: float | None = None) -> None:
            bar.update(task, completed=done, total=total)

        try:
            report = run_paper(
                out,
                quick=quick,
                workers=workers,
                log=lambda msg: err.print(msg, markup=False),
                progress=progress,
                views=views,
                gifs=gifs,
            )
        except ScenarioError as exc:
            fail(str(exc))
    say(f"report: {report}")


@app.command()
def demo(
    out_dir: Annotated[str, typer.Option("--out", help="Output folder.")] = "results",
) -> None:
    """The main job on bundled defaults: ``swarmnav paper --quick``."""
    paper(out_dir, quick=True, workers=None, views=True, gifs=False)
