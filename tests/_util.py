"""Shared helpers of the tests."""

import math
import subprocess
import sys
import textwrap

import numpy as np
import shapely

#: A small valid scenario file: 8 robots, one group, 60 steps.
GOOD = textwrap.dedent(
    """\
    name: tiny
    groups:
      - name: a
        robots: {count: 8, radius: 0.2}
        ellipse: [0, 0, 0, 1.5, 1.5]
        target: [1, 0, 0, 1.5, 1.2]
    simulation: {max_steps: 60, record_stride: 5}
    """
)

#: Two groups of three robots swapping places 5 m apart (~0.3 s a run): sweeps' tests.
TINY = textwrap.dedent(
    """\
    name: tiny-swap
    world: {xmin: -6, xmax: 6, ymin: -4, ymax: 4}
    groups:
      - name: east
        robots: {count: 3, radius: 0.2, distribution: {kind: normal, std: [0.5, 0.5]}}
        ellipse: [-2.5, 0, 0, 1.0, 1.0]
        target: [2.5, 0, 0, 1.0, 1.0]
      - name: west
        robots: {count: 3, radius: 0.2, distribution: {kind: normal, std: [0.5, 0.5]}}
        ellipse: [2.5, 0, 0, 1.0, 1.0]
        target: [-2.5, 0, 0, 1.0, 1.0]
    simulation: {dt: 0.02, max_steps: 3000, record_stride: 50}
    completion: {kind: goal_region}
    """
)


def has_loaded(pid: int, library: str) -> bool:
    """Whether process ``pid`` has mapped a shared library whose path holds ``library``: a
    sign of how far its start has gone that does not depend on how busy the machine is."""
    try:
        with open(f"/proc/{pid}/maps") as f:
            return library in f.read()
    except OSError:
        return False


def random_ellipses(rng: np.random.Generator, n: int) -> np.ndarray:
    """n random ellipses [x, y, theta, s, t] with moderate aspect ratios."""
    return np.column_stack(
        (
            rng.uniform(-20, 20, n),
            rng.uniform(-20, 20, n),
            rng.uniform(-4, 4, n),
            rng.uniform(0.3, 6, n),
            rng.uniform(0.3, 6, n),
        )
    )


def swarmnav(*args: str, timeout: float = 120, **kw) -> subprocess.CompletedProcess:
    """Run the command line in a child process."""
    return subprocess.run([sys.executable, "-m", "swarmnav.cli", *args], capture_output=True,
                          text=True, check=False, timeout=timeout, **kw)  # fmt: skip


def one_line_error(r: subprocess.CompletedProcess, starts: str) -> None:
    """A user error: exit status 2 and one line on stderr that starts with ``error: starts``."""
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"error: {starts}"), lines[0]
    assert "Traceback" not in r.stderr


def ellipse_polygons(
    configs: np.ndarray, n: int, grow: float | np.ndarray = 0.0, outer: bool = False
) -> np.ndarray:
    """Shapely n-gons of the ellipses ``[x, y, theta, s, t]`` with semi-axes ``s + grow``,
    ``t + grow``: inscribed (vertices on the boundary), or with ``outer`` circumscribed (the
    affine image of a polygon around the unit circle, so it contains the ellipse)."""
    a = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    scale = 1.0 / math.cos(math.pi / n) if outer else 1.0
    x, y, th, s, t = (configs[:, i : i + 1] for i in range(5))
    lx, ly = (s + grow) * np.cos(a) * scale, (t + grow) * np.sin(a) * scale
    c, sn = np.cos(th), np.sin(th)
    return shapely.polygons(np.stack((x + c * lx - sn * ly, y + sn * lx + c * ly), axis=-1))


def rclpy_or_skip():
    """rclpy, loaded as the ROS 2 commands load it; the test is skipped where it cannot be."""
    import pytest

    from swarmnav.ros2.env import RosUnavailable, load_rclpy

    try:
        return load_rclpy()
    except RosUnavailable as exc:
        pytest.skip(f"rclpy cannot be imported: {exc}")


def swarmnav_here(*args: str) -> subprocess.CompletedProcess:
    """The command line in this process (no interpreter to start, kernels already loaded): a
    ``CompletedProcess`` with the exit status and what it wrote, as ``swarmnav`` gives."""
    import contextlib
    import io

    from swarmnav.cli.app import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main(list(args))
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    return subprocess.CompletedProcess(["swarmnav", *args], code, out.getvalue(), err.getvalue())
