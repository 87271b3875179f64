"""``crane-hil bench --quick``: the whole suite as a smoke test. The JSON is well-formed and
complete, each ratio is the quotient of its parts, the targets table is printed. No timing
is asserted (quick runs are short and the machine is shared)."""

import json
import math
import statistics
import subprocess
import sys
from pathlib import Path

import pytest
from test_hil import no_leaks, udp_usable  # noqa: F401 - the leak check, as in test_hil

from hil.bench.suite import SECTIONS
from hil.bench.targets import row_name

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "suite.json"
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "bench", "--quick", "--out",
                           str(out)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(out.read_text()), proc.stdout


def close(a, b) -> bool:
    return a is None and b is None or math.isclose(a, b, rel_tol=1e-9)


def test_every_section_is_there(quick):
    r, _ = quick
    assert r["benchmark"] == "suite" and r["quick"] is True
    assert set(SECTIONS) <= set(r) and r["targets"]
    m = r["machine"]
    for key in ("cpu_model", "cores", "kernel", "python", "schedulers", "steal_s",
                "steal_pct"):
        assert key in m, key
    assert m["cores"] >= 1 and 0.0 <= m["steal_pct"] <= 100.0


def test_mil_codec_recording_faults_give_their_ratios(quick):
    r, _ = quick
    mil = r["mil"]
    sim = mil["simulate_fmu_us_per_step"]
    for row in mil["rows"]:
        assert close(row["ratio_to_simulate_fmu"], row["us_per_step"] / sim)
    for row in r["codec"]["rows"]:
        assert close(row["ours_over_cantools"], row["ours_us"] / row["cantools_us"])
    rows = r["recording"]["rows"]
    empty = {row["node"]: row["p99_us"] for row in rows if row["consumers"] == "(empty call)"}
    for row in rows:
        assert close(row["p99_ratio_to_empty_call"], row["p99_us"] / empty[row["node"]])
    assert r["recording"]["worst_p99_us"] == max(row["p99_us"] for row in rows if row["columns"])
    bare = {row["setup"]: row for row in r["faults"]["rows"] if row["case"] == "bare"}
    for row in r["faults"]["rows"]:
        assert close(row["rx_ratio_to_bare"], row["rx_us"] / bare[row["setup"]]["rx_us"])
    babbler = r["faults"]["babbler"]
    assert [row["rate_hz"] for row in babbler] == [400.0, 1000.0, 5000.0]
    for row in babbler:
        assert row["due"] == round(row["rate_hz"] * row["window_s"])
        assert close(row["sent_ratio_to_due"], row["sent"] / row["due"])
        assert row["received"] == row["sent"]  # every frame sent arrives (virtual bus)


def test_lockstep_per_transport_equals_mil(quick):
    r, _ = quick
    s = r["lockstep"]
    buses = {row["bus"] for row in s["rows"]}
    assert "virtual" in buses
    for row in s["rows"]:
        assert row["equals_mil"] and row["outcome"] == "completed"
        assert close(row["us_per_cycle"], 1e6 / row["cycles_per_s"])
        assert close(row["ratio_to_mil"], row["us_per_cycle"] / s["mil_us_per_cycle"])
        assert row["frames_logged"] >= 4 * row["cycles"]
    if udp_usable():
        udp = {row["recording"]: row for row in s["rows"] if row["bus"] == "udp_multicast"}
        assert close(s["udp_recording_cost_ratio"],
                     udp[True]["us_per_cycle"] / udp[False]["us_per_cycle"])
        assert s["udp_cycles_per_s"] == udp[False]["cycles_per_s"]
        floor = s["udp_hop_floor"]  # the same hops alone, as many cycles, in the same run
        assert floor["cycles"] == udp[False]["cycles"]
        assert close(floor["us_per_cycle"], 1e6 / floor["cycles_per_s"])
        assert close(s["udp_ratio_to_hop_floor"],
                     udp[False]["us_per_cycle"] / floor["us_per_cycle"])
        row = next(t for t in r["targets"] if t["target"] == "lockstep / hop floor")
        assert row["value"] == s["udp_ratio_to_hop_floor"] and row["info"]


