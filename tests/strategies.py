"""Hypothesis strategies shared by the mission-format tests."""

import os

os.environ.setdefault("MAVLINK20", "1")

from hypothesis import strategies as st  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as M  # noqa: E402

from gcs.mission.items import MissionItem  # noqa: E402

F32 = st.floats(width=32, allow_nan=False, allow_infinity=False)
GLOBAL_FRAMES = [M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_INT,
                 M.MAV_FRAME_GLOBAL_TERRAIN_ALT]
FRAMES = GLOBAL_FRAMES + [M.MAV_FRAME_MISSION]
COMMANDS = [M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND,
            M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_CONDITION_DELAY]


@st.composite
def items(draw, seq=0):
    """A MissionItem with float32-representable params and alt, lat/lon in range for its frame."""
    frame = draw(st.sampled_from(FRAMES))
    if frame == M.MAV_FRAME_MISSION:
        x, y = draw(st.integers(-2 ** 24, 2 ** 24)), draw(st.integers(-2 ** 24, 2 ** 24))
    else:
        x, y = draw(st.integers(-840_000_000, 840_000_000)), draw(st.integers(-1_800_000_000, 1_800_000_000))
    cmd = draw(st.sampled_from(COMMANDS))
    return MissionItem(seq, frame, cmd, *(draw(F32) for _ in range(4)), x, y, draw(st.floats(0, 500, width=32)),
                       draw(st.integers(0, 1)))
