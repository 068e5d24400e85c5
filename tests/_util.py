"""Shared helpers of the tests."""

import numpy as np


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
