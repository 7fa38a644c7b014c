"""Fault injection: a lossy, duplicating, reordering, slow link, and QGroundControl's failure modes.

:class:`LinkFaults` decides the fate of every MAVLink packet, in each direction on its own:
dropped with probability ``loss``, sent twice with probability ``duplicate``, held back behind
the next packet with probability ``reorder``, and delayed by ``latency_ms``.

:class:`FailMode` lists the failure modes of QGroundControl's mock link
(``MockLinkMissionItemHandler::FailureMode_t``); the mission server applies one on demand.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np


class FailMode(enum.Enum):
    """QGroundControl's MockLinkMissionItemHandler failure modes (same names, same meaning)."""

    FailNone = "FailNone"
    FailReadRequestListNoResponse = "FailReadRequestListNoResponse"        # no MISSION_COUNT for REQUEST_LIST
    FailReadRequestListFirstResponse = "FailReadRequestListFirstResponse"  # ... for the first one only
    FailReadRequest0NoResponse = "FailReadRequest0NoResponse"              # no item for request 0
    FailReadRequest1NoResponse = "FailReadRequest1NoResponse"              # no item for request 1
    FailReadRequest1FirstResponse = "FailReadRequest1FirstResponse"        # ... for the first request 1 only
    FailReadRequest0IncorrectSequence = "FailReadRequest0IncorrectSequence"  # answer request 0 with item 1
    FailReadRequest1IncorrectSequence = "FailReadRequest1IncorrectSequence"  # answer request 1 with item 2
    FailReadRequest0ErrorAck = "FailReadRequest0ErrorAck"                  # MISSION_ACK error for request 0
    FailReadRequest1ErrorAck = "FailReadRequest1ErrorAck"                  # MISSION_ACK error for request 1
    FailWriteMissionCountNoResponse = "FailWriteMissionCountNoResponse"    # no request 0 for MISSION_COUNT
    FailWriteMissionCountFirstResponse = "FailWriteMissionCountFirstResponse"  # ... for the first COUNT only
    FailWriteRequest1NoResponse = "FailWriteRequest1NoResponse"            # never request item 1
    FailWriteRequest0IncorrectSequence = "FailWriteRequest0IncorrectSequence"  # request 1 instead of 0
    FailWriteRequest1IncorrectSequence = "FailWriteRequest1IncorrectSequence"  # request 2 instead of 1
    FailWriteRequest0ErrorAck = "FailWriteRequest0ErrorAck"                # MISSION_ACK error instead of request 0
    FailWriteRequest1ErrorAck = "FailWriteRequest1ErrorAck"                # MISSION_ACK error instead of request 1
    FailWriteFinalAckNoResponse = "FailWriteFinalAckNoResponse"            # no final MISSION_ACK
    FailWriteFinalAckErrorAck = "FailWriteFinalAckErrorAck"                # error as the final MISSION_ACK
    FailWriteFinalAckMissingRequests = "FailWriteFinalAckMissingRequests"  # ACK after requesting only 3 items

    @classmethod
    def parse(cls, text: str) -> "FailMode":
        """``"FailWriteRequest1NoResponse"`` (case-insensitive, the ``Fail`` prefix optional) → member."""
        key = text.strip().lower()
        for mode in cls:
            if key in (mode.value.lower(), mode.value[4:].lower()):
                return mode
        raise ValueError(f"unknown --fail mode {text!r}; known: {', '.join(m.value for m in cls)}")


@dataclass(frozen=True)
class FaultConfig:
    """Packet faults applied to each direction of every link of a vehicle."""

    loss: float = 0.0          # probability a packet is dropped
    duplicate: float = 0.0     # probability a packet is delivered twice
    reorder: float = 0.0       # probability a packet is held back behind the next one
    latency_ms: float = 0.0    # one-way delay added to every packet
    seed: int = 0              # seed of the fault generator

    @property
    def active(self) -> bool:
        return bool(self.loss or self.duplicate or self.reorder or self.latency_ms)


class LinkFaults:
    """Schedules one direction of a link: ``plan()`` returns the delays (s) at which to deliver a packet."""

    #: a held-back packet is released after this long if no later packet overtakes it
    REORDER_HOLD_S = 0.02

    def __init__(self, cfg: FaultConfig, stream: int) -> None:
        self.cfg = cfg
        self.rng = np.random.default_rng([cfg.seed, stream])
        self.dropped = self.duplicated = self.reordered = 0

    def plan(self) -> list[float]:
        """Delivery delays for the next packet: [] dropped, [d] once, [d, d] duplicated."""
        c = self.cfg
        if not c.active:
            return [0.0]
        u = self.rng.random(3)
        if u[0] < c.loss:
            self.dropped += 1
            return []
        delay = c.latency_ms / 1000.0
        if u[1] < c.reorder:
            self.reordered += 1
            delay += self.REORDER_HOLD_S
        if u[2] < c.duplicate:
            self.duplicated += 1
            return [delay, delay]
        return [delay]
