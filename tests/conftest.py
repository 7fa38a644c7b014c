"""Fixtures shared by several test files."""

import os

os.environ.setdefault("MAVLINK20", "1")

import pytest  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as M  # noqa: E402


class _Sink:
    def write(self, b):
        pass


@pytest.fixture(scope="module")
def mavsdk_importers():
    """MAVSDK 4.x (native) MissionRaw plugins of two fake autopilots (ArduPilot, PX4), each fed one
    heartbeat over raw:// — enough for its QGroundControl importer, no network needed."""
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.mission_raw import MissionRaw

    mavsdk.log_subscribe(lambda *args: True)                   # keep MAVSDK's console quiet
    sdks, out = [], {}
    for name, autopilot in (("ardupilot", M.MAV_AUTOPILOT_ARDUPILOTMEGA), ("px4", M.MAV_AUTOPILOT_PX4)):
        sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
        sdks.append(sdk)
        assert sdk.add_any_connection("raw://") == mavsdk.ConnectionResult.SUCCESS
        mav = M.MAVLink(_Sink(), srcSystem=1, srcComponent=1)
        sdk.pass_received_raw_bytes(mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, autopilot, 0, 0, 0).pack(mav))
        system = sdk.first_autopilot(5.0)
        assert system is not None
        out[name] = MissionRaw(system)
    yield out
    for sdk in sdks:
        sdk.destroy()
    mavsdk.log_unsubscribe()
