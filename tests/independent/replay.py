"""Replay dh's recorded valve commands open loop through dhmodel.Plant and compare.

usage: python3 replay.py DH_OUT_DIR [--stepwise]

DH_OUT_DIR is what `dh simulate ... --out DH_OUT_DIR` wrote: scenario.toml (resolved),
trace.csv (trace_every = 1) and summary.json. From dh's initial state, the plant is driven
with the codes of every trace row (a change of code is a new command at that sample) and
every row's columns are compared, then the energy terms, friction_sticks and
integration_steps of the summary; the summary's metrics are recomputed from dh's trace.

--stepwise re-seeds the plant with dh's state (x, v, pA, pB) at every row, so each row is
one sample's integration from the state dh had: the check for a run whose rounding
differences grow (a piston held by a stiff friction is chaotic); with a sensor period
equal to the integration step every RK4 step, and each held-step decision, is checked.

The last line, `ORACLE {json}`, is the machine-readable result (tests/independent/README.md).
"""

import csv
import json
import math
import sys
import time

import dhmodel
from dhmodel import PATHS


def load_run(d):
    """The resolved scenario, the trace's header and rows, the plant, and the run's sample
    times (Ts, the sensor period T, and Ts / T) of the dh run written in folder d."""
    sc = dhmodel.load_scenario(d + "/scenario.toml")
    head, rows = read_trace(d + "/trace.csv")
    Ts = sc["run"]["sample_time"]
    T = sc["run"]["sensor_period"]
    return sc, head, rows, dhmodel.Plant(sc), (Ts, T, round(Ts / T))


def controller_inputs(r, pl):
    """What the force controller is given at the trace row r, and the eq 6 pressure
    references it makes of it (pl: the plant, for its areas): (pS, pT, F, pA_ref, pB_ref,
    x, v), the supply and tank pressures, the force reference, the two references, the
    measured position and the estimated velocity."""
    pS, pT = r["supply_pressure_pa"], r["tank_pressure_pa"]
    F = r["force_reference_n"]
    par, pbr = dhmodel.pressure_references(F, pS, pT, pl.AA, pl.AB)
    return pS, pT, F, par, pbr, r["measured_position_m"], r["estimated_velocity_m_per_s"]


def read_trace(path):
    with open(path) as f:
        r = csv.reader(f)
        head = next(r)
        rows = []
        for line in r:
            rows.append({h: (float(v) if v != "" else None) for h, v in zip(head, line)})
    return head, rows


def ls6(hist, T):
    x = hist
    return (5 * x[0] + 3 * x[1] + x[2] - x[3] - 3 * x[4] - 5 * x[5]) / (35 * T)


def rel(a, b, scale):
    return abs(a - b) / scale


