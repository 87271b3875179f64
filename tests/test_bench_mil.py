"""``crane-hil bench mil``: the ratio of each MIL run to fmpy.simulate_fmu and the verdict."""

import json

import pytest

from hil.bench.mil import (FMU2SLAVE, FMU3SLAVE, PAPER, PLANT, PLANT3, SIMULATE_FMU,
                           SIMULATE_FMU3, TARGET_RATIO, bench_mil, mil_rows)


def test_ratio_to_simulate_fmu_and_verdict_per_scenario():
    best = {"paper_fig3": 12.0, "paper_fig4": 15.0, "paper_fig5": 16.0, PLANT: 4.0,
            FMU2SLAVE: 20.0, SIMULATE_FMU: 10.0, PLANT3: 5.0, FMU3SLAVE: 25.0,
            SIMULATE_FMU3: 12.0}
    r = mil_rows(best, repeats=5)
    mil = {row["scenario"]: row for row in r["rows"][:len(PAPER)]}
    assert [mil[n]["ratio_to_simulate_fmu"] for n in PAPER] == pytest.approx([1.2, 1.5, 1.6])
    assert [mil[n]["target_met"] for n in PAPER] == [True, True, False]  # <= 1.5 holds
    assert r["target_met"] is False
    assert r["mil_max_ratio_to_simulate_fmu"] == pytest.approx(1.6)
    assert r["mil_max_us_per_cycle"] == 16.0 and r["simulate_fmu_us_per_step"] == 10.0
    assert r["target_ratio_to_simulate_fmu"] == TARGET_RATIO == 1.5
    assert [row["case"] for row in r["rows"][len(PAPER):]] == [
        PLANT, FMU2SLAVE, SIMULATE_FMU, PLANT3, FMU3SLAVE, SIMULATE_FMU3]
    assert [row["ratio_to_simulate_fmu"] for row in r["rows"][len(PAPER):]] == \
        pytest.approx([0.4, 2.0, 1.0, 0.5, 2.5, 1.2])  # all to the FMI 2.0 simulate_fmu
    assert mil_rows({**best, "paper_fig5": 14.0}, repeats=5)["target_met"] is True


def test_bench_writes_the_ratios_of_one_run(tmp_path, crane_fmu, capsys):
    out = tmp_path / "mil.json"
    result = bench_mil(out, repeats=1)
    assert json.loads(out.read_text()) == result
    sim = result["simulate_fmu_us_per_step"]
    for row in result["rows"][:len(PAPER)]:
        assert row["ratio_to_simulate_fmu"] == row["us_per_step"] / sim
        assert row["target_met"] == (row["ratio_to_simulate_fmu"] <= TARGET_RATIO)
    printed = capsys.readouterr().out
    assert "/ simulate_fmu" in printed
    assert f"target <= {TARGET_RATIO}x {'met' if result['target_met'] else 'NOT met'}" in printed
