"""The ``swarmnav`` command line.

Bad input never gives a traceback: the message is one line, ``error: FILE: FIELD: PROBLEM``,
on standard error, and the exit status is 2.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from swarmnav.cli_plan import bench_plan, int_list, plan
from swarmnav.cli_sweep import plot_sweep_cmd, sweep
from swarmnav.experiments.scenario import METHODS, ScenarioError, bundled_names, load_scenario

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Hierarchical navigation of robotic swarms: groups as ellipses (Santos & Chaimowicz).",
)
err = Console(stderr=True)
out = Console(highlight=False, soft_wrap=True)


def fail(message: str) -> None:
    """Print ``error: message`` on one line and exit with status 2."""
    print(f"error: {message}", file=sys.stderr)
    raise typer.Exit(2)


def _progress() -> Progress:
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} steps"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err,
        transient=True,
        disable=not err.is_terminal,
    )


def check_method(method: str | None) -> None:
    if method is not None and method not in METHODS:
        fail(f"--method: unknown method {method!r} (one of {', '.join(METHODS)})")


def run_result(spec: str, seed: int | None, steps: int | None, method: str | None = None):
    """Load, override and run a scenario, with a progress bar; bad input exits with status 2."""
    from swarmnav.experiments.runner import run_scenario
    from swarmnav.sim.placement import PlacementError

    check_method(method)
    try:
        scenario, _ = load_scenario(spec)
        scenario = scenario.with_overrides(method=method, seed=seed, max_steps=steps)
    except ScenarioError as exc:
        fail(str(exc))
    with _progress() as bar:
        task = bar.add_task(scenario.name, total=scenario.simulation.max_steps)
        try:
            result = run_scenario(
                scenario, progress=lambda k, n: bar.update(task, completed=k, total=n)
            )
        except PlacementError as exc:
            fail(f"{spec}: groups.robots.distribution: {exc}")
    return result


def run_one(
    spec: str,
    out_dir: Path,
    seed: int | None,
    steps: int | None,
    render: bool,
    method: str | None = None,
) -> dict:
    from swarmnav.experiments.runner import write_results

    result = run_result(spec, seed, steps, method)
    write_results(result, out_dir, render=render)
    return result.metrics


@app.command()
def run(
    scenario: Annotated[str, typer.Argument(help="A scenario file, or a bundled name.")],
    out_dir: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("results/run"),
    seed: Annotated[int | None, typer.Option(help="Override the scenario's seed.")] = None,
    steps: Annotated[int | None, typer.Option(help="Override the maximum steps.")] = None,
    no_render: Annotated[bool, typer.Option("--no-render", help="Skip the GIF.")] = False,
    method: Annotated[
        str | None,
        typer.Option(help="Override the method: coordinated, uncoordinated, abstraction-only."),
    ] = None,
) -> None:
    """Run a scenario; write metrics.json, trajectory.npz, scenario.yaml and the figures."""
    if seed is not None and seed < 0:
        fail("--seed: must be >= 0")
    if steps is not None and steps < 1:
        fail("--steps: must be >= 1")
    m = run_one(scenario, out_dir, seed, steps, render=not no_render, method=method)
    out.print(summary_line(m), markup=False)
    out.print(f"results in {out_dir}/")


def summary_line(m: dict) -> str:
    state = "completed" if m["completed"] else "did not complete"
    at = f" at step {m['completion_step']}" if m["completed"] else f" in {m['steps']} steps"
    coh = "n/a" if m["cohesion"] is None else f"{m['cohesion']:.3f}"
    return (
        f"{m['scenario']} [{m['method']}]: {m['n_robots']} robots {state}{at}; cohesion {coh}, "
        f"contacts {m['contacts']}, min pair distance {m['min_pair_distance']}"
    )


@app.command()
def compare(
    scenario: Annotated[str, typer.Argument(help="A scenario file, or a bundled name.")],
    out_dir: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path(
        "results/compare"
    ),
    methods: Annotated[str, typer.Option(help="Comma-separated methods.")] = (
        "uncoordinated,coordinated"
    ),
    seed: Annotated[int | None, typer.Option(help="Override the scenario's seed.")] = None,
    steps: Annotated[int | None, typer.Option(help="Override the maximum steps.")] = None,
) -> None:
    """Run a scenario with several methods; snapshots side by side (paper Figs. 6 and 7) and
    speed, coherence and cohesion over time."""
    from swarmnav.experiments.runner import write_results
    from swarmnav.viz.figures import save_comparison, save_series_comparison

    names = [m.strip() for m in methods.split(",") if m.strip()]
    if not names:
        fail("--methods: give at least one method")
    for m in names:
        check_method(m)
    results = {}
    for m in names:
        results[m] = run_result(scenario, seed, steps, m)
        write_results(results[m], out_dir / m, render=False)
        out.print(summary_line(results[m].metrics), markup=False)
    save_comparison(results, out_dir / "snapshots_side_by_side.png")
    save_series_comparison(results, out_dir / "speed_cohesion.png")
    out.print(f"results in {out_dir}/ (snapshots_side_by_side.png, speed_cohesion.png)")


@app.command()
def scenarios() -> None:
    """List the bundled scenarios, a line each."""
    import yaml

    from swarmnav.experiments.scenario import bundled_path

    for name in bundled_names():
        data = yaml.safe_load(bundled_path(name).read_text())
        desc = " ".join(str(data.get("description", "")).split())
        print(f"{name:24s} {desc}")


@app.command(context_settings={"allow_extra_args": True, "ignore_unknown_options": False})
def bench(
    ctx: typer.Context,
    robots: Annotated[
        str, typer.Option(help="Robot counts: --robots 1000 10000, or 1000,10000.")
    ] = "1000,10000",
    groups: Annotated[
        str, typer.Option(help="Number of groups, or several to compare: 1,100.")
    ] = "1",
    steps: Annotated[int, typer.Option(help="Timed steps per size.", min=1)] = 50,
    repeat: Annotated[
        int, typer.Option(help="Rounds per size, interleaved; then a median line.", min=1)
    ] = 1,
    engine: Annotated[str, typer.Option(help="numba or reference.")] = "numba",
    compare: Annotated[
        str | None, typer.Option(help="Also run each size through another simulator: rvo2.")
    ] = None,
) -> None:
    """Measure simulator throughput; print one JSON object per line."""
    from swarmnav.experiments.bench import run_bench

    sizes = int_list([robots, *ctx.args], "--robots", 1)
    counts = int_list([groups], "--groups", 1)
    if engine not in ("numba", "reference"):
        fail(f"--engine: unknown engine {engine!r} (numba or reference)")
    if compare not in (None, "rvo2"):
        fail(f"--compare: unknown simulator {compare!r} (rvo2)")
    if compare == "rvo2":
        try:
            import pyrvo  # noqa: F401
        except ImportError:
            fail("--compare: rvo2 needs the pyrvo package (pip install 'swarmnav[bench]')")
    for line in run_bench(sizes, counts, steps, engine, compare=compare, repeat=repeat):
        print(json.dumps(line), flush=True)


@app.command()
def paper(
    out_dir: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("results/paper"),
    quick: Annotated[bool, typer.Option("--quick", help="A smaller scalability sweep.")] = False,
    workers: Annotated[
        int | None, typer.Option(help="Processes for the sweep (default: cores).", min=1)
    ] = None,
) -> None:
    """Run every experiment of the paper; write DIR/report.html (resumable)."""
    from swarmnav.experiments.paper import run_paper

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
                out_dir,
                quick=quick,
                workers=workers,
                log=lambda msg: err.print(msg, markup=False),
                progress=progress,
            )
        except ScenarioError as exc:
            fail(str(exc))
    out.print(f"report: {report}")


@app.command()
def demo(
    out_dir: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("results"),
) -> None:
    """The main job on bundled defaults: ``swarmnav paper --quick``."""
    paper(out_dir, quick=True, workers=None)


app.command("sweep")(sweep)
app.command("plot-sweep")(plot_sweep_cmd)
app.command("plan")(plan)
app.command("bench-plan")(bench_plan)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
