"""Shared helpers of the tests."""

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
