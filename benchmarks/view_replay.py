"""The replay's figures: ``make bench-view`` (prints JSON).

The bundled ``warehouse`` and ``epuck-4groups`` runs and a short 10^5-robot run, each made,
written as a page (``swarmnav view``) and opened in headless Chromium (Debian's ``chromium``,
driven by Playwright): the page's size and bytes per robot-frame, the seconds to write and to
open it, the milliseconds to draw a frame and the frames per second reached playing at 16x.
The times measure the machine as much as the viewer: compare figures taken side by side.
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import swarmnav
from swarmnav.experiments.runner import write_results
from swarmnav.scenario import Scenario, load_scenario, resize_scenario
from swarmnav.viz.viewer import load_run, write_viewer

#: Headless Chromium's flags: no GPU, nothing fetched from the network.
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run",
        "--disable-default-apps"]  # fmt: skip

#: What the 10^5-robot page is measured on: deviation-2groups resized, its robots on a lattice
#: (placed at once), 200 steps recorded every other one: 101 frames.
BIG = {"robots": 100_000, "max_steps": 200, "record_stride": 2}


def _run(folder: Path, name: str, n_robots: int | None = None, **overrides) -> Path:
    sc, _ = load_scenario(name)
    if n_robots is not None:
        data = resize_scenario(sc, n_robots).model_dump(mode="json")
        for g in data["groups"]:
            g["robots"]["distribution"]["kind"] = "grid"
        sc = Scenario.model_validate(data)
    write_results(swarmnav.make(sc, **overrides).run(), folder, render=False)
    return folder


MEASURE = """async () => {
  const v = window.swarmnavViewer;
  v.fit();
  // Drawing alone: every frame once, synchronously.
  const t0 = performance.now();
  for (let f = 0; f < v.run.frames; f++) { v.state.frame = f; v.drawNow(); }
  const drawMs = (performance.now() - t0) / v.run.frames;
  // Playing at 16x, from the start again whenever it ends, for 3 s: the frames drawn per
  // second, each on one of the browser's animation frames.
  document.getElementById('sn-speed').value = '16';
  document.getElementById('sn-speed').dispatchEvent(new Event('change'));
  const c0 = v.drawn.count, p0 = performance.now();
  while (performance.now() - p0 < 3000) {
    v.setFrame(0);
    v.play();
    await new Promise(r => { const wait = () => v.state.playing ? setTimeout(wait, 5) : r();
                             wait(); });
  }
  const seconds = (performance.now() - p0) / 1000;
  return {drawMs: drawMs, playedFps: (v.drawn.count - c0) / seconds, frames: v.run.frames};
}"""


def main() -> int:
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        print("bench-view: no Chromium (apt-get install chromium)", file=sys.stderr)
        return 2
    figures = {}
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        root = Path(tmp)
        folders = {
            "warehouse": _run(root / "warehouse", "warehouse", max_steps=600),
            "epuck-4groups": _run(root / "epuck", "epuck-4groups", max_steps=600),
            "100k": _run(root / "big", "deviation-2groups", BIG["robots"],
                         max_steps=BIG["max_steps"], record_stride=BIG["record_stride"],
                         stop_on_completion=False),
        }  # fmt: skip
        browser = p.chromium.launch(executable_path=chromium, args=ARGS)
        for name, folder in folders.items():
            t = time.perf_counter()
            run = load_run(folder)
            page_file = write_viewer(run, folder / "view.html")
            write_s = time.perf_counter() - t
            n_frames, n = run.recording["positions"].shape[:2]
            page = browser.new_page(viewport={"width": 1280, "height": 720})
            t = time.perf_counter()
            page.goto(page_file.resolve().as_uri(), timeout=300_000)
            page.wait_for_function("window.swarmnavViewer && window.swarmnavViewer.drawn.count",
                                   timeout=300_000)  # fmt: skip
            load_s = time.perf_counter() - t
            measured = page.evaluate(MEASURE)
            page.close()
            size = page_file.stat().st_size
            figures[name] = {
                "robots": int(n), "frames": int(n_frames), "file_mb": round(size / 1e6, 2),
                "bytes_per_robot_frame": round(size / (n * n_frames), 2),
                "write_s": round(write_s, 2), "load_s": round(load_s, 2),
                "draw_ms": round(measured["drawMs"], 2),
                "playing_fps": round(measured["playedFps"], 1),
            }  # fmt: skip
        browser.close()
    print(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
