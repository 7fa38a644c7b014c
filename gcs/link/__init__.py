"""gcs.link: MAVLink links, mission upload/download/verify, signing.

    link = connect("tcp:127.0.0.1:5760", signing_key=load_key("key.hex"), config=cfg.link)
    vehicles = discover(link, 2.0)                       # {sysid: VehicleInfo}
    upload_mission(link, 1, mission.items)               # -> UploadResult
    back = download_mission(link, 1)                     # -> [MissionItem]
    verify_mission(mission.items, back, "ardupilot").raise_for(1)
"""

from .flight import FlightLog, SwarmFlight, command, fly_swarm
from .connection import ConnectionSpec, Link, VehicleInfo, connect, discover, parse_url
from .mission_protocol import FENCE, MISSION, RALLY, UploadResult, download_mission, upload_mission
from .signing import CLOCK, SigningClock, load_key, parse_key
from .verify import FieldDiff, VerifyReport, verify_mission

__all__ = ["CLOCK", "ConnectionSpec", "FENCE", "FlightLog", "SwarmFlight", "command", "fly_swarm", "FieldDiff", "Link", "MISSION", "RALLY", "SigningClock",
           "UploadResult", "VehicleInfo", "VerifyReport", "connect", "discover", "download_mission", "load_key",
           "parse_key", "parse_url", "upload_mission", "verify_mission"]
