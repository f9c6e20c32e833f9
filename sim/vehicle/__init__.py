"""Simulated multicopter that speaks MAVLink 2 over UDP like PX4 SITL (see :class:`Vehicle`)."""

from sim.vehicle.config import VehicleConfig, parse_udp_address
from sim.vehicle.flight import Collision, LandedState, MavResult, SettledPose
from sim.vehicle.vehicle import Vehicle

__all__ = [
    "Collision",
    "LandedState",
    "MavResult",
    "SettledPose",
    "Vehicle",
    "VehicleConfig",
    "parse_udp_address",
]
