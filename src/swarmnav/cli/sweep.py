"""The ``sweep`` and ``plot-sweep`` commands (paper Fig. 8).

Bad input never gives a traceback: one line ``error: FILE_OR_OPTION: FIELD: PROBLEM`` on
standard error and exit status 2. A sweep whose runs raised exits with status 1 (the other runs
are stored); an interrupted one with 130. Running the same ``sweep`` command again resumes.
"""

from __future__ import annotations

import re
import sqlite3
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from swarmnav.cli.app import app, check_out_file, fail, override_failure, say
from swarmnav.cli.app import err as _err
from swarmnav.cli.app import out as _out
from swarmnav.scenario import OverrideError, ScenarioError, load_scenario


class Layout(StrEnum):
    """How a sweep's start layout scales with the robots (``experiments.sweep.LAYOUTS``)."""

    density = "density"
    spacing = "spacing"
    area = "area"


def _fmt(v: float | None, spec: str = ".1f") -> str:
    return "-" if v is None else format(v, spec)


def _summary_table(summary: list[dict[str, Any]]) -> Table:
    t = Table(title="iterations to completion (completed runs; sample std)")
    for col in ("robots", "method", "runs", "not completed", "mean", "std", "gain"):
        t.add_column(col, justify="left" if col == "method" else "right")
    for s in summary:
        gain = None if s["gain"] is None else 100 * s["gain"]
        t.add_row(
            str(s["robots"]),
            s["method"],
            str(s["n"]),
            str(s["n_not_completed"]),
            _fmt(s["mean"]),
            _fmt(s["std"]),
            "-" if gain is None else f"{gain:.0f}%",
        )
    return t


def _fit_line(fit: dict[str, float] | None) -> str:
    if fit is None:
        return "linear fit (coordinated): needs two sizes with completed runs"
    return (
        f"linear fit (coordinated): iterations = {fit['slope']:.3f} * robots + "
        f"{fit['intercept']:.1f}, R² = {fit['r2']:.4f} ({fit['points']} sizes)"
    )


def _open_store(db: Path, read_only: bool = False) -> Any:
    from swarmnav.experiments.store import NotAStore, ResultStore

    try:
        return ResultStore(db, read_only=read_only)
    except NotAStore as exc:
        fail(f"{db}: (database): {exc}")
    except (sqlite3.Error, OSError) as exc:
        fail(f"{db}: (database): cannot open: {exc}")


