"""A real MAVLink client against the mock: MAVSDK (the 4.x native binding) and `gcs` read each other's missions.

Both ways, over the wire of a sitl_mock ArduPilot vehicle on 127.0.0.1:
- `gcs upload` writes a real one-UAV plan, MAVSDK's MissionRaw downloads it: the same items as
  uav1.waypoints (every field, float32-aware), apart from what ArduPilot rewrites on storage;
- MAVSDK uploads a mission (home, takeoff, 3 waypoints, loiter time, land; GLOBAL_RELATIVE_ALT_INT),
  `gcs download` writes a .waypoints: the same items, checked against a hand-written table of what
  ArduPilot keeps;
- MAVSDK imports the uav1.plan that `gcs plan` wrote, uploads it, `gcs download` reads uav1.waypoints back.
Every MAVSDK call is asynchronous with a deadline, so a hung transfer fails the test instead of hanging it.
"""

from __future__ import annotations

import contextlib
import os
import threading
from pathlib import Path

import pytest

try:
    import mavsdk
    from mavsdk.plugins.mission_raw import MissionItem as RawItem
    from mavsdk.plugins.mission_raw import MissionRaw, MissionRawResult
except (ImportError, OSError) as exc:     # OSError: libcmavsdk present but not loadable on this machine
    pytest.skip(f"MAVSDK 4.x native binding (pip mavsdk) cannot be loaded: {exc}", allow_module_level=True)

os.environ.setdefault("MAVLINK20", "1")
from gcs.cli import main  # noqa: E402
from gcs.link import verify_mission  # noqa: E402
from gcs.mission.items import MissionItem, deg_to_e7, mavlink2 as m, wire_diff  # noqa: E402
from gcs.mission.waypoints import read_waypoints  # noqa: E402
from sitl_mock.testing import fleet  # noqa: E402

PAPER = Path(__file__).resolve().parents[1] / "examples" / "paper_site.geojson"
HOME_ALT_M = 35.0               # the mock vehicle's home altitude (AMSL), returned as item 0
CALL_TIMEOUT_S = 15.0           # one MAVSDK mission transfer (MAVSDK retries internally well within this)
#: (command, field) pairs ArduPilot (Copter) may change on storage, as verify_mission reports them: item 0
#: (home), a waypoint's radius (not kept) and hold time (whole seconds), LOITER_TIME/LAND directions ±1,
#: *_INT frames returned in their non-INT form, a DO command's frame (it keeps no position)
_NAV = ("NAV_TAKEOFF", "NAV_WAYPOINT", "NAV_LOITER_TIME", "NAV_LAND")
KNOWN_REWRITES = {("NAV_WAYPOINT", "home"), ("NAV_WAYPOINT", "param2"), ("NAV_WAYPOINT", "param1"),
                  ("NAV_LOITER_TIME", "param3"), ("NAV_LAND", "param4"), ("DO_CHANGE_SPEED", "frame"),
                  ("NAV_DELAY", "frame"),     # the start hold (gcs/mission/timing.py): no position kept
                  *((c, "frame") for c in _NAV)}


# ---------------------------------------------------------------------------- MAVSDK glue

@pytest.fixture(scope="module", autouse=True)
def mavsdk_log():
    """Keep MAVSDK's console log out of the test output; the lines are kept for failure messages."""
    lines: list[str] = []

    def keep(level, message, _file, _line):
        lines.append(f"{level.name}: {message}")
        return True
    mavsdk.log_subscribe(keep)
    yield lines
    mavsdk.log_unsubscribe()


@contextlib.contextmanager
def mission_raw(port: int, udp: bool = False):
    """MAVSDK as a ground station on the mock at 127.0.0.1:``port``: its MissionRaw plugin, destroyed on exit."""
    sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
    try:
        url = f"{'udpout' if udp else 'tcpout'}://127.0.0.1:{port}"
        assert sdk.add_any_connection(url) == mavsdk.ConnectionResult.SUCCESS, url
        system = sdk.first_autopilot(5.0)
        assert system is not None, f"MAVSDK found no autopilot on {url} within 5 s"
        yield MissionRaw(system)
    finally:
        sdk.destroy()


def _await(start, cancel, what: str):
    """Run ``start(callback)`` and wait for MAVSDK's callback; cancel and fail after CALL_TIMEOUT_S."""
    done, out = threading.Event(), {}

    def callback(result, *rest):
        out["result"], out["rest"] = result, rest
        done.set()
    start(callback)
    if not done.wait(CALL_TIMEOUT_S):
        cancel()
        pytest.fail(f"MAVSDK {what} did not finish within {CALL_TIMEOUT_S:g} s")
    assert out["result"] == MissionRawResult.SUCCESS, f"MAVSDK {what}: {out['result'].name}"
    return out["rest"]


