"""The tables ``crane-hil bench`` prints, one per section, and the targets table that ends
its output (the figures are those of the suite's JSON, ``hil.bench.suite``)."""

from __future__ import annotations


def heading(name: str) -> None:
    print(f"\n== {name} " + "=" * max(0, 70 - len(name)), flush=True)


def fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def print_targets(rows: list[dict]) -> None:
    heading("targets")
    print(f"{'target':<34} {'figure':<52} {'value':>12} {'limit':>24}  holds")
    for t in rows:
        verdict = ("(figure)" if t.get("info") and t["value"] is not None else
                   {True: "yes", False: "NO", None: "not measured"}[t["holds"]])
        print(f"{t['target']:<34} {t['figure']:<52} {fmt(t['value']):>12} "
              f"{t['limit']:>24}  {verdict}")


def print_budget(b: dict) -> None:
    parts = b["parts_us"]
    print("one cycle: " + ", ".join(f"{k} {v:.1f} us" for k, v in parts.items())
          + f" (MIL, all in one process: {b['mil_us']:.1f} us)")
    for key, row in b.items():
        if isinstance(row, dict) and "shares" in row:
            print(f"  lockstep {key:<28} {row['us_per_cycle']:7.1f} us: transport and the "
                  f"rest {row['rest_us']:7.1f} us "
                  f"({100 * row['shares']['transport and the rest']:.0f} %)")


def print_lockstep(s: dict) -> None:
    print(f"MIL of the same scenario: {s['mil_us_per_cycle']:.1f} us/cycle")
    print(f"{'bus':<14} {'rec':<4} {'cycles/s':>9} {'us/cycle':>9} {'/ MIL':>7} "
          f"{'rtt p50':>8} {'= MIL':>6} {'frames':>7}  outcome")
    for row in s["rows"]:
        print(f"{row['bus']:<14} {'yes' if row['recording'] else 'no':<4} "
              f"{row['cycles_per_s']:9.0f} {row['us_per_cycle']:9.1f} "
              f"{row['ratio_to_mil']:6.1f}x {row['rtt_us']['p50']:8.0f} "
              f"{'yes' if row['equals_mil'] else 'NO':>6} {row['frames_logged']:>7}  "
              f"{row['outcome']}")
    if "udp_recording_cost_ratio" in s:
        print(f"UDP with / without recording: {s['udp_recording_cost_ratio']:.2f}x per cycle")
    if "udp_ratio_to_hop_floor" in s:
        f = s["udp_hop_floor"]
        print(f"hop floor (the same 4 hops between two processes, nothing else): "
              f"{f['cycles_per_s']:.0f} cycles/s, {f['us_per_cycle']:.1f} us/cycle; UDP "
              f"lockstep without recording / floor: {s['udp_ratio_to_hop_floor']:.2f}x")


def _print_floor(floor: dict, indent: str = "  ") -> None:
    for name, f in floor.items():
        fl = f["lateness_us"]
        print(f"{indent}floor {name:<10} lateness p50/p99/p99.9/max {fl['p50']:6.1f} "
              f"{fl['p99']:6.1f} {fl['p99.9']:7.1f} {fl['max']:8.1f} us, skipped "
              f"{f['skipped_ticks']}  ({f['scheduling']})")


def print_pairs(row: dict) -> None:
    """Each pair of a segmented row: its floor's p99, its loop's, their ratio; the median."""
    print(f"  {row['pairs']} pairs of {row['segment_s']:g} s (floor, then loop): SYNC lateness "
          f"p99 / the controller floor's p99 just before")
    for k, s in enumerate(row["segments"]):
        f = s["floor"]["controller"]["lateness_us"]["p99"]
        loop = s["sync_lateness_us"]["p99"]
        print(f"    pair {k + 1}: floor {f:6.1f} us, loop {loop:6.1f} us: "
              f"{s['ratio_to_floor']['p99']:.2f}x  ({s['outcome']})")
    print(f"    median of the pairs: {row['lateness_ratio_to_floor']['p99']:.2f}x")


