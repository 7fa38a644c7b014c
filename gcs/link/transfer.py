"""What upload and download share: mission types, result names, the retransmission timeout, readiness."""

from __future__ import annotations


import statistics
from collections import deque
from dataclasses import dataclass
from typing import Callable

from ..errors import UploadError
from .connection import Link, VehicleInfo, m

MISSION, FENCE, RALLY = m.MAV_MISSION_TYPE_MISSION, m.MAV_MISSION_TYPE_FENCE, m.MAV_MISSION_TYPE_RALLY
TYPE_NAMES = {MISSION: "mission", FENCE: "fence", RALLY: "rally"}
_REQUESTS = ("MISSION_REQUEST", "MISSION_REQUEST_INT")
#: download: items requested at once (ArduPilot answers each request on its own)
DOWNLOAD_WINDOW = 8
Progress = Callable[[int, int], None]


def result_name(result: int) -> str:
    """MAV_MISSION_RESULT name, e.g. 'MAV_MISSION_NO_SPACE'."""
    entry = m.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT {result}"


@dataclass(frozen=True)
class UploadResult:
    """A finished upload: items sent, time taken (s), resends, and anything worth a warning."""

    sysid: int
    mission_type: int
    count: int
    elapsed_s: float
    resends: int
    autopilot: str
    warnings: tuple[str, ...] = ()
    #: per answered request: seconds from the link reading the request to our item being written
    response_s: tuple[float, ...] = ()


class VehicleBusy(UploadError):
    """The vehicle DENIED a download: it is receiving an upload."""


class _Rto:
    """Retransmission timeout: median + 4·MAD of the last round trips, within [lo, hi], ×1.5 per timeout.

    A median rather than RFC 6298's running mean, because the vehicle re-asks on its own timer
    (ArduPilot: every second): when its first request is lost, the re-request arrives a second
    after our item and looks like a 1-s round trip.  Such samples are a minority (a lost request),
    so the median ignores them; a mean would let them push the timeout past the vehicle's own,
    where every lost request again reads as a 1-s round trip.  Samples are kept on the link, so
    the next transfer starts from what this one measured.
    """

    #: growth of the wait on each timeout: a lossy radio, not a congested network, so gentler than TCP's 2
    BACKOFF = 1.5
    WINDOW = 15

    def __init__(self, lo: float, hi: float, link: Link | None = None) -> None:
        self.lo, self.hi = lo, max(lo, hi)
        self.link = link
        known = getattr(link, "rtt_samples", None)
        self.samples: deque[float] = known if known is not None else deque(maxlen=self.WINDOW)
        if link is not None:
            link.rtt_samples = self.samples
        self.base = self.value = self._from_samples()

    def _from_samples(self) -> float:
        if not self.samples:
            return self.hi
        med = statistics.median(self.samples)
        mad = statistics.median(abs(x - med) for x in self.samples)
        return min(self.hi, max(self.lo, med + 4 * mad))

    def sample(self, rtt: float) -> None:
        self.samples.append(rtt)
        self.base = self.value = self._from_samples()

    def backoff(self) -> None:
        self.value = min(self.hi, self.value * self.BACKOFF)

    def reset(self) -> None:
        """Progress was made: back to the measured timeout."""
        self.value = self.base


def ready_vehicle(link: Link, sysid: int) -> VehicleInfo:
    """Wait for the vehicle's HEARTBEAT, then for it to leave BOOT (bounded by the LinkConfig)."""
    cfg = link.config
    info = link.wait_heartbeat(sysid, cfg.heartbeat_timeout_s)
    if info.booting:
        info = link.wait_heartbeat(sysid, cfg.boot_wait_s, ready=True)
    return info
