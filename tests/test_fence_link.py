"""Fence and rally on the link (issue 12): sitl_mock stores and returns them as ArduCopter does, and
`gcs upload` uploads, reads back and verifies them.

What real ArduCopter SITL (V4.7.0-dev) was seen doing, quoted in the issue: fence and rally items are
asked for with MISSION_REQUEST (not _INT); a fence upload is validated as a whole — a polygon whose
vertex count (param1) does not match is refused with ACK 1 and "Fence validation failed", and the
previous fence stays; fence items come back in frame 0 with params 2–4 = 0, param1 = the vertex
count, in upload order, a circle's radius as a float32; a rally point in frame 6 comes back in frame 3
with its altitude truncated to whole metres (20.7 → 20).
"""

from __future__ import annotations

import contextlib
import json

import numpy as np
import pytest

from gcs.cli import main
from gcs.errors import UploadError
from gcs.link import FENCE, RALLY, connect, download_mission, upload_mission, verify_mission
from gcs.mission.items import MissionItem, mavlink2 as C
from gcs.mission.qgc_plan import fence_circle, fence_polygon
from sitl_mock.testing import fleet
from test_sitl_mock import RawGcs, download_raw, item_msg, upload_raw

LAT, LON = -35.363261, 149.165230
FENCE_PARAMS = ("FENCE_ENABLE", "FENCE_TYPE", "FENCE_ALT_MAX", "FENCE_MARGIN", "FENCE_ACTION")


def _seq(items):
    return tuple(MissionItem(i, it.frame, it.command, *it.params, it.x, it.y, it.z, it.autocontinue, int(i == 0),
                             it.mission_type) for i, it in enumerate(items))


def _square(d=1e-3, inclusion=True):
    return fence_polygon([(LAT - d, LON - d), (LAT - d, LON + d), (LAT + d, LON + d), (LAT + d, LON - d)], inclusion)


def _fence():
    triangle = fence_polygon([(LAT, LON), (LAT + 2e-4, LON), (LAT, LON + 2e-4)], inclusion=False)
    return _seq(list(_square()) + list(triangle) + [fence_circle(LAT, LON, 123.456789, inclusion=False)])


def _rally(alt=20.7):
    return _seq([MissionItem(0, C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, C.MAV_CMD_NAV_RALLY_POINT,
                             x=round(LAT * 1e7), y=round(LON * 1e7), z=alt, autocontinue=0,
                             mission_type=C.MAV_MISSION_TYPE_RALLY)])


def test_the_mock_asks_for_fence_and_rally_items_with_mission_request_not_int():
    with fleet() as f:
        g = RawGcs(f.ports[0])
        fence = [item_msg(i, C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, p=(3, 0, 0, 0), mtype=FENCE)
                 for i in range(3)]
        ack, reqs = upload_raw(g, fence, mtype=FENCE)
        assert ack.type == C.MAV_MISSION_ACCEPTED and [r.get_type() for r in reqs] == ["MISSION_REQUEST"] * 3
        ack, reqs = upload_raw(g, [item_msg(0, C.MAV_CMD_NAV_RALLY_POINT, mtype=RALLY)], mtype=RALLY)
        assert ack.type == C.MAV_MISSION_ACCEPTED and [r.get_type() for r in reqs] == ["MISSION_REQUEST"]
        g.close()


def test_fence_items_come_back_in_frame_0_with_vertex_counts_in_upload_order_and_float32_radius():
    with fleet() as f:
        g = RawGcs(f.ports[0])
        sent = [item_msg(0, C.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, p=(123.456789, 7, 8, 9), mtype=FENCE)] + \
               [item_msg(i + 1, C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, p=(3.0, 5, 6, 7), z=33.0, mtype=FENCE)
                for i in range(3)]
        assert upload_raw(g, sent, mtype=FENCE)[0].type == C.MAV_MISSION_ACCEPTED
        back = download_raw(g, FENCE)
        assert [b.command for b in back] == [s.command for s in sent]
        assert [(b.x, b.y) for b in back] == [(s.x, s.y) for s in sent]
        assert {b.frame for b in back} == {C.MAV_FRAME_GLOBAL}
        assert all((b.param2, b.param3, b.param4) == (0, 0, 0) for b in back)
        assert [b.param1 for b in back[1:]] == [3.0] * 3
        assert back[0].param1 == float(np.float32(123.456789)) != 123.456789
        g.close()


def test_a_fence_with_a_wrong_vertex_count_is_refused_whole_and_the_old_fence_stays():
    with fleet() as f:
        g = RawGcs(f.ports[0])
        good = [item_msg(i, C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, p=(3, 0, 0, 0), mtype=FENCE) for i in range(3)]
        assert upload_raw(g, good, mtype=FENCE)[0].type == C.MAV_MISSION_ACCEPTED
        bad = [item_msg(i, C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, p=(5, 0, 0, 0), mtype=FENCE) for i in range(4)]
        ack, reqs = upload_raw(g, bad, mtype=FENCE)
        assert len(reqs) == 4 and ack.type == C.MAV_MISSION_ERROR == 1
        assert g.recv({"STATUSTEXT"}, where=lambda t: t.text == "Fence validation failed") is not None
        back = download_raw(g, FENCE)
        assert [(b.x, b.param1) for b in back] == [(it.x, 3.0) for it in good]     # the previous fence, intact
        g.close()


