"""The replay page in a real browser: headless Chromium (Debian's), driven by Playwright.

Each test opens a page made from a run folder and reads the canvas's pixels: robots are where
trajectory.npz puts them after stepping and scrubbing, and each layer toggle hides what it
names and nothing else. Without Chromium the tests are skipped, except on CI (``CI`` set),
where .ci/run installs it and a missing browser is a failure.
"""

import base64
import io
import itertools
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from _view_util import FRAMES, make_grid_run, make_run, write_run_folder
from swarmnav.viz.viewer import COLOURS, load_run, write_viewer

ON_CI = bool(os.environ.get("CI"))


def _chromium() -> str | None:
    named = os.environ.get("SWARMNAV_CHROMIUM")
    if named:
        return named
    return next((p for n in ("chromium", "chromium-browser", "google-chrome")
                 if (p := shutil.which(n))), None)  # fmt: skip


CHROMIUM = _chromium()
if not ON_CI:
    pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    if CHROMIUM is None:
        pytest.skip("no Chromium (apt-get install chromium)", allow_module_level=True)

from playwright.sync_api import sync_playwright  # noqa: E402

#: Chromium's flags for a closed network: no background connections, no sandbox as root.
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run",
        "--disable-default-apps"]  # fmt: skip
#: Pixels per metre of the tests' view, centred on the world's origin (robots 6 px across).
SCALE = 30.0


def rgb(hex_colour: str) -> tuple[int, int, int]:
    v = int(hex_colour[1:], 16)
    return (v >> 16) & 255, (v >> 8) & 255, v & 255


@pytest.fixture(scope="module")
def browser():
    assert CHROMIUM is not None, "no Chromium: .ci/run installs Debian's chromium"
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def pages(tmp_path_factory):
    """Replays of the test runs: the plain one and one of differential drives."""
    root = tmp_path_factory.mktemp("replays")
    out = {}
    for name, differential in (("plain", False), ("differential", True)):
        folder = write_run_folder(root / name, make_run(differential))
        out[name] = write_viewer(load_run(folder), folder / "view.html")
    out["grid"] = write_viewer(load_run(make_grid_run(root / "grid")), root / "grid" / "view.html")
    return out


