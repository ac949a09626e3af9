"""`python -m auv_study reproduce` end to end: every run, the figures, the tables and the claims."""
from __future__ import annotations

from auv_study.__main__ import main
from auv_study.reproduce import SCENARIO_FILES


def test_reproduce_writes_runs_figures_and_a_summary_with_every_claim(tmp_path, capsys):
    assert main(["reproduce", "-o", str(tmp_path)]) == 0
    said = capsys.readouterr().err  # off a terminal: one line a run, then the last stage
    assert said.count("reproduce: ") == len(SCENARIO_FILES) + 1 and f"({len(SCENARIO_FILES)} of" in said
    for name in SCENARIO_FILES:
        assert (tmp_path / "runs" / f"{name}.mcap").stat().st_size > 10_000
    summary = (tmp_path / "summary.md").read_text()
    assert "## The paper's claims" in summary and summary.count("| yes |") >= 8
    figures = sorted(p.name for p in (tmp_path / "figures").glob("*.png"))
    assert "scenario3_actuators.png" in figures and "scenario3_paper_gains_heading.png" in figures
    assert len(figures) == 16
