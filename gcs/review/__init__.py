"""gcs.review: read a written plan back, check it independently, and report it (issue 7).

``review_plan(DIR)`` → :class:`Review` (every :class:`CheckResult`); ``write_report``
writes the self-contained HTML report; ``refuse_if_failed`` is what ``gcs upload`` calls.
"""

from .checks import CheckResult, Review, refuse_if_failed, review_plan, run_checks
from .load import PlanData, UavFlight, read_plan_dir
from .report import build_html, write_report

__all__ = ["CheckResult", "Review", "PlanData", "UavFlight", "review_plan", "run_checks", "refuse_if_failed",
           "read_plan_dir", "build_html", "write_report"]