def run(outdir, stepwise=False):
    sc = dhmodel.load_scenario(outdir + "/scenario.toml")
    head, rows = read_trace(outdir + "/trace.csv")
    summ = json.load(open(outdir + "/summary.json"))
    T = sc["run"]["sensor_period"]
    assert sc["run"].get("trace_every", 1) == 1
    plant = dhmodel.Plant(sc)
    r0 = rows[0]
    plant.y = [r0["position_m"], r0["velocity_m_per_s"], r0["pressure_a_pa"], r0["pressure_b_pa"]]
    faults = sorted(sc.get("faults", []), key=lambda f: f.get("at", 0.0))
    fi = 0
    prev = {p: 0 for p in PATHS}
    filt = sc["velocity_filter"]["type"]
    hist = [plant.sense()] * 6
    cols = ["position_m", "velocity_m_per_s", "pressure_a_pa", "pressure_b_pa", "force_n",
            "measured_position_m", "estimated_velocity_m_per_s",
            "opening_pa", "opening_at", "opening_pb", "opening_bt"]
    # scales for relative differences: the quantity's natural magnitude
    scale = {"position_m": sc["cylinder"]["stroke"], "velocity_m_per_s": 1.0,
             "pressure_a_pa": plant.pS - plant.pT if plant.pS != plant.pT else 1.0,
             "force_n": (plant.pS - plant.pT) * plant.AA,
             "measured_position_m": sc["cylinder"]["stroke"],
             "estimated_velocity_m_per_s": 1.0}
    scale["pressure_b_pa"] = scale["pressure_a_pa"]
    for p in PATHS:
        scale["opening_" + p] = 1.0
    worst = {c: (0.0, 0.0, None, None, None) for c in cols}  # (absdiff, reldiff, t, mine, dh)
    mine_rows = []
    first_diff = None
    t_wall = time.time()
    for k, r in enumerate(rows):
        tk = k * T
        # faults whose onset is at or before this sample (the plant already advanced to it)
        while fi < len(faults) and faults[fi].get("at", 0.0) <= tk + 1e-15:
            f = faults[fi]
            if f.get("at", 0.0) < tk - 1e-15:
                raise RuntimeError("fault onset passed")
            kind = f["kind"]
            fac = f.get("flow_factor", 0.5) if kind == "degraded" else f.get("delay_factor", 3.0)
            plant.valves[f["path"]][f["valve"]].apply_fault(tk, kind, fac)
            fi += 1
        # sense
        meas = plant.sense()
        hist = [meas] + hist[:5]
        if filt == "least_squares":
            vhat = ls6(hist, T)
        else:
            vhat = (hist[0] - hist[1]) / T
        x, v, pA, pB = plant.y
        op = plant.openings(tk)
        mine = {"position_m": x, "velocity_m_per_s": v, "pressure_a_pa": pA,
                "pressure_b_pa": pB, "force_n": pA * plant.AA - pB * plant.AB,
                "measured_position_m": meas, "estimated_velocity_m_per_s": vhat}
        for p in PATHS:
            mine["opening_" + p] = op[p]
        mine_rows.append(mine)
        if first_diff is None and abs(mine["velocity_m_per_s"] - r["velocity_m_per_s"]) > 1e-9:
            first_diff = (tk, mine["velocity_m_per_s"], r["velocity_m_per_s"], plant.friction_sticks)
        for c in cols:
            a, b = mine[c], r[c]
            ad = abs(a - b)
            rd = ad / scale[c]
            if rd > worst[c][1] or (worst[c][2] is None):
                worst[c] = (ad, rd, tk, a, b)
        # command
        codes = {p: int(r["code_" + p]) for p in PATHS}
        if codes != prev:
            plant.command(tk, codes)
            prev = codes
        if k + 1 < len(rows):
            t_next = (k + 1) * T
            while fi < len(faults) and faults[fi].get("at", 0.0) < t_next - 1e-15:
                f = faults[fi]
                plant.advance(f["at"])
                kind = f["kind"]
                fac = f.get("flow_factor", 0.5) if kind == "degraded" else f.get("delay_factor", 3.0)
                plant.valves[f["path"]][f["valve"]].apply_fault(f["at"], kind, fac)
                fi += 1
            if stepwise:
                # re-seed from dh's state: every row is then one sample's integration from
                # the state dh had (the per-step check of a chaotic run)
                plant.y = [r["position_m"], r["velocity_m_per_s"], r["pressure_a_pa"],
                           r["pressure_b_pa"]]
            plant.advance(t_next)
    wall = time.time() - t_wall
    plant.faults_applied = fi
    print("first velocity difference > 1e-9 (t, mine, dh, my sticks so far):", first_diff)
    return sc, rows, summ, plant, worst, mine_rows, wall


def metrics_from_trace(sc, rows, summ):
    """Recompute the summary's metrics from dh's own trace (simulation.md 'Metrics')."""
    out = {}
    T = sc["run"]["sensor_period"]
    has_outer = "outer_loop" in sc
    if has_outer:
        errs = [abs(r["position_ref_m"] - r["position_m"]) for r in rows]
        errs2 = [abs(r["position_error_m"]) for r in rows]
        out["max_position_error_m"] = max(errs)
        out["max_position_error_m(from column)"] = max(errs2)
        out["rms_position_error_m"] = math.sqrt(sum(e * e for e in errs) / len(errs))
        vref = max(abs(r["velocity_ref_m_per_s"]) for r in rows)
        out["reference_peak_velocity_m_per_s"] = vref
        out["performance_index_s"] = out["max_position_error_m"] / vref if vref > 0 else None
    pk = max(abs(r["velocity_m_per_s"]) for r in rows)
    out["peak_velocity_m_per_s"] = pk
    if has_outer:
        out["performance_index_simulated_peak_s"] = out["max_position_error_m"] / pk if pk > 0 else None
    out["max_force_error_n"] = max(abs(r["force_reference_n"] - r["force_n"]) for r in rows)
    nval = {p: len(dhmodel.dfcu_valves(sc["valve"][p])) for p in PATHS}
    sw = {}
    per = {}
    last_sw = {}
    min_int = None
    for p in PATHS:
        per[p] = [0] * nval[p]
        prevc = None
        for k, r in enumerate(rows):
            c = int(r["code_" + p])
            if prevc is not None and c != prevc:
                d = c ^ prevc
                for i in range(nval[p]):
                    if (d >> i) & 1:
                        per[p][i] += 1
                        key = (p, i)
                        tk = r["time_s"]
                        if key in last_sw:
                            iv = tk - last_sw[key]
                            if min_int is None or iv < min_int:
                                min_int = iv
                        last_sw[key] = tk
            prevc = c
        sw[p] = sum(per[p])
    out["valve_switches"] = sw
    out["valve_switches_per_valve"] = per
    dur = rows[-1]["time_s"] - rows[0]["time_s"]
    out["max_valve_switching_frequency_hz"] = max(max(v) if v else 0 for v in per.values()) / dur
    out["min_valve_switch_interval_s"] = min_int
    return out