def test_rally_frame_6_comes_back_as_3_with_the_altitude_truncated_to_whole_metres():
    with fleet() as f:
        g = RawGcs(f.ports[0])
        sent = [item_msg(0, C.MAV_CMD_NAV_RALLY_POINT, z=20.7, mtype=RALLY),
                item_msg(1, C.MAV_CMD_NAV_RALLY_POINT, z=-3.9, mtype=RALLY)]
        assert sent[0].frame == C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT == 6
        assert upload_raw(g, sent, mtype=RALLY)[0].type == C.MAV_MISSION_ACCEPTED
        back = download_raw(g, RALLY)
        assert [b.frame for b in back] == [C.MAV_FRAME_GLOBAL_RELATIVE_ALT] * 2 and [b.z for b in back] == [20.0, -3.0]
        g.close()


def test_fence_and_rally_upload_read_back_and_verify_with_ardupilots_rewrites():
    with fleet() as f:
        link = connect(f.urls[0])
        try:
            fence, rally = _fence(), _rally()
            upload_mission(link, 1, fence, mission_type=FENCE)
            upload_mission(link, 1, rally, mission_type=RALLY)
            fback = download_mission(link, 1, mission_type=FENCE)
            rback = download_mission(link, 1, mission_type=RALLY)
            fr, rr = verify_mission(fence, fback, "ardupilot"), verify_mission(rally, rback, "ardupilot")
            assert fr.ok and rr.ok
            assert {d.field for d in rr.rewrites} >= {"frame", "z"}        # 6 → 3, 20.7 → 20
            assert [it.command for it in fback] == [it.command for it in fence]
            wrong = list(fback)
            wrong[2] = MissionItem(2, wrong[2].frame, wrong[2].command, wrong[2].param1, x=wrong[2].x + 10,
                                   y=wrong[2].y, mission_type=FENCE)
            assert not verify_mission(fence, wrong, "ardupilot").ok        # a moved vertex is a mismatch
        finally:
            link.close()


def test_upload_of_a_refused_fence_names_the_vehicle_and_says_the_old_fence_stays():
    with fleet() as f:
        link = connect(f.urls[0])
        try:
            upload_mission(link, 1, _fence(), mission_type=FENCE)
            bad = list(_square())
            bad = _seq([MissionItem(0, it.frame, it.command, 5.0, x=it.x, y=it.y, autocontinue=0,
                                    mission_type=FENCE) for it in bad])
            with pytest.raises(UploadError, match=r"sysid 1: .*keeps its previous fence.*Fence validation failed"):
                upload_mission(link, 1, bad, mission_type=FENCE)
            assert verify_mission(_fence(), download_mission(link, 1, mission_type=FENCE), "ardupilot").ok
        finally:
            link.close()


def test_gcs_upload_puts_every_uavs_fence_and_rally_on_its_vehicle_and_verifies_them(tmp_path, capsys):
    out = tmp_path / "plan"
    assert main(["plan", "--quiet", "--area", "examples/paper_site.geojson", "--out", str(out)]) == 0
    man = json.loads((out / "manifest.json").read_text())
    with contextlib.ExitStack() as stack:
        urls, fleets = [], {}
        for u in man["uavs"]:
            fl = stack.enter_context(fleet(1, sysid_base=u["sysid"], home=(u["launch"]["lat"], u["launch"]["lon"], 0.0)))
            urls += ["--connect", fl.urls[0]]
            fleets[u["sysid"]] = fl
        assert main(["upload", str(out), "--quiet"] + urls) == 0
        for u in man["uavs"]:
            v = fleets[u["sysid"]].vehicle(u["sysid"])
            n_fence = len(u["fence"]["inclusion"]) + sum(len(e) for e in u["fence"]["exclusions"])
            assert len(v.items[FENCE]) == n_fence and len(v.items[RALLY]) == 1
            assert v.items[RALLY][0].z == u["rally"][0]["alt_m"]
            # the parameters that make ArduCopter enforce that fence, set with it and read back
            held = fleets[u["sysid"]].call(lambda v=v: {k: v.params[k] for k in FENCE_PARAMS})
            assert held == {"FENCE_ENABLE": 1, "FENCE_TYPE": 1 | 4, "FENCE_ALT_MAX": u["fence"]["ceiling_m"],
                            "FENCE_MARGIN": 2.0, "FENCE_ACTION": 5}          # a planned return: no straight RTL
            assert held["FENCE_MARGIN"] < u["fence"]["margin_m"]
        text = capsys.readouterr().out
        assert text.count("rally 1 items verified") == 5 and text.count("set FENCE_ENABLE 0 -> 1") == 5
        # a parameter that does not stick fails that vehicle's upload, naming it
        first = man["uavs"][0]
        fl, sysid = fleets[first["sysid"]], first["sysid"]
        v = fl.vehicle(sysid)
        fl.call(lambda: (v.params.kinds.update(FENCE_ALT_MAX=C.MAV_PARAM_TYPE_INT8), v.params.values.update(
            FENCE_ALT_MAX=100.0)))                               # an int8 holds at most 127
        assert main(["upload", str(out), "--quiet"] + urls) == 1
        err = capsys.readouterr().err
        assert (f"sysid {sysid}: fence parameters: set FENCE_ALT_MAX to {first['fence']['ceiling_m']:g} but the "
                "vehicle holds 127") in err and "not enforced as planned" in err
        assert err.count("gcs: error:") == 1
