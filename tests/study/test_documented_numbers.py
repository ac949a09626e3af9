"""Numbers from one source: the measured figures of docs/results.md and the README are those the
commands wrote (docs/results/summary.md, metrics.json, docs/robustness.md's generated part), not
numbers typed by hand that drift from them."""
from __future__ import annotations

import json
import re

from fmu_harness import ROOT
from auv_study.reproduce import END, fill, sections

SUMMARY = ROOT / "docs" / "results" / "summary.md"
RESULTS = ROOT / "docs" / "results.md"


def test_the_results_page_holds_the_summarys_tables_as_written():
    page, summary = RESULTS.read_text(), SUMMARY.read_text()
    assert page.count(END) >= 5
    assert fill(page, summary) == page, "docs/results.md differs from docs/results/summary.md: " \
        "run `python -m auv_study reproduce -o docs/results --doc docs/results.md`"


def test_the_summary_and_its_metrics_come_from_one_run():
    metrics = json.loads((ROOT / "docs" / "results" / "metrics.json").read_text())
    claims = sections(SUMMARY.read_text())["The paper's claims"]
    assert f"| {metrics['scenario1']['settling_1deg_s']:.2f} s |" in claims
    assert f"| {metrics['scenario3']['settling_1deg_s']:.2f} s (1° band) |" in claims
    s3 = sections(SUMMARY.read_text())["Scenario3 (window 30-80 s)"]
    row = next(line for line in s3.splitlines() if line.startswith("| IAE"))
    assert f"{metrics['scenario3_rudder']['IAE']:.3f}" in row


def _numbers(text: str) -> set[str]:
    return set(re.findall(r"(?<![\d.])\d+\.\d+(?![\d])", text))


def test_every_measured_figure_in_the_readmes_results_is_in_a_generated_file():
    readme = (ROOT / "README.md").read_text()
    results = readme.split("\n## Results", 1)[1].split("\n## ", 1)[0]
    robustness = (ROOT / "docs" / "robustness.md").read_text()
    generated = _numbers(SUMMARY.read_text()) | _numbers(robustness.split("<!-- results:", 1)[1])
    # a setting, not a measurement: "= 0.01", "margin 0.95", a speed "0.4 m/s"
    setting = re.compile(r"(= |margin )(\d+\.\d+)|(\d+\.\d+) m/s")
    settings = {g for m in setting.finditer(results) for g in m.groups()[1:] if g}
    missing = sorted(_numbers(results) - settings - generated)
    assert not missing, f"README figures found in no generated file: {missing}"
