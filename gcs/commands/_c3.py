"""In-flight watch of constraint C3: every tail within the A2A range r_ij of the head (eq. 8).

:class:`C3Watch` is fed the swarm's telemetry at each poll of ``gcs fly``; while the head and a tail
are both airborne it measures their distance (WGS 84 geodesic on the ground, plus the difference of
their altitudes above mean sea level), prints a line when a tail goes beyond r_ij and when it comes
back, and sums the time spent beyond.  Launch spots stand inside r_ij of each other, so only the
airborne time counts.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from pyproj import Geod

_GEOD = Geod(ellps="WGS84")


def distance_m(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    """3D distance between two (lat, lon, alt above home, alt AMSL) positions."""
    ground = _GEOD.inv(a[1], a[0], b[1], b[0])[2]
    return math.hypot(ground, a[3] - b[3])


@dataclass
class TailRecord:
    """One tail's distances to the head while both flew."""

    max_m: float = 0.0
    together_s: float = 0.0
    beyond_s: float = 0.0
    breaches: int = 0
    beyond: bool = False
    t_beyond: float = field(default=0.0)


class C3Watch:
    """Watch head–tail distances against ``range_m``; ``say`` prints one line (breach / back in range)."""

    def __init__(self, head: int, tails: list[int], range_m: float, say=print) -> None:
        self.head, self.range_m, self.say = head, range_m, say
        self.tails = {s: TailRecord() for s in tails}
        self._t_last: float | None = None

    def update(self, tel: dict, now: float | None = None) -> None:
        now = time.monotonic() if now is None else now
        dt = 0.0 if self._t_last is None else now - self._t_last
        self._t_last = now
        h = tel.get(self.head)
        for s, rec in self.tails.items():
            t = tel.get(s)
            if h is None or t is None or not (h.airborne and t.airborne and h.armed and t.armed):
                continue
            d = distance_m(h.position, t.position)
            rec.max_m = max(rec.max_m, d)
            rec.together_s += dt
            if d > self.range_m:
                rec.beyond_s += dt
                if not rec.beyond:
                    rec.beyond, rec.breaches, rec.t_beyond = True, rec.breaches + 1, now
                    self.say(f"C3 breach: sysid {s} is {d:.1f} m from the head (sysid {self.head}), beyond "
                             f"r_ij = {self.range_m:.1f} m")
            elif rec.beyond:
                rec.beyond = False
                self.say(f"C3: sysid {s} back within r_ij ({d:.1f} m) after {now - rec.t_beyond:.1f} s")

    @property
    def breached(self) -> list[int]:
        return [s for s, rec in self.tails.items() if rec.breaches]

    def summary(self) -> list[str]:
        lines = []
        for s, rec in self.tails.items():
            share = 100.0 * rec.beyond_s / rec.together_s if rec.together_s > 0 else 0.0
            lines.append(f"C3 sysid {s}: farthest {rec.max_m:.1f} m from the head (r_ij {self.range_m:.1f} m); "
                         f"beyond it {rec.beyond_s:.1f} s = {share:.0f} % of {rec.together_s:.1f} s flown together"
                         + (f", {rec.breaches} breach{'es' if rec.breaches > 1 else ''}" if rec.breaches else ""))
        return lines