def mavsdk_download(mr: MissionRaw) -> list[MissionItem]:
    """MAVSDK's MissionRaw.download_mission (all items, ArduPilot's home item 0 included) as gcs items."""
    items, _ud = _await(mr.download_mission_async, mr.cancel_mission_download, "download_mission")
    return [from_raw(it) for it in items]


def mavsdk_upload(mr: MissionRaw, items) -> None:
    """MAVSDK's MissionRaw.upload_mission of gcs (or MAVSDK) items, exactly as given."""
    raw = [it if isinstance(it, RawItem) else to_raw(it) for it in items]
    _await(lambda cb: mr.upload_mission_async(raw, cb), mr.cancel_mission_upload, "upload_mission")


_FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3", "param4",
           "x", "y", "z", "mission_type")


def from_raw(it: RawItem) -> MissionItem:
    """A MAVSDK MissionRaw.MissionItem (the fields of MISSION_ITEM_INT) as a gcs MissionItem."""
    return MissionItem(**{f: getattr(it, f) for f in _FIELDS})


def to_raw(it: MissionItem) -> RawItem:
    """A gcs MissionItem as a MAVSDK MissionRaw.MissionItem."""
    return RawItem(**{f: getattr(it, f) for f in _FIELDS})


def no_current(items):
    """``items`` with ``current`` cleared: it is vehicle state (the item being flown), not mission content."""
    return [MissionItem(**{f: (0 if f == "current" else getattr(it, f)) for f in _FIELDS}) for it in items]


def same_items(a, b) -> list[str]:
    """Every field of every item compared float32-aware (gcs.mission.items.wire_diff), ``current`` aside."""
    if len(a) != len(b):
        return [f"{len(a)} items != {len(b)} items"]
    return [f"item {x.seq}: {d}" for x, y in zip(no_current(a), no_current(b)) for d in wire_diff(x, y)]


def assert_verified(sent, back) -> None:
    """``back`` holds ``sent`` as ArduPilot stores it: no mismatch, only known rewrites."""
    report = verify_mission(sent, back, "ardupilot")
    assert report.ok, f"{report.summary()}: {[str(d) for d in report.mismatches]}"
    unexpected = {(d.command, d.field) for d in report.rewrites} - KNOWN_REWRITES
    assert not unexpected, f"rewrites ArduPilot is not known to make: {unexpected}"


# ---------------------------------------------------------------------------- fixtures

@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory) -> Path:
    """A real one-UAV plan of the paper site (`gcs plan --tails 0`): manifest with sysid 1, uav1.waypoints/.plan."""
    out = tmp_path_factory.mktemp("mavsdk") / "plan"
    assert main(["plan", "--quiet", "--area", str(PAPER), "--tails", "0", "--out", str(out)]) == 0
    assert (out / "uav1.waypoints").is_file() and (out / "uav1.plan").is_file()
    return out


@pytest.fixture(scope="module")
def home(plan_dir) -> tuple[float, float, float]:
    """Where the mock vehicle stands: the plan's launch point, at HOME_ALT_M AMSL."""
    h = read_waypoints(plan_dir / "uav1.waypoints").items[0]
    return h.x / 1e7, h.y / 1e7, HOME_ALT_M


def _home_item(home) -> MissionItem:
    """Item 0 as ArduPilot returns it: its home, frame GLOBAL, absolute altitude."""
    return MissionItem(0, m.MAV_FRAME_GLOBAL, m.MAV_CMD_NAV_WAYPOINT, x=deg_to_e7(home[0]), y=deg_to_e7(home[1]),
                       z=home[2])


def gcs_download(url: str, out: Path) -> list[MissionItem]:
    """`gcs download --sysid 1` into ``out``, read back with read_waypoints."""
    assert main(["download", "--connect", url, "--sysid", "1", "--out", str(out), "--quiet"]) == 0
    return list(read_waypoints(out).items)


# ---------------------------------------------------------------------------- gcs → MAVSDK

@pytest.mark.parametrize("udp", [False, True], ids=["tcp", "udp"])
def test_mavsdk_downloads_what_gcs_upload_wrote(plan_dir, home, udp, tmp_path):
    sent = list(read_waypoints(plan_dir / "uav1.waypoints").items)
    with fleet(1, udp=udp, home=home) as f:
        assert main(["upload", str(plan_dir), "--connect", f.urls[0], "--quiet"]) == 0
        with mission_raw(f.ports[0], udp) as mr:
            got = mavsdk_download(mr)
        back = gcs_download(f.urls[0], tmp_path / "back.waypoints")
    assert len(got) == len(sent)                            # MissionRaw on ArduPilot includes home (item 0)
    assert same_items(got[:1], [_home_item(home)]) == []
    assert_verified(sent, got)
    assert [(it.command, it.x, it.y) for it in got[1:]] == [(it.command, it.x, it.y) for it in sent[1:]]
    assert same_items(got, back) == []                     # both clients read the very same mission


