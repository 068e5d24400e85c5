"""What the robots measure: localisation noise on their positions and limited neighbour
sensing for eq. 4's repulsion.

``Sensing.measure`` gives the positions the controller is fed (the true ones plus a Gaussian
error, the true state being what moves); ``Sensing.sensed`` the controller's ``sensed(i, j, d)``
filter: robot ``i`` feels robot ``j`` only if their measured distance is within ``range`` and
the detection is not dropped (probability ``dropout``, drawn afresh every step). Each kind of
noise draws from its own generator, and only when it is on: with everything off nothing is
drawn and the controller runs as it would without this.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from swarmnav.control.robot import SensedPairs
from swarmnav.scenario import Scenario
from swarmnav.sim.differential import STREAM_DROPOUT, STREAM_POSITION, stream_rng

FloatArray = NDArray[np.float64]


class Sensing:
    """Position noise (``position_std``, metres), sensing ``range`` (metres, None: no limit)
    and ``dropout`` probability, drawing from ``position_rng`` and ``dropout_rng``."""

    def __init__(
        self,
        position_std: float = 0.0,
        range: float | None = None,
        dropout: float = 0.0,
        position_rng: np.random.Generator | None = None,
        dropout_rng: np.random.Generator | None = None,
    ) -> None:
        if not 0.0 <= dropout <= 1.0:
            raise ValueError("dropout must be in [0, 1]")
        self.position_std = float(position_std)
        self.range = None if range is None else float(range)
        self.dropout = float(dropout)
        self.position_rng = position_rng if position_rng is not None else np.random.default_rng(0)
        self.dropout_rng = dropout_rng if dropout_rng is not None else np.random.default_rng(1)

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> Sensing:
        seed = scenario.simulation.seed
        return cls(
            scenario.noise.position, scenario.sensing.range, scenario.sensing.dropout,
            stream_rng(seed, STREAM_POSITION), stream_rng(seed, STREAM_DROPOUT),
        )  # fmt: skip

    def measure(self, positions: FloatArray) -> FloatArray:
        """The positions as measured: the true ones (the same array) without noise."""
        if self.position_std <= 0:
            return positions
        return positions + self.position_std * self.position_rng.standard_normal(positions.shape)

    @property
    def sensed(self) -> SensedPairs | None:
        """The controller's ``sensed`` filter, or None when every neighbour is sensed."""
        if self.range is None and self.dropout <= 0:
            return None
        return self._sensed

    def _sensed(self, i: NDArray[np.int64], j: NDArray[np.int64], d: FloatArray) -> np.ndarray:
        keep = np.ones(len(d), dtype=bool)
        if self.range is not None:
            keep &= d < self.range
        if self.dropout >= 1.0:
            keep[:] = False
        elif self.dropout > 0:
            keep &= self.dropout_rng.random(len(d)) >= self.dropout
        return keep
