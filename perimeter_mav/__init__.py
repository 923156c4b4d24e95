"""perimeter-mav: the hemisphere perimeter-defense game on MAVLink vehicles."""

__version__ = "0.1.0"