@pytest.mark.skipif(not udp_usable(), reason="needs root and iproute2")
def test_realtime_rows_quote_their_floor_and_what_each_tick_ran_on(quick):
    r, printed = quick
    rows = {row_name(row): row for row in r["realtime"]["rows"]}
    assert set(rows) == {"1 kHz", "2 kHz", "1 kHz, 2 CPU hogs"}
    assert set(r["floor"]) == {"1 kHz", "2 kHz"}
    for name, row in rows.items():
        segments = row["segments"]
        assert len(segments) == max(row["pairs"], 1)
        assert sum(s["cycles"] for s in segments) == row["cycles"]
        q = row["quality"]
        assert q["cycles_fresh"] + q["cycles_stale_or_missing"] + q["cycles_skipped"] \
            == q["ticks"]
        assert close(q["cycles_fresh_pct"] + q["cycles_stale_or_missing_pct"]
                     + q["cycles_skipped_pct"], 100.0)
        assert {"tpdos_missing", "tpdos_late", "tpdos_stale", "tpdos_expected"} <= set(q)
        ref = q["lockstep_reference"]
        assert ref["source"].startswith("MIL") and "rms_error_m" in ref["control"]
        for key, e in q["control_effect"].items():
            assert e["lockstep"] == ref["control"][key]
        if not row["pairs"]:
            assert "floor" not in row and "lateness_ratio_to_floor" not in row
            continue
        assert r["floor"][name] == row["floor"] and set(row["floor"]) == {"controller", "drive"}
        for s in segments:  # each loop over the floor measured right before it
            assert set(s["floor"]) == {"controller", "drive"}
            base = s["floor"]["controller"]["lateness_us"]
            for k in ("p50", "p99", "p99.9", "max"):
                assert close(s["ratio_to_floor"][k], s["sync_lateness_us"][k] / base[k])
        assert row["lateness_p99_ratio_pairs"] == [s["ratio_to_floor"]["p99"] for s in segments]
        for k in ("p50", "p99", "p99.9", "max"):
            assert close(row["lateness_ratio_to_floor"][k],
                         statistics.median(s["ratio_to_floor"][k] for s in segments))
    assert rows["1 kHz"]["pairs"] == 2 and rows["2 kHz"]["pairs"] == 1
    assert "median of the pairs" in printed
    hogs = rows["1 kHz, 2 CPU hogs"]["hogs"]
    assert [h["nice"] for h in hogs] == [19, 19] and all(h["cpu_s"] > 0 for h in hogs)
    hog_row = rows["1 kHz, 2 CPU hogs"]
    trace, found = hog_row["trace"], [t for s in hog_row["segments"] for t in s["trips"]]
    assert len(found) == hog_row["watchdog_trips"]  # one record per trip, none per re-arm
    assert hog_row["watchdog_trips_own"] == sum(t["cause"] != "host" for t in found)
    if "unavailable" not in trace:  # (root with tracefs: the CI machine)
        assert trace["events"] > 0 and set(trace["loop_wait_us"]) == {"controller", "drive"}
        assert "scheduler trace" in printed
    w = r["bus_load"]["wire_rtt"]
    assert close(w["model_rtt_us"], sum(w["model"]["steps_us"].values()))
    assert close(w["sum_model_rtt_us"], w["wire_us"] + w["unemulated_rtt_p50_us"])
    # an overlap is counted once: the model is at most the sum model, but for the derived
    # parts that read negative (the wire-timed drive's work, its bus's bookkeeping included,
    # longer than the plain drive's whole response: docs/benchmarks.md), which a max drops
    parts = w["model"]["parts_us"]
    negative = (max(0.0, -parts["drive_wakeup"])
                + max(0.0, -(parts["tpdo_gap"] + parts["controller_side"])))
    assert w["model_rtt_us"] <= w["sum_model_rtt_us"] + negative + 1e-6
    assert close(w["ratio_to_model"], w["measured_rtt_p50_us"] / w["model_rtt_us"])
    assert w["unemulated_rtt_p50_us"] == rows["1 kHz"]["rtt_us"]["p50"]
    assert 200 < w["wire_us"] < 300  # three frames at 1 Mbit/s


def test_bus_load_and_the_targets_table(quick):
    r, printed = quick
    load = r["bus_load"]
    assert load["dbc_worst_case"]["bits"] > 0
    rows = {row["bitrate"]: row for row in load["dbc_worst_case"]["rows"]}
    assert close(rows[1_000_000]["load_max"], load["dbc_worst_case"]["bits"] / 1000.0)
    if udp_usable():  # a cycle of the log may also hold heartbeats: no bound on its max
        assert close(load["log"]["ratio_to_worst_case"],
                     load["log"]["bits_max"] / load["dbc_worst_case"]["bits"])
    names = [t["target"] for t in r["targets"]]
    expected = ["MIL cost", "lockstep over UDP", "lockstep equals MIL", "recording cost",
                "codec"]
    if udp_usable():
        expected += ["1 kHz SYNC lateness", "1 kHz stale or missing", "1 kHz skipped ticks",
                     "2 kHz stale or missing", "RTT at 1 Mbit/s", "lockstep / hop floor",
                     "1 kHz, 2 CPU hogs stale or missing", "1 kHz, 2 CPU hogs watchdog"]
    assert set(expected) <= set(names)
    table = printed[printed.index("== targets"):]
    for t in r["targets"]:
        if t.get("info"):  # a figure to read, no limit: measured wherever its parts are
            assert t["holds"] is None and (t["value"] is not None or not udp_usable())
        else:
            assert t["holds"] in (True, False) or (t["holds"] is None and not udp_usable())
        assert t["target"] in table
    assert "holds" in table.splitlines()[1]
