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

__version__ = "0.1.0"

from .errors import (ConfigError, CoverageError, GcsError, InputError, LinkError, MissionFormatError,  # noqa: E402
                     PlanningError, SafetyError, SiteError, UnreachableError, UploadError, VerifyError)
from .config import PlanConfig, load_config  # noqa: E402
from .site import Site, load_site, parse_site  # noqa: E402
from .grid import Grid, build_grid  # noqa: E402
from .radio import LinkBudget, link_budget, swarm_radius_m  # noqa: E402
from .deploy import CoverageReport, Deployment, coverage_rate, select_hps  # noqa: E402
from .route import Route, plan_route  # noqa: E402
from .plan import SwarmPlan, make_plan  # noqa: E402
from .writer import write_plan_dir  # noqa: E402

__all__ = [
    "GcsError", "InputError", "SiteError", "ConfigError", "PlanningError", "CoverageError",
    "UnreachableError", "SafetyError", "MissionFormatError", "LinkError", "UploadError", "VerifyError",
    "PlanConfig", "load_config", "Site", "load_site", "parse_site", "Grid", "build_grid",
    "LinkBudget", "link_budget", "swarm_radius_m", "CoverageReport", "Deployment", "coverage_rate",
    "select_hps", "Route", "plan_route", "SwarmPlan", "make_plan", "write_plan_dir", "__version__",
]