@app.command()
def sweep(
    scenario: Annotated[str, typer.Argument(help="A scenario file, or a bundled name.")],
    robots: Annotated[
        str, typer.Option(help="Robot counts: START:STOP:STEP (inclusive) or 20,40,100.")
    ] = "10:110:10",
    seeds: Annotated[int, typer.Option(help="Runs per size and method (seeds 0..N-1).")] = 10,
    methods: Annotated[
        str, typer.Option(help="Comma list of methods.")
    ] = "coordinated,uncoordinated",
    db: Annotated[Path, typer.Option(help="SQLite result store (resumable).")] = Path(
        "results.sqlite"
    ),
    workers: Annotated[
        int | None,
        typer.Option(
            help="Local workers (default: CPU count): threads for batched runs of small "
            "swarms, else processes."
        ),
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option(help="Run on a dask cluster: tcp://HOST:PORT.")
    ] = None,
    dask_local: Annotated[
        int | None, typer.Option(help="Run on a local dask cluster of N worker processes.")
    ] = None,
    steps: Annotated[
        int | None, typer.Option(help="Override max_steps (part of the sweep's key).")
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            help="A parameter study: PATH=VALUES, any scenario field by its dotted path "
            "(gains.k1=1,2,4; controller.max_speed=0.2:0.6:0.1; groups[0].gains.k1=2); several "
            "--set span a grid.",
        ),
    ] = None,
    until_sem: Annotated[
        float | None,
        typer.Option(
            help="Adaptive seeds: more seeds per cell (3, then doubling) until the standard "
            "error of the mean iterations is below this fraction of the mean; --seeds caps "
            "them.",
        ),
    ] = None,
    layout: Annotated[
        Layout,
        typer.Option(
            help="How the start layout scales with the robots: density (ellipses and spread "
            "grow, centres stay), spacing (also the gaps between groups stay: centres move "
            "out), area (the largest swarm's ellipses for every size).",
        ),
    ] = Layout.density,
    batch: Annotated[
        bool,
        typer.Option(
            "--batch/--no-batch",
            help="Each worker runs its small swarms together in one compiled loop (the same "
            "rows); --no-batch: one by one.",
        ),
    ] = True,
) -> None:
    """Fig. 8: run a scenario for many robot counts, seeds and methods; store every run."""
    from swarmnav.experiments.study import StudyError, grid, parse_set
    from swarmnav.experiments.summary import linear_fit, summarise
    from swarmnav.experiments.sweep import (
        SweepError,
        check_until_sem,
        parse_robots,
        plan_sweep,
        run_sweep,
        study_cells,
        sweep_hash,
    )

    try:
        scen, _ = load_scenario(scenario)
    except ScenarioError as exc:
        fail(str(exc))
    try:
        counts = parse_robots(robots)
    except ValueError as exc:
        fail(f"--robots: {exc}")
    if seeds < 1:
        fail(f"--seeds: {seeds}: must be >= 1")
    if until_sem is not None:
        try:
            check_until_sem(until_sem)
        except ValueError as exc:
            fail(str(exc))
    if steps is not None and steps < 1:
        fail(f"--steps: {steps}: must be >= 1")
    if workers is not None and workers < 1:
        fail(f"--workers: {workers}: must be >= 1")
    if dask_local is not None and dask_local < 1:
        fail(f"--dask-local: {dask_local}: must be >= 1")
    if scheduler is not None and dask_local is not None:
        fail("--scheduler: --dask-local: give one of them, not both")
    if scheduler is not None and not re.fullmatch(
        r"(tcp|tls|ws|wss|ucx)://[^\s/:]+:\d+", scheduler
    ):
        fail(f"--scheduler: expected tcp://HOST:PORT, got {scheduler!r}")
    method_list = [m.strip() for m in methods.split(",") if m.strip()]
    try:
        scen = scen.with_overrides(max_steps=steps)
    except OverrideError as exc:
        override_failure(exc)
    try:
        cells = grid([parse_set(spec, len(scen.groups)) for spec in set_ or []])
    except StudyError as exc:
        fail(f"--set: {exc}")
    try:
        # Validates everything before a run.
        plan_sweep(scen, counts, seeds, method_list, cells, layout.value)
    except ValueError as exc:
        fail(str(exc))
    _open_store(db).close()

    progress = Progress(
        TextColumn("[bold]sweep"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} runs"),
        TimeElapsedColumn(),
        TextColumn("left {task.fields[eta]}"),
        console=_err,
        transient=True,
        disable=not _err.is_terminal,
    )

    def report(done: int, total: int, eta: float | None) -> None:
        left = "?" if eta is None else f"{int(eta) // 60}:{int(eta) % 60:02d}"
        progress.update(task, completed=done, total=total, eta=left)

    key = sweep_hash(scen)
    try:
        with progress:
            task = progress.add_task("sweep", total=None, eta="?")
            outcome = run_sweep(
                scen,
                counts,
                seeds,
                method_list,
                db,
                workers=workers,
                scheduler=scheduler,
                dask_local=dask_local,
                progress=report,
                batched=batch,
                cells=cells,
                until_sem=until_sem,
                layout=layout.value,
            )
    except SweepError as exc:
        fail(f"sweep: {exc}", code=1)
    except KeyboardInterrupt:
        raise typer.Exit(130) from None  # the one-line message is the CLI's
    except (OSError, TimeoutError, RuntimeError) as exc:
        if scheduler is None and dask_local is None:
            raise
        fail(f"--scheduler: {scheduler or 'local cluster'}: {exc}".replace("\n", " "))

    say(
        f"{scen.name} (scenario hash {key}): {outcome.total} runs, {outcome.skipped} already in "
        f"{db}, {outcome.ran} run now"
        + (f", {outcome.shared} by another sweep meanwhile" if outcome.shared else "")
    )
    with _open_store(db) as store:
        for cell in study_cells(scen, cells, layout.value):
            summary = summarise(store.rows(cell.hash))
            if cell.overrides:
                shown = ", ".join(f"{k}={v}" for k, v in cell.overrides.items())
                say(f"cell {shown} (scenario hash {cell.hash}):")
            _out.print(_summary_table(summary))
            say(_fit_line(linear_fit(summary)))
            if until_sem is not None:
                stops = [x for x in store.stops(cell.hash) if x["target"] == until_sem]
                reached = sum(x["reached"] for x in stops)
                each = ", ".join(
                    f"{x['robots']} {x['method']}: {x['seeds']} seeds"
                    + ("" if x["reached"] else " (capped)")
                    for x in stops
                )
                say(f"--until-sem {until_sem:g}: {reached} of {len(stops)} reached it: {each}")


