"""Check the controller's recorded pressure references (eq 6) and one-step predictions
(eq 4 and its Euler / RK4 variants, docs/controllers.md) against dh's trace.

usage: python3 ctrlcheck.py DH_OUT_DIR
At every controller sample the prediction is recomputed from the row's measured position,
estimated velocity and measured pressures with the commanded code's summed coefficients.
"""

import json
import sys

import dhmodel
import replay
from dhmodel import PATHS, unit_flow


def main():
    d = sys.argv[1]
    sc, head, rows, pl, (Ts, T, every) = replay.load_run(d)
    model = dhmodel.ControllerModel(sc, pl, Ts)
    specs = {p: dhmodel.dfcu_valves(sc["valve"][p]) for p in PATHS}

    known = sc.get("fault_handling", {}).get("mode") == "known"
    faults = sc.get("faults", [])
    now = [0.0]

    def factor(path, i, is_open):
        # docs/faults.md section 2: the flow the controller is told a valve passes
        if known:
            for f in faults:
                if f["path"] == path and f["valve"] == i and f.get("at", 0.0) <= now[0]:
                    kd = f["kind"]
                    if kd == "stuck_open":
                        return 1.0
                    if kd == "stuck_closed":
                        return 0.0
                    if kd == "degraded":
                        return f.get("flow_factor", 0.5) if is_open else 0.0
        return 1.0 if is_open else 0.0

    def q(path, code, px, py):
        tot = 0.0
        cls = {}
        for i, s in enumerate(specs[path]):
            fac = factor(path, i, (code >> i) & 1)
            if fac != 0.0:
                cls[(s.x, s.b)] = cls.get((s.x, s.b), 0.0) + fac * s.k
        for (x, b), c in cls.items():
            tot += c * unit_flow(px, py, x, b)
        return tot

    worst = {}
    for k in range(0, len(rows), every):
        r = rows[k]
        now[0] = k * T
        pS, pT, F, par, pbr, x, v = replay.controller_inputs(r, pl)
        c = {p: int(r["code_" + p]) for p in PATHS}
        out = [model.predict(chamber, r[column], x, v,
                             lambda p, i=i: q(i, c[i], pS, p), lambda p, o=o: q(o, c[o], p, pT))
               for chamber, column, i, o in (("A", "measured_pressure_a_pa", "pa", "at"),
                                             ("B", "measured_pressure_b_pa", "pb", "bt"))]
        fh = out[0] * pl.AA - out[1] * pl.AB
        for name, mine, dh, sc_ in (("pressure_a_ref_pa", par, r["pressure_a_ref_pa"], pS),
                                    ("pressure_b_ref_pa", pbr, r["pressure_b_ref_pa"], pS),
                                    ("pressure_a_predicted_pa", out[0], r["pressure_a_predicted_pa"], pS),
                                    ("pressure_b_predicted_pa", out[1], r["pressure_b_predicted_pa"], pS),
                                    ("force_predicted_n", fh, r["force_predicted_n"], pS * pl.AA)):
            rd = abs(mine - dh) / sc_
            if name not in worst or rd > worst[name][0]:
                worst[name] = (rd, r["time_s"], mine, dh)
    print(f"== {d} controller columns ({model.est}), worst relative difference over every sample")
    for n, (rd, t, a, b) in worst.items():
        print(f"  {n:26s} rel {rd:.2e} at t={t} mine {a!r} dh {b!r}")
    print("ORACLE " + json.dumps({"dir": d, "controller": {n: w[0] for n, w in worst.items()}}))


if __name__ == "__main__":
    main()
