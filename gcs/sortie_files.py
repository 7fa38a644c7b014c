"""Mission file names and the manifest's sorties (issue 13), shared by the writer, the review and the link.

A plan flown in one sortie keeps the single layout: ``uav<sysid>.waypoints`` /
``.plan``, and ``manifest.uavs[]`` names each UAV's files.  A plan split into
S > 1 sorties writes ``uav<sysid>_s<k>.waypoints`` / ``.plan`` for k = 1..S; its
``manifest.uavs[]`` then holds only what every sortie shares (slot, launch spot)
and ``manifest.sorties[k-1]`` lists that sortie's HPs, route and files.  A tool
that does not know sorties finds no ``file`` in ``uavs[]`` and refuses, rather
than flying one sortie believing it the whole plan.

:func:`sortie_manifest` turns the manifest of a multi-sortie plan into the
single-sortie manifest of sortie k, which the review and ``gcs upload`` /
``gcs fly`` read as they read any plan.
"""

from __future__ import annotations

import copy
from pathlib import Path

from .errors import MissionFormatError


def mission_file(sysid: int, sortie: int | None = None, ext: str = "waypoints") -> str:
    """``uav<sysid>.<ext>``, or ``uav<sysid>_s<k>.<ext>`` for sortie k of a multi-sortie plan."""
    return f"uav{sysid}.{ext}" if sortie is None else f"uav{sysid}_s{sortie}.{ext}"


def sortie_count(manifest: dict) -> int:
    """Number of sorties of a plan manifest (1 for the single layout)."""
    sorties = manifest.get("sorties") if isinstance(manifest, dict) else None
    return len(sorties) if isinstance(sorties, list) and sorties else 1


def sortie_manifest(manifest: dict, sortie: int | None, where: str | Path = "") -> dict:
    """The manifest of sortie ``sortie`` (1-based) as a single-sortie manifest.

    A single-sortie plan is returned as it is for ``sortie`` None or 1.  A plan
    of several sorties needs ``sortie``: its HPs, route, return and per-UAV
    files become the top-level ``hovering_points``, ``route``, ``mission.return``
    and ``uavs[].file`` / ``plan_file`` / ``items``; ``all_hovering_points`` keeps
    every HP of the plan (coverage is the plan's, over all sorties) and
    ``sortie`` = {"index": k, "of": S}.  MissionFormatError otherwise.
    """
    n = sortie_count(manifest)
    where = f"{where}: " if str(where) else ""
    if sortie is not None and not 1 <= sortie <= n:
        raise MissionFormatError(f"{where}--sortie {sortie}: the plan has {n} sortie{'s' if n > 1 else ''} "
                                 f"(give 1{f'–{n}' if n > 1 else ''})")
    if n == 1 and not isinstance(manifest.get("sorties"), list):
        return manifest
    if sortie is None:
        raise MissionFormatError(f"{where}the plan is split into {n} sorties: give --sortie K (1–{n}); fly them one "
                                 "after the other, landing and recharging in between")
    try:
        s = manifest["sorties"][sortie - 1]
        files = {int(u["sysid"]): u for u in s["uavs"]}
        m = copy.deepcopy(manifest)
        m["all_hovering_points"] = m.get("hovering_points", [])
        m["hovering_points"] = copy.deepcopy(s["hovering_points"])
        m["route"] = {**m.get("route", {}), **copy.deepcopy(s["route"])}
        m.setdefault("mission", {}).update({k: s[k] for k in ("return", "return_note") if k in s})
        m["uavs"] = [{**u, **{k: v for k, v in files[int(u["sysid"])].items() if k != "sysid"}}
                     for u in m["uavs"]]
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise MissionFormatError(f"{where}manifest.json sortie {sortie} is malformed ({exc!r}); re-run gcs plan") \
            from None
    m["sortie"] = {"index": sortie, "of": n}
    return m