@app.command("plot-sweep")
def plot_sweep_cmd(
    db: Annotated[Path, typer.Argument(help="The SQLite result store of a sweep.")],
    out: Annotated[Path, typer.Option("--out", help="The figure (PNG).")] = Path("fig8.png"),
    csv: Annotated[
        Path | None, typer.Option("--csv", help="Also write one CSV line per run.")
    ] = None,
    scenario_hash: Annotated[
        str | None, typer.Option(help="Which sweep, if the store holds several.")
    ] = None,
    x: Annotated[
        str, typer.Option("--x", help="The swept field on the x axis: robots or a --set path.")
    ] = "robots",
    y: Annotated[
        str,
        typer.Option(
            "--y",
            help="The stored metric on the y axis: iterations (to completion) or any "
            "column or metrics.json key (contacts, congestion, min_coherence...).",
        ),
    ] = "iterations",
) -> None:
    """Fig. 8 from a sweep's store: mean ± std of iterations vs robots; gains and the fit.
    With --x / --y: any stored metric against any swept field, one curve per method."""
    from swarmnav.experiments.summary import (
        ITERATIONS,
        export_csv,
        gains,
        linear_fit,
        study_points,
        summarise,
    )
    from swarmnav.viz.sweep_plot import plot_study, plot_sweep

    if not db.is_file():
        fail(f"{db}: (file): no such result store")
    check_out_file(out, "--out")
    if csv is not None:
        check_out_file(csv, "--csv")
    with _open_store(db, read_only=True) as store:
        sweeps = store.studies()
        if not sweeps:
            fail(f"{db}: runs: the store holds no runs")
        if scenario_hash is None:
            if len(sweeps) > 1:
                known = ", ".join(f"{h} ({name}, {n} runs)" for h, name, _, n in sweeps)
                fail(f"{db}: --scenario-hash: the store holds several sweeps: {known}")
            scenario_hash = sweeps[0][0]
        elif scenario_hash not in {h for h, _, _, _ in sweeps}:
            known = ", ".join(h for h, _, _, _ in sweeps)
            fail(f"{db}: --scenario-hash: {scenario_hash!r} not in the store ({known})")
        cells = store.cells(scenario_hash) or {scenario_hash: {}}
        rows = [r for h in cells for r in store.rows(h)]
    name = next(name for h, name, _, _ in sweeps if h == scenario_hash)
    if (x, y) != ("robots", ITERATIONS) or len(cells) > 1:
        try:
            points = study_points(rows, cells, x, y)
        except ValueError as exc:
            fail(str(exc))
        plot_study(points, out, x, y, title=f"{name}: {y} vs {x}")
        if csv is not None:
            export_csv(rows, csv)
        t = Table(title=f"{name} ({scenario_hash}): {y} vs {x} (mean, sample std)")
        for col in ("curve", x, "runs", "no value", "mean", "std"):
            t.add_column(col, justify="left" if col == "curve" else "right")
        for p in points:
            t.add_row(p["curve"], str(p["x"]), str(p["n"]), str(p["n_missing"]),
                      _fmt(p["mean"], ".4g"), _fmt(p["std"], ".3g"))  # fmt: skip
        _out.print(t)
        say(f"figure: {out}" + (f", runs: {csv}" if csv is not None else ""))
        return
    summary = summarise(rows)
    plot_sweep(summary, out, title=f"{name}: iterations vs robots", fit=linear_fit(summary))
    if csv is not None:
        export_csv(rows, csv)
    t = Table(title=f"{name} ({scenario_hash}): gain of coordination")
    for col in ("robots", "T coordinated", "T uncoordinated", "gain", "T_unc / T_coord"):
        t.add_column(col, justify="right")
    for g in gains(summary):
        t.add_row(
            str(g["robots"]),
            _fmt(g["T_coord"]),
            _fmt(g["T_unc"]),
            "-" if g["gain"] is None else f"{100 * g['gain']:.0f}%",
            _fmt(g["ratio"], ".2f"),
        )
    _out.print(t)
    missed = sum(s["n_not_completed"] for s in summary)
    if missed:
        say(f"{missed} run(s) did not complete: left out of the means (counted above)")
    say(_fit_line(linear_fit(summary)))
    say(f"figure: {out}" + (f", runs: {csv}" if csv is not None else ""))
