"""Plants: what the controller's output drives (kinematic and physics simulations, a real arm).

A new plant is one module with a :class:`Plant` subclass and one entry in :data:`PLANTS`.
"""

from .base import Plant, PlantConnectionError, PlantError, RobotFault, TrackingFault
from .franky_plant import FrankyPlant
from .kinematic import KinematicPlant
from .limit_filter import LimitFilter
from .physics import PhysicsPlant

PLANTS: dict[str, type[Plant]] = {
    "kinematic": KinematicPlant,
    "physics": PhysicsPlant,
    "franky": FrankyPlant,
}
"""Plants by their ``--plant`` name (``--sim kinematic|physics`` picks a simulation)."""

__all__ = [
    "PLANTS",
    "FrankyPlant",
    "KinematicPlant",
    "LimitFilter",
    "PhysicsPlant",
    "Plant",
    "PlantConnectionError",
    "PlantError",
    "RobotFault",
    "TrackingFault",
]
