"""swarmnav paper --quick: every experiment runs and the report references what it wrote."""

import json
import re

import pytest

from swarmnav.experiments.paper import QUICK_SWEEP, run_paper, section_scalability
from swarmnav.experiments.sweep import ResultStore


@pytest.mark.acceptance
def test_quick_paper_report(tmp_path):
    report = run_paper(tmp_path, quick=True, workers=2, log=lambda _: None)
    text = report.read_text()
    images = re.findall(r"<img src='([^']+)'", text)
    assert len(images) >= 9
    for img in images:
        assert (tmp_path / img).read_bytes()[:4] == b"\x89PNG", img
    for fig in ("Fig. 4", "Fig. 5", "Figs. 6 and 7", "Fig. 8", "Fig. 9", "Fig. 12",
                "many groups among obstacles"):  # fmt: skip
        assert fig in text
    # The real-robot figures, as simulated e-pucks beside the double integrators.
    for title in ("E-pucks: aggregation", "E-pucks: two groups deviating",
                  "E-pucks: four groups deviating"):  # fmt: skip
        assert title in text
    claims = {c["claim"]: c for s in json.loads((tmp_path / "report.json").read_text())
              for c in s["claims"]}  # fmt: skip
    # Many groups among obstacles, with and without congestion control, both deadlock-free.
    for method in ("with", "without"):
        c = next(v for k, v in claims.items() if k.startswith(f"corridor-swap: {method} "))
        assert re.match(
            r"\d+ steps; robot-robot contacts 0, robot-obstacle contacts 0", c["measured"]
        )
    gain = next(c for k, c in claims.items() if k.startswith("gain at 100 robots"))
    assert gain["paper"].startswith("67%")
    assert re.fullmatch(r"\d+(\.\d)?%", gain["measured"])
    # Resumable: a second run finds the sweep in its store; every run is there exactly once.
    section_scalability(tmp_path, quick=True, workers=2, progress=None)
    sizes, seeds = QUICK_SWEEP
    with ResultStore(tmp_path / "sweep.sqlite") as store:
        rows = store.rows()
    keys = {(r["robots"], r["seed"], r["method"]) for r in rows}
    assert len(rows) == len(keys) == len(sizes) * seeds * 2