def cmp_metrics(mine, dh):
    lines = []
    for k, v in mine.items():
        kk = k.split("(")[0]
        d = dh.get(kk)
        if isinstance(v, dict):
            for p in v:
                ok = v[p] == d[p]
                lines.append((f"{k}.{p}", v[p], d[p], "ok" if ok else "MISMATCH"))
            continue
        if v is None or d is None:
            lines.append((k, v, d, "ok" if v == d else "MISMATCH"))
            continue
        r = abs(v - d) / max(abs(d), 1e-300)
        lines.append((k, v, d, f"rel {r:.1e}" + ("" if r < 1e-12 else "  MISMATCH")))
    return lines


def main():
    args = sys.argv[1:]
    if len(args) not in (1, 2) or (len(args) == 2 and args[1] != "--stepwise"):
        sys.exit(__doc__)
    outdir, stepwise = args[0], len(args) == 2
    sc, rows, summ, plant, worst, mine_rows, wall = run(outdir, stepwise)
    print(f"== {outdir}  ({len(rows)} rows, {plant.nsteps} RK4 steps, {wall:.1f} s"
          f"{', stepwise' if stepwise else ''})")
    print("-- trace, worst difference per column (abs, relative to scale, time, mine, dh)")
    for c, (ad, rd, t, a, b) in worst.items():
        print(f"  {c:28s} abs {ad:.3e} rel {rd:.3e} at t={t}  mine {a!r} dh {b!r}")
    m = summ["metrics"]
    e = m.get("energy")
    energy_rel = {}
    if e:
        E = plant.energy
        mine_e = {"supply_j": E["supply"], "returned_to_tank_j": E["returned"],
                  "throttling_loss_j.pa": E["pa"], "throttling_loss_j.at": E["at"],
                  "throttling_loss_j.pb": E["pb"], "throttling_loss_j.bt": E["bt"],
                  "mechanical_work_j": E["mech"], "mechanical_work_out_j": E["mech_out"],
                  "stored_change_j": E["stored"], "cavitation_floor_j": E["floor"],
                  "friction_loss_j": E["friction"], "load_work_j": E["load"]}
        res = (E["supply"] - E["returned"] - (E["pa"] + E["at"] + E["pb"] + E["bt"]
               + E["mech"] + E["stored"] + E["floor"]))
        mine_e["balance_residual_j"] = res
        mine_e["efficiency"] = E["mech_out"] / E["supply"] if E["supply"] > 0 else None
        print("-- energy (mine vs dh summary)")
        for k, v in mine_e.items():
            if "." in k:
                a, b = k.split(".")
                d = e[a][b]
            else:
                d = e[k]
            if v is None or d is None:
                print(f"  {k:28s} mine {v} dh {d}")
                continue
            # an energy term: relative to the supply energy; the efficiency: absolute
            energy_rel[k] = (abs(v - d) if k == "efficiency"
                             else abs(v - d) / max(abs(e["supply_j"]), 1e-300))
            print(f"  {k:28s} mine {v:.12g} dh {d:.12g} rel {abs(v - d) / max(abs(d), 1e-300):.2e}"
                  f" (of supply {abs(v - d) / max(abs(e['supply_j']), 1e-300):.1e})")
    diag = summ.get("diagnostics", {}).get("plant", {})
    print(f"-- friction_sticks mine {plant.friction_sticks} dh {diag.get('friction_sticks')}")
    print(f"-- integration_steps mine {plant.nsteps} dh {diag.get('integration_steps')}")
    print("-- metrics recomputed from dh's trace vs dh's summary")
    mism = 0
    for k, v, d, s in cmp_metrics(metrics_from_trace(sc, rows, summ), m):
        print(f"  {k:40s} {v!r:>24} {d!r:>24} {s}")
        mism += "MISMATCH" in s
    # what the run exercised (dh's trace): a check that its case still reaches it
    xmax, floor = sc["cylinder"]["stroke"], sc["plant"]["cavitation_pressure"]
    coverage = {
        "rows_at_stop_0": sum(r["position_m"] <= 0.0 for r in rows),
        "rows_at_stop_max": sum(r["position_m"] >= xmax for r in rows),
        "rows_at_floor": sum(min(r["pressure_a_pa"], r["pressure_b_pa"]) <= floor for r in rows),
        "faults_applied": plant.faults_applied,
        "code_changes": sum(any(r["code_" + p] != q["code_" + p] for p in PATHS)
                            for q, r in zip(rows, rows[1:])),
        "rows_moving": sum(abs(r["velocity_m_per_s"]) > 1e-6 for r in rows),
        "flow_classes": max(len({(v.spec.x, v.spec.b) for v in plant.valves[p]}) for p in PATHS),
    }
    out = {"dir": outdir, "rows": len(rows), "stepwise": stepwise, "coverage": coverage,
           "trace": {c: w[1] for c, w in worst.items()},
           "energy": energy_rel,
           "friction_sticks": [plant.friction_sticks, diag.get("friction_sticks")],
           "integration_steps": [plant.nsteps, diag.get("integration_steps")],
           "metric_mismatches": mism}
    print("ORACLE " + json.dumps(out))


if __name__ == "__main__":
    main()
