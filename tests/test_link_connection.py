"""Connection strings as pymavlink/MAVProxy write them, and discovery by HEARTBEAT sysid on every transport."""

from __future__ import annotations

import os
import socket
import time

import pytest

from gcs.config import LinkConfig, config_from_mapping
from gcs.errors import ConfigError
from gcs.link import ConnectionSpec, connect, discover, parse_url
from sitl_mock.dialect import mavlink2 as m, new_mav
from sitl_mock.testing import fleet


@pytest.mark.parametrize("url, spec", [
    ("tcp:127.0.0.1:5760", ConnectionSpec("tcp", "127.0.0.1", 5760)),
    ("udpin:0.0.0.0:14550", ConnectionSpec("udpin", "0.0.0.0", 14550)),
    ("udp::14550", ConnectionSpec("udpin", "0.0.0.0", 14550)),
    ("udpout:10.0.0.5:14555", ConnectionSpec("udpout", "10.0.0.5", 14555)),
    ("/dev/ttyUSB0:57600", ConnectionSpec("serial", device="/dev/ttyUSB0", baud=57600)),
    ("/dev/ttyACM1,115200", ConnectionSpec("serial", device="/dev/ttyACM1", baud=115200)),
    ("/dev/ttyS0", ConnectionSpec("serial", device="/dev/ttyS0", baud=57600)),
    ("COM3:921600", ConnectionSpec("serial", device="COM3", baud=921600)),
])
def test_connection_strings_parse_as_mavproxy_writes_them(url, spec):
    assert parse_url(url) == spec


@pytest.mark.parametrize("url", ["tcp:localhost", "http://x:80", "tcp:1.2.3.4:70000", ""])
def test_bad_connection_strings_say_what_is_expected(url):
    with pytest.raises(ConfigError, match="tcp:HOST:PORT|out of range"):
        parse_url(url)


def test_link_section_of_the_config_is_validated():
    assert config_from_mapping({"link": {"max_retries": 3}}).link.max_retries == 3
    with pytest.raises(ConfigError, match="link.timeout_s"):
        config_from_mapping({"link": {"timeout_s": -1}})


def test_discover_finds_each_vehicle_by_its_heartbeat_sysid():
    with fleet(3, sysid_base=21) as f:
        links = [connect(u) for u in f.urls]
        try:
            found = {s: info for lk in links for s, info in discover(lk, 2.0, expect=1).items()}
        finally:
            for lk in links:
                lk.close()
    assert sorted(found) == [21, 22, 23]
    assert all(i.autopilot_name == "ardupilot" and not i.booting and not i.armed for i in found.values())


def test_udpin_link_hears_a_vehicle_and_answers_its_address():
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    free = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    free.bind(("127.0.0.1", 0))
    port = free.getsockname()[1]
    free.close()
    with connect(f"udpin:127.0.0.1:{port}", config=LinkConfig()) as link:
        mav = new_mav(42, 1)
        probe.sendto(m.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3).pack(mav), ("127.0.0.1", port))
        assert 42 in discover(link, 2.0, expect=1)
        probe.settimeout(2)
        reply = mav.parse_buffer(probe.recvfrom(4096)[0])  # our own HEARTBEAT comes back to the vehicle
        assert reply[0].get_type() == "HEARTBEAT" and reply[0].get_srcSystem() == 255


def test_serial_link_reads_and_writes_a_tty():
    master, slave = os.openpty()
    with connect(f"{os.ttyname(slave)}:115200") as link:
        mav = new_mav(7, 1)
        os.write(master, m.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(mav))
        info = discover(link, 2.0, expect=1)[7]
        assert info.autopilot_name == "px4"
        deadline, data = time.monotonic() + 2, b""
        while time.monotonic() < deadline and not data:
            data = os.read(master, 4096)
        assert mav.parse_buffer(data)[0].get_type() == "HEARTBEAT"
    os.close(master)
    os.close(slave)
