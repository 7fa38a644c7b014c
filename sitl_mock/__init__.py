"""sitl_mock: mock ArduPilot/PX4 vehicles speaking MAVLink 2, for testing ground stations.

``python -m sitl_mock --vehicles N`` serves N vehicles; in tests use::

    fleet = Fleet(FleetConfig(vehicles=2, base_port=0, vehicle=VehicleConfig(boot_s=0))).start()
    fleet.urls   # ["tcp:127.0.0.1:40311", ...]
    fleet.stop()
"""

from .faults import FailMode, FaultConfig
from .fleet import Fleet, FleetConfig
from .storage import Item
from .vehicle import Timing, Vehicle, VehicleConfig

__all__ = ["FailMode", "FaultConfig", "Fleet", "FleetConfig", "Item", "Timing", "Vehicle", "VehicleConfig"]
