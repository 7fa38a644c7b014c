"""The README's measured tables are the ones docs/trajectory_tables.py renders from bench/results/."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _module():
    spec = importlib.util.spec_from_file_location("trajectory_tables", ROOT / "docs" / "trajectory_tables.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_every_generated_table_matches_its_source_file():
    mod = _module()
    text = (ROOT / "README.md").read_text()
    assert {"fig4", "fig5"} <= set(mod.blocks(text))
    assert mod.render(text) == text, "run python docs/trajectory_tables.py after re-running the benchmarks"


def test_the_fig4_table_is_computed_from_the_csv_with_its_exact_rows(tmp_path, monkeypatch):
    mod = _module()
    (tmp_path / "fig4").mkdir()
    (tmp_path / "fig4" / "convergence.csv").write_text(
        "method,seed,leg,episode,steps\nexact,0,0,0,5\nq,0,0,1,9\nq,0,0,2,5\nexact,0,1,0,3\nq,0,1,1,3\nq,0,1,2,3\n")
    monkeypatch.setattr(mod, "RESULTS", tmp_path)
    table = mod.fig4()
    assert "| `q` | 6 / " in table and "| 2/2 | 1.5 / 2 |" in table