class Page:
    """A replay open in the browser, and what it printed to its console."""

    def __init__(self, browser, path: Path) -> None:
        self.problems: list[str] = []
        self.page = browser.new_page(viewport={"width": 1280, "height": 720},
                                     device_scale_factor=1)  # fmt: skip
        self.page.set_default_timeout(15_000)
        self.page.on("console", self._console)
        self.page.on("pageerror", lambda exc: self.problems.append(f"page error: {exc}"))
        self.page.goto(path.resolve().as_uri())
        self.page.wait_for_function(
            "window.swarmnavViewer && window.swarmnavViewer.drawn.count > 0"
        )
        self.traj = np.load(path.parent / "trajectory.npz")

    def _console(self, msg) -> None:
        if msg.type in ("error", "warning"):
            self.problems.append(f"console {msg.type}: {msg.text}")

    def js(self, expression: str, arg=None):
        return self.page.evaluate(expression, arg)

    def settle(self, frame: int | None = None) -> None:
        """Let the page draw what was just asked (its draws wait for the browser's next
        animation frame: two frames later they are done); then it shows ``frame``, if given."""
        self.js("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
        if frame is not None:
            assert self.js("window.swarmnavViewer.drawn.frame") == frame

    def centre_view(self) -> None:
        self.js(f"window.swarmnavViewer.setView({{cx: 0, cy: 0, scale: {SCALE}}})")
        self.settle()

    def size(self) -> tuple[int, int]:
        return tuple(self.js("[document.getElementById('sn-scene').width,"
                             " document.getElementById('sn-scene').height]"))  # fmt: skip

    def pixel_of(self, x: float, y: float, scale: float = SCALE) -> tuple[int, int]:
        """The canvas pixel of world point (x, y) in the centred view (computed here, not by
        the page)."""
        w, h = self.size()
        return math.floor(w / 2 + x * scale), math.floor(h / 2 - y * scale)

    def image(self) -> np.ndarray:
        """The scene canvas as an (H, W, 4) array of bytes."""
        from PIL import Image

        url = self.js("document.getElementById('sn-scene').toDataURL('image/png')")
        data = base64.b64decode(url.split(",", 1)[1])
        return np.asarray(Image.open(io.BytesIO(data)).convert("RGBA"))

    def robots_at(self, frame: int, scale: float = SCALE) -> list[tuple[int, int, int]]:
        """The colour of the canvas at each robot's centre in ``frame`` (trajectory.npz's)."""
        img = self.image()
        out = []
        for x, y in self.traj["positions"][frame]:
            px, py = self.pixel_of(x, y, scale)
            out.append(tuple(int(v) for v in img[py, px, :3]))
        return out

    def expected_colours(self) -> list[tuple[int, int, int]]:
        return [rgb(COLOURS[g]) for g in self.traj["group"]]

    def status(self) -> str:
        return self.page.inner_text("#sn-status")

    def close(self) -> list[str]:
        self.page.close()
        return self.problems


@pytest.fixture
def page(browser, pages):
    p = Page(browser, pages["plain"])
    yield p
    assert p.close() == [], "the page printed an error or a warning"


def test_the_page_loads_with_no_console_error(browser, pages):
    for path in pages.values():
        p = Page(browser, path)
        assert p.js("window.swarmnavViewer.run.n") == 4
        assert p.js("window.swarmnavViewer.run.frames") == FRAMES
        assert "step 0 of 40" in p.status()
        # The data is decoded as written: robot 3's position in the last frame.
        x, y = p.js(f"swarmnav.position(window.swarmnavViewer.run, {FRAMES - 1}, 3)")
        np.testing.assert_allclose([x, y], p.traj["positions"][-1, 3], atol=1e-3)
        assert p.close() == []


def test_after_stepping_the_robots_are_where_the_trajectory_says(page):
    page.centre_view()
    expected = page.expected_colours()
    assert page.robots_at(0) == expected
    for frame in (1, 2):
        page.page.click("#sn-forward")
        page.settle(frame)
    assert page.robots_at(2) == expected
    # Where the robots were at the start there is no robot now (they moved 3 m).
    assert all(c != e for c, e in zip(page.robots_at(0), expected, strict=True))
    assert "step 20 of 40" in page.status()
    page.page.click("#sn-back")
    page.settle(1)
    assert page.robots_at(1) == expected


def test_small_robots_are_stamped_where_the_trajectory_says(page):
    # At 8 px per metre a robot is 3.2 px across: the pixel buffer, not discs.
    page.js("window.swarmnavViewer.setView({cx: 0, cy: 0, scale: 8})")
    page.settle()
    page.js("window.swarmnavViewer.setFrame(3)")
    page.settle(3)
    assert page.robots_at(3, scale=8) == page.expected_colours()


def test_scrubbing_to_a_step_shows_that_step(page):
    page.centre_view()
    page.page.locator("#sn-scrub").evaluate(
        "el => { el.value = '3'; el.dispatchEvent(new Event('input', {bubbles: true})); }"
    )
    page.settle(3)
    assert "step 30 of 40" in page.status() and "t = 3.00 s" in page.status()
    assert page.robots_at(3) == page.expected_colours()
    assert all(c != e for c, e in zip(page.robots_at(2), page.expected_colours(), strict=True))


def _world(page: Page, mask: np.ndarray) -> np.ndarray:
    """The world points (x, y) of the pixels in ``mask`` (their centres), in the centred view."""
    w, h = page.size()
    py, px = np.nonzero(mask)
    return np.column_stack(((px + 0.5 - w / 2) / SCALE, (h / 2 - (py + 0.5)) / SCALE))


def _rho(points: np.ndarray, e) -> np.ndarray:
    """Each point's ellipse radius in ellipse ``e`` (1 on its outline)."""
    x, y, th, s, t = e
    d = points - (x, y)
    u = d[:, 0] * math.cos(th) + d[:, 1] * math.sin(th)
    v = -d[:, 0] * math.sin(th) + d[:, 1] * math.cos(th)
    return np.hypot(u / s, v / t)


def _near_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    best = np.full(len(points), np.inf)
    for a, b in itertools.pairwise(line):
        ab = b - a
        f = np.clip(((points - a) @ ab) / max(ab @ ab, 1e-12), 0, 1)
        best = np.minimum(best, np.linalg.norm(points - (a + f[:, None] * ab), axis=1))
    for a in line:
        best = np.minimum(best, np.linalg.norm(points - a, axis=1))
    return best


def test_each_layer_toggle_hides_what_it_names_and_nothing_else(page):
    page.centre_view()
    page.js("window.swarmnavViewer.setFrame(2)")
    page.settle(2)
    meta_goals = np.array(page.js("window.swarmnavViewer.run.meta.goals"))
    meta_paths = page.js("window.swarmnavViewer.run.meta.paths")
    params = page.traj["params"][2]
    pos = page.traj["positions"][2]
    tol = 3.5 / SCALE  # metres: a few pixels of line width and anti-aliasing
    where = {
        "map": lambda p: (
            (p[:, 0] > 6 - tol) & (p[:, 0] < 8 + tol) & (p[:, 1] > 5 - tol) & (p[:, 1] < 7 + tol)
        ),
        "goals": lambda p: np.any([_rho(p, g) <= 1 + tol / min(g[3], g[4]) for g in meta_goals], 0),
        "paths": lambda p: np.any(
            [_near_polyline(p, np.array(q["waypoints"])[:, :2]) <= tol for q in meta_paths], 0
        ),
        "ellipses": lambda p: np.any(
            [np.abs(_rho(p, e) - 1) <= tol / min(e[3], e[4]) for e in params], 0
        ),
        "robots": lambda p: np.linalg.norm(p[:, None] - pos[None], axis=2).min(1) <= 0.2 + tol,
    }
    for layer, inside in where.items():
        before = page.image()
        page.page.click(f"#sn-layers input[data-layer='{layer}']")
        page.settle()
        after = page.image()
        changed = np.any(before != after, axis=2)
        assert changed.sum() > 40, f"{layer}: hiding it changed {changed.sum()} pixels"
        points = _world(page, changed)
        stray = points[~inside(points)]
        assert len(stray) == 0, f"{layer}: pixels changed away from it, e.g. {stray[:3]}"
        page.page.click(f"#sn-layers input[data-layer='{layer}']")  # on again
        page.settle()
        np.testing.assert_array_equal(page.image(), before)


def test_headings_of_differential_drives_are_drawn(browser, pages):
    p = Page(browser, pages["differential"])
    p.js("window.swarmnavViewer.setView({cx: 0, cy: 0, scale: 60})")
    p.settle()
    img = p.image()
    for x, y in p.traj["positions"][0, 2:]:  # west's robots, facing west (pi)
        px, py = p.pixel_of(x - 0.12, y, 60)  # on the heading line
        qx, qy = p.pixel_of(x + 0.12, y, 60)  # the other side of the centre
        assert tuple(img[py, px, :3]) == (0, 0, 0)
        assert tuple(img[qy, qx, :3]) == rgb(COLOURS[1])
    assert p.close() == []


def test_play_runs_to_the_end_and_every_nth_frame_steps_by_n(page):
    page.page.select_option("#sn-speed", "16")
    page.page.click("#sn-play")
    page.page.wait_for_function(
        f"window.swarmnavViewer.drawn.frame === {FRAMES - 1}"
        " && !window.swarmnavViewer.state.playing",
        timeout=20_000,
    )
    assert "step 40 of 40" in page.status()
    page.page.keyboard.press("Home")
    page.settle(0)
    page.page.fill("#sn-every", "2")
    page.page.dispatch_event("#sn-every", "change")
    page.page.click("#sn-forward")
    page.settle(2)
    assert "step 20 of 40" in page.status()


def test_follow_zoom_and_pan(page):
    page.js("window.swarmnavViewer.setFrame(3)")
    page.settle(3)
    page.page.select_option("#sn-follow", "1")
    page.settle()
    view = page.js("window.swarmnavViewer.scene.view")
    np.testing.assert_allclose([view["cx"], view["cy"]], page.traj["params"][3, 1, :2], atol=1e-5)
    page.page.select_option("#sn-follow", "-1")
    page.centre_view()
    box = page.page.locator("#sn-scene").bounding_box()
    x, y = box["x"] + 200, box["y"] + 150
    under = page.js(f"window.swarmnavViewer.scene.canvasToWorld({200}, {150})")
    page.page.mouse.move(x, y)
    page.page.mouse.wheel(0, -300)
    # The wheel event arrives on its own time: wait for it, not for a fixed while.
    page.page.wait_for_function(f"window.swarmnavViewer.scene.view.scale > {SCALE * 1.2}")
    page.settle()
    view = page.js("window.swarmnavViewer.scene.view")
    # The point under the pointer stays there (to a pixel: the pointer's position is rounded).
    np.testing.assert_allclose(page.js("window.swarmnavViewer.scene.canvasToWorld(200, 150)"),
                               under, atol=1 / view["scale"])  # fmt: skip
    # Dragging 50 px to the right moves the view 50 px worth of metres to the left.
    page.page.mouse.down()
    page.page.mouse.move(x + 50, y, steps=5)
    page.page.mouse.up()
    page.settle()
    moved = page.js("window.swarmnavViewer.scene.view")
    assert moved["cx"] == pytest.approx(view["cx"] - 50 / view["scale"])
    assert moved["cy"] == pytest.approx(view["cy"])


def test_clicking_the_chart_seeks_there(page):
    box = page.page.locator("#sn-chart").bounding_box()
    page.page.mouse.click(box["x"] + box["width"] - 3, box["y"] + box["height"] / 2)
    page.settle(FRAMES - 1)
    assert "step 40 of 40" in page.status()


def test_the_occupancy_grid_is_drawn_cell_for_cell(browser, pages):
    from swarmnav.planning.maps import load_occupancy_grid

    p = Page(browser, pages["grid"])
    for layer in ("goals", "paths", "ellipses", "robots"):
        p.js(f"window.swarmnavViewer.setLayer('{layer}', false)")
    p.page.wait_for_function("window.swarmnavViewer.scene.mapImage !== null")
    p.js("window.swarmnavViewer.setView({cx: 10, cy: 6, scale: 40})")  # 4 px a cell
    p.settle()
    img = p.image()
    grid = load_occupancy_grid(load_run(pages["grid"].parent).scenario.map.grid)
    w, h = p.size()
    occ = grid.occupied
    checked = {True: 0, False: 0}
    # Every cell in view whose neighbours are alike: its centre is grey if and only if occupied.
    for i in range(1, occ.shape[0] - 1, 3):
        for j in range(1, occ.shape[1] - 1, 3):
            block = occ[i - 1 : i + 2, j - 1 : j + 2]
            if block.all() != block.any():
                continue
            x, y = (j + 0.5) * grid.resolution, (i + 0.5) * grid.resolution
            px, py = math.floor(w / 2 + (x - 10) * 40), math.floor(h / 2 - (y - 6) * 40)
            if not (0 <= px < w and 0 <= py < h):
                continue
            grey = tuple(img[py, px, :3]) == (115, 115, 115)
            assert grey == bool(occ[i, j]), (i, j)
            checked[grey] += 1
    assert checked[True] > 20 and checked[False] > 20, checked
    p.page.click("#sn-layers input[data-layer='map']")
    p.settle()
    assert (p.image()[..., :3] == 255).all()  # nothing left but the background
    assert p.close() == []
