"""The README's Fig. 3 table and the figures gcs/deploy.py quotes are those of docs/fig3/*.csv."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_readme_and_deploy_docstring_match_the_fig3_csvs():
    proc = subprocess.run([sys.executable, str(ROOT / "docs" / "readme_tables.py"), "--check"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
