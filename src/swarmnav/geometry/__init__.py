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
from swarmnav.geometry.intersection import (
    ellipse_intersection,
    ellipse_intersection_many,
    ellipses_overlap,
    intersection_centroid,
)

__all__ = [
    "Ellipse",
    "contains",
    "ellipse_intersection",
    "ellipse_intersection_many",
    "ellipses_overlap",
    "intersection_centroid",
    "phi",
    "potential",
    "potential_grad",
    "to_local",
    "wrap_angle_pi",
]