def print_realtime(s: dict) -> None:
    for row in s["rows"]:
        late, q = row["sync_lateness_us"], row["quality"]
        hogs = (f", {len(row['hogs'])} CPU hogs at nice "
                f"{'/'.join(str(h['nice']) for h in row['hogs'])} (they got "
                f"{sum(h['cpu_s'] for h in row['hogs']):.1f} CPU s)" if row.get("hogs") else "")
        print(f"{row['rate_hz']} Hz over {row['bus']}, {row['sim_s']:g} s{hogs}, "
              f"{row['outcome']}: {row['scheduling'].get('controller', '')}")
        if row.get("reason"):
            print(f"  {row['reason']} (coverage {row.get('coverage', float('nan')):.3f}, "
                  f"{row.get('downtime_cycles', 0)} cycles down)")
        if row.get("pairs", 0) > 1:
            print_pairs(row)
        elif "floor" in row:
            _print_floor(row["floor"])
        ratio = row.get("lateness_ratio_to_floor", {})
        print(f"  SYNC lateness p50/p99/p99.9/max {late['p50']:6.1f} {late['p99']:6.1f} "
              f"{late['p99.9']:7.1f} {late['max']:8.1f} us"
              + ("; / controller floor " + " ".join(f"{ratio.get(k, float('nan')):.2f}x"
                                                   for k in ("p50", "p99", "p99.9", "max"))
                 + (" (medians of the pairs)" if row.get("pairs", 0) > 1 else "")
                 if ratio else ""))
        print(f"  ticks {q['ticks']}: fresh {q['cycles_fresh_pct']:.3f} %, stale or missing "
              f"{q['cycles_stale_or_missing_pct']:.3f} %, skipped {q['cycles_skipped_pct']:.3f}"
              f" %; TPDOs missing {q['tpdos_missing']}, late {q['tpdos_late']} of "
              f"{q['tpdos_expected']}; watchdog trips {row['watchdog_trips']}; RTT p50 "
              f"{row['rtt_us']['p50']:.0f} us; steal {row['steal_pct']:.2g} %")
        for key, e in q.get("control_effect", {}).items():
            print(f"  {key:<32} {e['realtime']:10.4g} vs lockstep {e['lockstep']:10.4g}  "
                  f"{e['ratio']:6.3f}x")
        if "trace" in row:
            _print_trace(row)
        for seg in row.get("segments", []):
            for trip in seg.get("trips", []):
                _print_trip(seg["dir"], trip)


def _print_trace(row: dict) -> None:
    """What the scheduler's trace of the row says (``hil.bench.schedtrace``)."""
    tr = row["trace"]
    if "unavailable" in tr:
        print(f"  no scheduler trace: {tr['unavailable']}; trips not attributed")
        return
    stopped = ", ".join(f"{cpu} {ms:.1f} ms" for cpu, ms in tr["stopped_ms"].items())
    waits = "; ".join(f"{node} p99 {w['p99']:.0f} us, max {w['max']:.0f} us"
                      for node, w in tr["loop_wait_us"].items())
    print(f"  scheduler trace ({tr['events']} events, {tr['lost']} lost): the host stopped "
          f"{stopped or 'no CPU'}; each loop's wait for its CPU in the run: {waits}")


def _print_trip(run: str, trip: dict) -> None:
    """A watchdog trip: its cause and the controller's timing of the cycles up to it."""
    start, end = trip["window_s"]
    whose = {"host": "the host's", "guest": "the machine's own",
             "not traced": "not attributed (no trace)"}.get(trip.get("cause"), "not attributed")
    by_node = ", ".join(f"{n}'s {ms:.2f} ms"
                        for n, ms in trip.get("stopped_ms_by_node", {}).items())
    stopped = (f", CPUs stopped by the host: {by_node}"
               if trip.get("stopped_ms") is not None else "")
    print(f"  watchdog trip in {run} at cycle {trip['cycle']}: {trip['reason']}; window "
          f"{(end - start) * 1e3:.2f} ms (limit {trip['limit_s'] * 1e3:.2f} ms){stopped}: "
          f"{whose}; RPDO missed before slots {trip['deadline_misses'] or 'none'}")
    for r in trip["controller"]:
        print(f"    cycle {r.get('seq')}: SYNC late {r.get('sync_lateness_us')} us, sent "
              f"{r.get('sync_sent_us')} us after, RTT {r.get('rtt_us')} us, law "
              f"{r.get('compute_us')} us, stale {r.get('stale')}, missing {r.get('missing')}")


def print_wire(w: dict) -> None:
    m, p = w["model"], w["model"]["parts_us"]
    st = m["steps_us"]
    print(f"1 Mbit/s: RTT p50 {w['measured_rtt_p50_us']:.0f} us; model {w['model_rtt_us']:.0f}"
          f" us; measured / model {w['ratio_to_model']:.2f} (the sum wire {w['wire_us']:.0f}"
          f" + unemulated {w['unemulated_rtt_p50_us']:.0f} = {w['sum_model_rtt_us']:.0f} us"
          f" counts each overlap twice: {w['ratio_to_sum_model']:.2f})")
    print(f"  model = max(SYNC {p['t_sync']:.0f}, drive wake-up {p['drive_wakeup']:.0f}) "
          f"{st['sync']:.0f} + drive work {st['drive_work']:.0f} + max(TPDOs {p['t_tpdos']:.0f}"
          f", TPDO gap {p['tpdo_gap']:.0f} + controller side {p['controller_side']:.0f}) "
          f"{st['tpdos']:.0f} us")
