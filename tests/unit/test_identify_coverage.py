"""The coverage study's small version: two SYNTHETIC records, intervals hold the truth or the
coefficient is flagged; the study's bookkeeping and its section in the results file."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from hrsg_dev import identify_coverage as cov
from hrsg_identify.fit import PARAMS


def test_cases_are_seeded_and_within_the_stated_ranges() -> None:
    cases = [cov.draw_case(i) for i in range(20)]
    assert cases == [cov.draw_case(i) for i in range(20)]
    for c in cases:
        assert 7200.0 <= c.duration_s <= 21600.0
        assert all(0.9 <= f <= 1.1 for f in c.factors.values())
        assert 0.05 <= c.x1_noise_c <= 0.2 and 0.5 <= c.drift_scale <= 2.0
    assert {c.tag_sets for c in cases} == {("x1, x2",), ("x1",)}
    assert cov.draw_case(3, "both").tag_sets == cov.TAG_SETS


@pytest.mark.slow
def test_two_records_intervals_hold_the_truth_or_are_flagged(tmp_path: Path) -> None:
    cases = [replace(cov.draw_case(0, "both"), duration_s=7200.0, step_test=True),
             replace(cov.draw_case(1), duration_s=7200.0, step_test=False,
                     tag_sets=("x1",))]
    results = [cov.run_case(c) for c in cases]
    for res in results:
        for tags, run in res["runs"].items():
            assert "coefficients" in run, run
            for k, c in run["coefficients"].items():
                v = res["truth"][k]
                if c["identified"]:
                    assert c["ci95"][0] <= v <= c["ci95"][1], (tags, k, c, v)
                else:
                    assert "not identifiable from this record" in c["reason"]
    # x1 alone without a step test cannot determine K3
    assert not results[1]["runs"]["x1"]["coefficients"]["K3"]["identified"]
    table = cov.summarize(results)
    s = table["x1, x2"]["K1"]
    assert s["runs"] == 1 and s["identified"] == s["covered"] == 1
    assert sum(table["x1"][k]["runs"] for k in PARAMS) == 2 * len(PARAMS)
    out = tmp_path / "identify.md"
    out.write_text("# head\n\nkept\n")
    lines = cov.report_lines(results, 1.0, 1, "both")
    cov.write_section(out, lines)
    cov.write_section(out, lines)
    text = out.read_text()
    assert text.startswith("# head\n\nkept\n") and text.count(cov.MARK_BEGIN) == 1
    assert "| x1, x2 | `K1` | 1/1 | 100 % (1/1) |" in text
