"""MAVLink 2 signing: keys from a file or $GCS_SIGNING_KEY, one monotonic timestamp across links,
signed uploads to a vehicle that requires signing, and unsigned / wrong-key uploads that fail saying so."""

from __future__ import annotations

import hashlib
import struct

import pytest

from gcs.config import LinkConfig
from gcs.errors import ConfigError, LinkError, UploadError
from gcs.link import CLOCK, connect, download_mission, load_key, parse_key, upload_mission, verify_mission
from gcs.link.signing import Verifier, is_signed
from sitl_mock.testing import fleet, sample_mission

KEY = hashlib.sha256(b"swarm key").digest()
CFG = LinkConfig(timeout_s=0.1, min_timeout_s=0.02, max_retries=4, heartbeat_timeout_s=1.5)


def test_key_is_read_from_a_file_or_the_environment(tmp_path):
    f = tmp_path / "key.hex"
    f.write_text(KEY.hex().upper() + "\n")
    assert load_key(f) == KEY
    assert load_key(None, env={"GCS_SIGNING_KEY": KEY.hex()}) == KEY
    assert load_key(None, env={}) is None


@pytest.mark.parametrize("text, why", [("zz" * 32, "not hexadecimal"), ("ab" * 31, "got 62 characters")])
def test_malformed_keys_are_refused_naming_the_source(text, why):
    with pytest.raises(ConfigError, match=rf"^\$GCS_SIGNING_KEY: .*{why}"):
        load_key(None, env={"GCS_SIGNING_KEY": text})
    with pytest.raises(ConfigError, match="key.hex: signing key file not found"):
        load_key("key.hex")


def test_signed_upload_to_a_vehicle_that_requires_signing_works():
    mission = sample_mission(12)
    with fleet(signing_key=KEY, require_signing=True) as f, connect(f.urls[0], signing_key=KEY, config=CFG) as link:
        upload_mission(link, 1, mission.items)
        back = download_mission(link, 1)
        assert link.bad_signatures == {}
        assert link.vehicles[1].signed
    assert verify_mission(mission.items, back, "ardupilot").ok
    assert f.vehicles[0].checker.rejected == {"unsigned": 0, "bad_signature": 0, "replay": 0}


def test_unsigned_upload_to_a_signing_vehicle_fails_suggesting_to_check_the_key():
    with fleet(signing_key=KEY, require_signing=True) as f, connect(f.urls[0], config=CFG) as link:
        with pytest.raises(UploadError, match=r"sysid 1: no MISSION_REQUEST after 5 MISSION_COUNT .*signs its "
                                              r"packets.*check the signing key"):
            upload_mission(link, 1, sample_mission(3).items)
    assert f.vehicles[0].checker.rejected["unsigned"] >= 5


def test_wrong_key_upload_fails_suggesting_to_check_the_key():
    wrong = hashlib.sha256(b"another key").digest()
    with fleet(signing_key=KEY, require_signing=True) as f, connect(f.urls[0], signing_key=wrong, config=CFG) as link:
        with pytest.raises(LinkError, match=r"sysid 1: no HEARTBEAT .*failed the MAVLink 2 signature check.*"
                                            r"check the signing key"):
            upload_mission(link, 1, sample_mission(3).items)
        assert link.bad_signatures[1] >= 1


def test_one_monotonic_timestamp_is_shared_by_every_link():
    with fleet(2, signing_key=KEY) as f:
        links = [connect(u, signing_key=KEY, config=CFG) for u in f.urls]
        sent: list[tuple[int, int]] = []
        for i, lk in enumerate(links):
            write = lk.transport.write
            lk.transport.write = lambda buf, i=i, write=write: (sent.append((i, buf)), write(buf))[1]
        for _ in range(20):
            for lk in links:
                lk._send_heartbeat()
        for lk in links:
            lk.close()
    stamps = [struct.unpack("<Q", bytes(buf[-12:-6]) + b"\0\0")[0] for _, buf in sent if is_signed(buf)]
    assert len(stamps) >= 40 and {i for i, _ in sent} == {0, 1}
    assert all(b > a for a, b in zip(stamps, stamps[1:]))        # strictly increasing across both links
    assert CLOCK.next() > stamps[-1]


def test_verifier_rejects_replays_and_forgeries_without_locking_out_the_stream():
    from sitl_mock.dialect import mavlink2 as m, new_mav
    mav = new_mav(1, 1)
    mav.signing.secret_key, mav.signing.sign_outgoing = KEY, True
    mav.signing.timestamp = CLOCK.next() + 10_000
    first = m.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3).pack(mav)
    forged = new_mav(1, 1)
    forged.signing.secret_key, forged.signing.sign_outgoing = b"x" * 32, True
    forged.signing.timestamp = mav.signing.timestamp + 10 ** 9
    v = Verifier(KEY)
    assert v.check(m.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3).pack(forged), 1, 1) == "bad signature"
    assert v.check(first, 1, 1) is None
    assert v.check(first, 1, 1) == "replay"
    assert v.check(m.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3).pack(mav), 1, 1) is None
    assert parse_key(KEY.hex(), "test") == KEY
