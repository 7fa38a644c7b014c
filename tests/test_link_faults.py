"""Every QGroundControl MockLink failure mode, played by sitl_mock, has a clear outcome in gcs.link:
success after retries, or an UploadError saying precisely what happened and what the vehicle holds."""

from __future__ import annotations

import re

import pytest

from gcs.config import LinkConfig
from gcs.errors import UploadError
from gcs.link import connect, download_mission, upload_mission, verify_mission
from sitl_mock import FailMode as F, Timing
from sitl_mock.dialect import mavlink2 as m
from sitl_mock.testing import fleet, replace_vehicle, sample_mission

CFG = LinkConfig(timeout_s=0.1, min_timeout_s=0.02, max_retries=4, final_ack_retries=2,
                 heartbeat_timeout_s=3.0)
TIMING = Timing(rerequest_s=0.3, upload_timeout_s=1.0, heartbeat_s=0.5, position_s=0.5)
MISSION = sample_mission(4)          # home, takeoff, 4 waypoints, loiter, land: 8 items


def _upload(mode: F, fail_ack: int = m.MAV_MISSION_ERROR):
    """Upload MISSION to a vehicle failing with ``mode``; returns (result or exception, read-back)."""
    with fleet(timing=TIMING, fail=mode, fail_ack=fail_ack) as f, connect(f.urls[0], config=CFG) as link:
        try:
            outcome = upload_mission(link, 1, MISSION.items)
        except UploadError as exc:
            outcome = exc
        replace_vehicle(f, 1, fail=F.FailNone)
        back = download_mission(link, 1)
    return outcome, back


def _download(mode: F, fail_ack: int = m.MAV_MISSION_ERROR):
    with fleet(timing=TIMING) as f, connect(f.urls[0], config=CFG) as link:
        upload_mission(link, 1, MISSION.items)
        replace_vehicle(f, 1, fail=mode, fail_ack=fail_ack)
        try:
            return download_mission(link, 1)
        except UploadError as exc:
            return exc


# ------------------------------------------------------------------ writes (upload)
# FailWriteRequest1NoResponse: the vehicle never asks for item 1; resending item 0 draws its INVALID_SEQUENCE,
# which says it holds item 0, so item 1 is sent unasked and accepted: the upload completes.
WRITE_OK = [F.FailWriteMissionCountFirstResponse, F.FailWriteFinalAckNoResponse, F.FailWriteRequest1NoResponse]


@pytest.mark.parametrize("mode", WRITE_OK)
def test_write_faults_that_retries_overcome_end_with_the_mission_on_board(mode):
    outcome, back = _upload(mode)
    assert not isinstance(outcome, Exception), outcome
    assert outcome.resends >= 1
    assert verify_mission(MISSION.items, back, "ardupilot").ok
    if mode is F.FailWriteFinalAckNoResponse:
        assert "no final MISSION_ACK" in outcome.warnings[0] and "read-back confirms all 8 items" in outcome.warnings[0]


WRITE_FAIL = [
    (F.FailWriteMissionCountNoResponse, r"sysid 1: no MISSION_REQUEST after 5 MISSION_COUNT", 1),
    (F.FailWriteRequest0IncorrectSequence,
     r"sysid 1: (upload stalled: no progress past item 1 .*INVALID_SEQUENCE.*|the vehicle cancelled the upload.*)"
     r"partial mission, 0 of 8 items — upload again", 1),
    (F.FailWriteRequest1IncorrectSequence,
     r"sysid 1: (upload stalled: no progress past item 2 .*INVALID_SEQUENCE.*|the vehicle cancelled the upload.*)"
     r"partial mission, 1 of 8 items — upload again", 1),
    (F.FailWriteRequest0ErrorAck,
     r"sysid 1: the vehicle refused the 8-item mission before asking for any item \(MAV_MISSION_ERROR\)", 1),
    (F.FailWriteRequest1ErrorAck,
     r"sysid 1: the vehicle answered item 0 \(NAV_WAYPOINT\) with MAV_MISSION_ERROR — partial mission, 0 of 8", 1),
    (F.FailWriteFinalAckErrorAck, r"sysid 1: the vehicle rejected the mission at the end \(MAV_MISSION_ERROR\)", 8),
    (F.FailWriteFinalAckMissingRequests,
     r"sysid 1: the vehicle acknowledged the mission after asking for only 3 of 8 items — "
     r"partial mission, 3 of 8 items — upload again", 3),
]


@pytest.mark.parametrize("mode, pattern, held", WRITE_FAIL)
def test_write_faults_fail_precisely_and_the_vehicle_holds_what_the_message_says(mode, pattern, held):
    outcome, back = _upload(mode)
    assert isinstance(outcome, UploadError)
    assert outcome.args[0] == outcome.args[0].strip()
    assert re.match(pattern, str(outcome)), str(outcome)
    assert len(back) == held


def test_an_error_ack_names_the_result_the_vehicle_sent():
    outcome, _ = _upload(F.FailWriteRequest1ErrorAck, m.MAV_MISSION_INVALID_PARAM1)
    assert "MAV_MISSION_INVALID_PARAM1" in str(outcome)


# ------------------------------------------------------------------ reads (download)
READ_OK = [F.FailReadRequestListFirstResponse, F.FailReadRequest1FirstResponse]


@pytest.mark.parametrize("mode", READ_OK)
def test_read_faults_that_retries_overcome_return_the_whole_mission(mode):
    back = _download(mode)
    assert not isinstance(back, Exception), back
    assert verify_mission(MISSION.items, back, "ardupilot").ok


READ_FAIL = [
    (F.FailReadRequestListNoResponse, r"sysid 1: no MISSION_COUNT after 5 MISSION_REQUEST_LIST \(mission download\)"),
    (F.FailReadRequest0NoResponse, r"sysid 1: mission download failed at item 0 of 8: no answer to "
                                   r"MISSION_REQUEST_INT 0 after 5 tries"),
    (F.FailReadRequest1NoResponse, r"sysid 1: mission download failed at item 1 of 8: no answer"),
    (F.FailReadRequest0IncorrectSequence, r"sysid 1: mission download failed at item 0 of 8: it answers "
                                          r"MISSION_REQUEST_INT 0 with item 1"),
    (F.FailReadRequest1IncorrectSequence, r"sysid 1: mission download failed at item 1 of 8: it answers "
                                          r"MISSION_REQUEST_INT 1 with item 2"),
    (F.FailReadRequest0ErrorAck, r"sysid 1: the vehicle refused mission item 0 of 8: MAV_MISSION_ERROR"),
    (F.FailReadRequest1ErrorAck, r"sysid 1: the vehicle refused mission item 1 of 8: MAV_MISSION_ERROR"),
]


@pytest.mark.parametrize("mode, pattern", READ_FAIL)
def test_read_faults_fail_precisely(mode, pattern):
    out = _download(mode)
    assert isinstance(out, UploadError)
    assert re.match(pattern, str(out)), str(out)


def test_every_qgroundcontrol_failure_mode_is_covered_here():
    covered = set(WRITE_OK) | set(READ_OK) | {row[0] for row in WRITE_FAIL + READ_FAIL}
    assert covered == set(F) - {F.FailNone}
    assert len(covered) == 19        # MockLinkMissionItemHandler::FailureMode_t without FailNone