# ---------------------------------------------------------------------------- MAVSDK → gcs

def _mavsdk_mission(home) -> tuple[list[RawItem], list[MissionItem]]:
    """What MAVSDK uploads (home placeholder, takeoff, 3 waypoints, loiter time, land; frame
    GLOBAL_RELATIVE_ALT_INT, x/y in int 1e-7 deg) and, written out by hand, what ArduPilot then holds."""
    F, C = m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, m
    lat, lon = deg_to_e7(home[0]), deg_to_e7(home[1])
    # (command, param1..4, dx, dy (1e-7 deg), z (m))  — params chosen so ArduPilot's storage shows
    rows = [(C.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 30.0),
            (C.MAV_CMD_NAV_WAYPOINT, 3, 2.5, 0, 0, 4321, 1234, 41.37),
            (C.MAV_CMD_NAV_WAYPOINT, 0, 2.5, 0, 0, 8642, -2468, 45.25),
            (C.MAV_CMD_NAV_WAYPOINT, 1.5, 2.5, 0, 0, 12963, 3702, 50.3),
            (C.MAV_CMD_NAV_LOITER_TIME, 20, 0, 0, 0, 12963, 3702, 50.3),
            (C.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0.0)]
    sent = [RawItem(seq=0, frame=m.MAV_FRAME_GLOBAL_INT, command=C.MAV_CMD_NAV_WAYPOINT, autocontinue=1,
                    x=lat, y=lon, z=0.0)]            # ArduPilot's item 0: overwritten by the vehicle's home
    for seq, (cmd, p1, p2, p3, p4, dx, dy, z) in enumerate(rows, start=1):
        sent.append(RawItem(seq=seq, frame=F, command=cmd, current=int(seq == 1), autocontinue=1, param1=p1,
                            param2=p2, param3=p3, param4=p4, x=lat + dx, y=lon + dy, z=z))
    R = m.MAV_FRAME_GLOBAL_RELATIVE_ALT                 # ArduPilot returns the non-INT frame
    held = [_home_item(home),
            MissionItem(1, R, C.MAV_CMD_NAV_TAKEOFF, x=lat, y=lon, z=30.0),
            MissionItem(2, R, C.MAV_CMD_NAV_WAYPOINT, 3.0, x=lat + 4321, y=lon + 1234, z=41.37),   # radius: not kept
            MissionItem(3, R, C.MAV_CMD_NAV_WAYPOINT, x=lat + 8642, y=lon - 2468, z=45.25),
            MissionItem(4, R, C.MAV_CMD_NAV_WAYPOINT, 1.0, x=lat + 12963, y=lon + 3702, z=50.3),  # whole seconds
            MissionItem(5, R, C.MAV_CMD_NAV_LOITER_TIME, 20.0, 0.0, 1.0, x=lat + 12963, y=lon + 3702, z=50.3),
            MissionItem(6, R, C.MAV_CMD_NAV_LAND, 0.0, 0.0, 0.0, 1.0, x=lat, y=lon, z=0.0)]   # p3/p4: direction
    return sent, held


def test_gcs_download_reads_what_mavsdk_uploaded(home, tmp_path):
    sent, held = _mavsdk_mission(home)
    with fleet(1, home=home) as f:
        with mission_raw(f.ports[0]) as mr:
            mavsdk_upload(mr, sent)
            mavsdk_back = mavsdk_download(mr)
            back = gcs_download(f.urls[0], tmp_path / "from_mavsdk.waypoints")
    assert same_items(back, held) == []
    assert_verified([from_raw(it) for it in sent], back)
    assert same_items(back, mavsdk_back) == []             # and MAVSDK reads back what gcs reads


def test_mavsdk_import_of_the_written_plan_uploads_what_uav1_waypoints_holds(plan_dir, home, tmp_path):
    expected = list(read_waypoints(plan_dir / "uav1.waypoints").items)
    with fleet(1, home=home) as f:
        with mission_raw(f.ports[0]) as mr:
            imported = mr.import_qgroundcontrol_mission(str(plan_dir / "uav1.plan")).mission_items
            got = [from_raw(it) for it in imported]
            # MAVSDK reads the .plan as the .waypoints (its home item 0 from plannedHomePosition, frame aside)
            assert (got[0].command, got[0].x, got[0].y) == (expected[0].command, expected[0].x, expected[0].y)
            assert same_items(got[1:], expected[1:]) == []
            mavsdk_upload(mr, imported)
        back = gcs_download(f.urls[0], tmp_path / "imported.waypoints")
    assert same_items(back[:1], [_home_item(home)]) == []
    assert_verified(expected, back)
