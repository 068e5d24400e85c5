"""The replay's acceptance runs (docs/viewer.md): the bundled ``warehouse`` and
``epuck-4groups`` runs and a short 10^5-robot run, each made, written as a page and opened in
headless Chromium. Minutes, not in ``make test`` (``make acceptance``).

It asserts what does not depend on the machine's load: each page loads and draws with no
console error, and a large page is its frames' base64 and little else. The times (drawing a
frame, playing at 16x) are figures, printed by ``make bench-view``
(``benchmarks/view_replay.py``), not asserted.
"""

import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.acceptance

from swarmnav.viz.viewer import load_run, write_viewer  # noqa: E402
from test_view_browser import ARGS, CHROMIUM  # noqa: E402  (skips without a browser)

# The runs are the benchmark's own (make bench-view), made the same way.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from view_replay import BIG, _run  # noqa: E402


def test_replays_of_the_bundled_runs_and_of_a_large_one(tmp_path):
    from playwright.sync_api import sync_playwright

    folders = {
        "warehouse": _run(tmp_path / "warehouse", "warehouse", max_steps=600),
        "epuck-4groups": _run(tmp_path / "epuck", "epuck-4groups", max_steps=600),
        "100k": _run(tmp_path / "big", "deviation-2groups", BIG["robots"],
                     max_steps=BIG["max_steps"], record_stride=BIG["record_stride"],
                     stop_on_completion=False),
    }  # fmt: skip
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        for name, folder in folders.items():
            run = load_run(folder)
            page_file = write_viewer(run, folder / "view.html")
            n_frames, n = run.recording["positions"].shape[:2]
            problems: list[str] = []
            page = browser.new_page(viewport={"width": 1280, "height": 720})
            page.on("console", lambda m, p=problems: m.type == "error" and p.append(m.text))
            page.on("pageerror", lambda e, p=problems: p.append(str(e)))
            page.goto(page_file.resolve().as_uri(), timeout=300_000)
            page.wait_for_function("window.swarmnavViewer && window.swarmnavViewer.drawn.count",
                                   timeout=300_000)  # fmt: skip
            assert page.evaluate("window.swarmnavViewer.run.frames") == n_frames
            page.close()
            assert problems == [], (name, problems)
            if name == "100k":  # the frames are nearly all of it, in base64
                blob = 4 * n * n_frames  # the positions: two uint16 a robot-frame
                size = page_file.stat().st_size
                assert blob * 4 / 3 <= size <= blob * 4 / 3 * 1.02
        browser.close()
