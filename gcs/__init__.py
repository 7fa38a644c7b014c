"""gcs — ground-control-station mission generator for UAV swarms.

Vocabulary (from He, Jia, Dong et al., *UAV Swarm Deployment and Trajectory
for 3D Area Coverage via Reinforcement Learning*):

* **GU** — ground user, a point on the ground to be served by the swarm.
* **HP** — hovering point, where the whole swarm hovers to serve the GUs
  within its coverage radius r_s.
* **head** (H-UAV) — the swarm leader; **tail** (T-UAV) — a follower within
  A2A range r_ij of the head (star topology).
* **coverage rate** Υ — the fraction of GUs within r_s of at least one HP
  (eq. 3); the plan must reach Υ_Th (constraint C5).
"""

from .errors import (ConfigError, CoverageError, GcsError, InputError, LinkError, MissionFormatError,
                     PlanningError, SafetyError, SiteError, UnreachableError, UploadError)
from .config import PlanConfig, load_config

__version__ = "0.1.0"

__all__ = [
    "GcsError", "InputError", "SiteError", "ConfigError", "PlanningError", "CoverageError",
    "UnreachableError", "SafetyError", "MissionFormatError", "LinkError", "UploadError",
    "PlanConfig", "load_config", "__version__",
]
