"""Pure, vectorised geometry: the ellipse abstraction and its potential field."""

from swarmnav.geometry.ellipse import (
    Ellipse,
    contains,
    phi,
    potential,
    potential_grad,
    to_local,
    wrap_angle_pi,
)

__all__ = [
    "Ellipse",
    "contains",
    "phi",
    "potential",
    "potential_grad",
    "to_local",
    "wrap_angle_pi",
]
