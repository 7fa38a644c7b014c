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

The public names below are imported on first use (PEP 562), so that
``import gcs`` and ``gcs --help`` do not load numpy, scipy or numba.
"""

import os
import signal
import sys

if os.path.basename((getattr(sys, "argv", None) or [""])[0]) in ("-m", "gcs", "gcs.exe"):
    # started as the command line (``python -m gcs``, the ``gcs`` script): from this first line on, Ctrl-C
    # is one line and exit 130, never a traceback; gcs/cli.py takes over once it runs
    def _early_interrupt(signum, frame):
        os.write(2, b"gcs: interrupted; nothing was written\n")
        os._exit(130)
    signal.signal(signal.SIGINT, _early_interrupt)

import importlib  # noqa: E402

__version__ = "0.1.0"

#: public name → the module that defines it
_PUBLIC = {
    **dict.fromkeys(("GcsError", "InputError", "SiteError", "ConfigError", "PlanningError", "CoverageError",
                     "UnreachableError", "SafetyError", "MissionFormatError", "LinkError", "UploadError",
                     "VerifyError"), "errors"),
    **dict.fromkeys(("PlanConfig", "load_config"), "config"),
    **dict.fromkeys(("Site", "load_site", "parse_site"), "site"),
    **dict.fromkeys(("Grid", "build_grid"), "grid"),
    **dict.fromkeys(("LinkBudget", "link_budget", "swarm_radius_m"), "radio"),
    **dict.fromkeys(("CoverageReport", "Deployment", "coverage_rate", "select_hps"), "deploy"),
    **dict.fromkeys(("Route", "plan_route"), "route"),
    **dict.fromkeys(("SwarmPlan", "make_plan"), "plan"),
    "write_plan_dir": "writer",
}

__all__ = [*_PUBLIC, "__version__"]


def __getattr__(name: str):
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'gcs' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
