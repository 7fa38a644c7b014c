"""The one exception hierarchy of gcs.

Every error a user can cause or meet is a subclass of :class:`GcsError` whose
message names the file, feature, parameter or vehicle, what is wrong and what
to do.  The CLI prints it on one line and exits with :attr:`GcsError.exit_code`
(2 for bad input, 1 for a runtime failure).
"""

from __future__ import annotations


class GcsError(Exception):
    """Base of every gcs error; ``exit_code`` is what the CLI exits with."""

    exit_code = 1


class InputError(GcsError):
    """Bad input from the user (file, flag, config): exit code 2."""

    exit_code = 2


class SiteError(InputError):
    """The site GeoJSON is malformed or inconsistent."""


class ConfigError(InputError):
    """A configuration key or value (TOML file or flag) is unknown or out of range."""


class GridTooLargeError(ConfigError):
    """The voxel grid would exceed the configured memory limit."""


class PlanningError(GcsError):
    """No plan satisfying the constraints could be found."""

    exit_code = 1


class CoverageError(PlanningError):
    """The coverage threshold cannot be reached with the allowed number of HPs."""


class UnreachableError(PlanningError):
    """A hovering point cannot be reached on the free grid."""


class SafetyError(PlanningError):
    """A mission would violate a flight-safety rule (obstacle, no-fly, band, separation)."""


class EnduranceError(SafetyError):
    """A flight is longer than the usable endurance; ``excess_s`` says by how much (the sortie split reads it)."""

    def __init__(self, message: str, excess_s: float = 0.0) -> None:
        super().__init__(message)
        self.excess_s = float(excess_s)
        self.sortie: int | None = None      # 0-based index of the sortie that ran over, when there are several


class MissionFormatError(InputError):
    """A mission file (.waypoints, .plan, manifest) is malformed."""


class LinkError(GcsError):
    """A MAVLink link failed (timeout, no heartbeat, refused)."""

    exit_code = 1


class UploadError(LinkError):
    """A mission upload or read-back failed."""


class VerifyError(LinkError):
    """A vehicle does not hold the mission it should."""


class ClusterError(GcsError):
    """A Dask cluster an experiment was sent to could not be reached or failed."""
