"""Shared helpers of the tests."""

import subprocess
import sys
import textwrap

import numpy as np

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
