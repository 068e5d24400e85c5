"""The state of a swarm: every robot as structure-of-arrays, every group's abstraction.

``SwarmState`` is the plain record. An engine hands out a view of its own state (``views``):
the robots' arrays in the original robot order and the groups' ellipses of its controller, so
that reading ``engine.state.params`` always gives the controller's current ellipses and writing
``engine.state.positions[...]`` moves the robots.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(slots=True)
class SwarmState:
    """All robots, structure-of-arrays, and all groups' abstractions."""

    positions: FloatArray  # (N, 2)
    velocities: FloatArray  # (N, 2)
    group: NDArray[np.int64]  # (N,)
    radius: FloatArray  # (N,)
    params: FloatArray  # (G, 5) the groups' ellipses [x, y, theta, s, t]
    rates: FloatArray  # (G, 5) their time derivatives

    @property
    def n_robots(self) -> int:
        """How many robots."""
        return len(self.positions)

    @property
    def n_groups(self) -> int:
        """How many groups."""
        return len(self.params)

    @property
    def ellipses(self) -> FloatArray:
        """The groups' ellipses, ``(G, 5)`` (the same array as ``params``)."""
        return self.params

    def copy(self) -> SwarmState:
        """A deep copy (new arrays)."""
        return SwarmState(*(np.array(getattr(self, f)) for f in FIELDS))


FIELDS = ("positions", "velocities", "group", "radius", "params", "rates")
ROBOT_FIELDS = ("positions", "velocities", "group", "radius")
#: The slot descriptors of SwarmState's fields: a view stores its own arrays through them.
SLOT = {name: SwarmState.__dict__[name] for name in FIELDS}


class StateView(SwarmState):
    """A ``SwarmState`` whose fields are an engine's: reads and writes go through the engine's
    ``_view_get(name)`` and ``_view_set(name, value)`` (robot arrays in the original robot
    order; ``params`` and ``rates`` the controller's)."""

    __slots__ = ("_owner",)

    def __init__(self, owner: Any) -> None:
        self._owner = owner

    @property
    def n_robots(self) -> int:
        """How many robots."""
        return self._owner.n_robots


def _field_property(name: str) -> property:
    def get(self: StateView) -> np.ndarray:
        return self._owner._view_get(name)

    def put(self: StateView, value: np.ndarray) -> None:
        self._owner._view_set(name, value)

    return property(get, put, doc=f"The engine's ``{name}``.")


for _name in FIELDS:
    setattr(StateView, _name, _field_property(_name))
