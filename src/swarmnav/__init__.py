"""swarmnav: hierarchical navigation of robotic swarms (Santos & Chaimowicz)."""

from swarmnav.geometry.ellipse import Ellipse

__all__ = ["Ellipse"]
__version__ = "0.1.0"
