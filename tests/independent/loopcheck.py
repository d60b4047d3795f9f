"""Check how the force reference is made: the trajectory, the velocity filter and the outer
loop, against dh's trace.

usage: python3 loopcheck.py DH_OUT_DIR [--misread NAME]

Written from dh's docs alone (docs/controllers.md "Outer loops" and "Velocity filters",
docs/model.md sections 3, 6 and 8 with readings R14, R17, R18, R27-R33, docs/scenarios.md
"trajectory", "outer_loop", "run", docs/simulation.md "Rates" and "Trace"), never from
dh's Rust sources. From a `dh simulate --out DIR` run (trace_every = 1) it recomputes:

  * at every sensor sample, the trajectory's value and rate at t = k T (the trace's
    reference columns: `position_ref_m` and `velocity_ref_m_per_s` with an outer loop,
    `force_ref_signal_n` and `force_ref_rate_n_per_s` without) and, for the acceleration
    feed-forward, its acceleration;
  * at every sensor sample, the velocity estimate from the trace's measured (quantised)
    positions: eq 27's six-point least-squares slope or the backward difference at the
    sensor period T, the history starting full of the first measured position;
  * at every controller sample (rows 0, N, 2N, ... with N = Ts / T), the force reference:
    without an outer loop the trajectory's value; `velocity_p` (eq 20 + eq 29, optional
    acceleration feed-forward); `position_pid` (eq 24 term by term, backward Euler or
    Tustin, every section starting at rest; the eq 28 dead zone on the integrator's input;
    the D term on the error or on `v_traj - v_hat`; the three `entry` readings) around the
    inner velocity loop. Its inputs are the row's measured position and velocity estimate
    (dh's, so that a difference of the filter does not spread into the loop's; the
    filter is compared on its own); its states are its own;
  * between controller samples, that the trace's force reference is the last one computed
    (the reference is held: the controller runs only at its samples), and that the
    controller's other columns and the codes are the last controller sample's, exactly
    (`controller_columns_held`: the number of them that changed, 0).

Each column is compared relative to its scale (positions: the stroke; velocities: 1 m/s;
forces: (pS - pT) A_A; force rates: that over Ts). The last line is `ORACLE {json}`: per
column the samples compared, the largest relative difference, how many exceed TOLERANCE
and the first that does (time, mine, dh's); and what the run exercised (`coverage`).

--misread NAME recomputes with a deliberate misreading of the docs (MISREADINGS below), to
show that the comparison can tell it from the documented reading.
"""

import json
import math
import sys

import replay

# Relative to the column's scale: the two implementations order their sums differently.
TOLERANCE = 1e-9

MISREADINGS = {
    "tustin_integrator_euler": "the Tustin integrator by backward Euler, I += KI Ts e_I(k)",
    "dead_zone_on_p": "the eq 28 dead zone applied to the P term's input as well",
    "integrator_reset": "the integrator reset to 0 inside the dead zone (R33 says it holds)",
    "dead_zone_strict": "eq 28 as |e| > dead zone (the docs: the error counts from |e| >= it)",
    "filter_delay": "the velocity estimate one sensor sample late (x(k-1) ... x(k-6))",
    "filter_period_ts": "eq 27 divided by 35 Ts, the controller period (R14 says T)",
    "d_on_minus_vhat": "derivative = velocity_estimate filtering -v_hat (no v_traj)",
    "controller_late": "the controller at rows N-1, 2N-1, ... (the end of each sample)",
    "friction_on_vref": "eq 29's tanh of the velocity reference instead of v_hat",
    "ff_inner_mass": "the acceleration feed-forward with velocity.mass_estimate",
    "quintic_unnormalised": "the quintic's rate without the 1/move_time factor",
    "filter_true_x0": "the filter's history starting at plant.initial_position, not its reading",
}


class Trajectory:
    """value, rate and acceleration at time t of docs/scenarios.md's `trajectory`."""

    def __init__(self, td, misread):
        self.d = td
        self.kind = td["type"]
        self.misread = misread

    def at(self, t):
        d = self.d
        if self.kind == "quintic_sequence":
            return self._quintic(t)
        if self.kind == "sine":
            a, w = d["amplitude"], d["angular_frequency"]
            off, ph, t0 = d.get("offset", 0.0), d.get("phase", 0.0), d.get("start_time", 0.0)
            if t < t0:
                return off, 0.0, 0.0
            arg = w * (t - t0) + ph
            return off + a * math.sin(arg), a * w * math.cos(arg), -a * w * w * math.sin(arg)
        if self.kind == "step":
            return (d["final_value"] if t >= d["time"] else d["initial"]), 0.0, 0.0
        raise SystemExit(f"loopcheck: trajectory type {self.kind!r} is not in docs/scenarios.md")

    def _quintic(self, t):
        d = self.d
        x0, amp, m = d.get("start", 0.2), d.get("amplitude", 0.12), d.get("move_time", 1.0)
        t1 = d.get("hold_start", 0.5)
        t2 = t1 + m + d.get("hold_between", 1.0)
        moves = [(t1, x0, amp)]
        if d.get("return_move", True):
            moves.append((t2, x0 + amp, -amp))
        x, v, a = x0, 0.0, 0.0
        for ts, xs, da in moves:
            if t < ts:
                break
            if t >= ts + m:
                x, v, a = xs + da, 0.0, 0.0
                continue
            tau = (t - ts) / m
            s = tau ** 3 * (10 - 15 * tau + 6 * tau * tau)
            ds = 30 * tau * tau * (1 - 2 * tau + tau * tau)
            dds = 60 * tau * (1 - 3 * tau + 2 * tau * tau)
            rate_div = 1.0 if self.misread == "quintic_unnormalised" else m
            x, v, a = xs + da * s, da * ds / rate_div, da * dds / (m * m)
            break
        return x, v, a


class Filter:
    """docs/controllers.md "Velocity filters": the history starts full of the initial
    (measured) position."""

    def __init__(self, kind, T, Ts, x0, misread):
        self.kind, self.T, self.Ts, self.misread = kind, T, Ts, misread
        self.hist = [x0] * 7
        if kind not in ("least_squares", "backward_difference"):
            raise SystemExit(f"loopcheck: velocity filter {kind!r} is not in the docs")

    def update(self, x):
        self.hist = [x] + self.hist[:6]
        h = self.hist[1:] if self.misread == "filter_delay" else self.hist
        if self.kind == "least_squares":
            return replay.ls6(h, self.Ts if self.misread == "filter_period_ts" else self.T)
        return (h[0] - h[1]) / self.T


class Section:
    """y(k) = a y(k-1) + b0 u(k) + b1 u(k-1), starting at rest."""

    def __init__(self, a, b0, b1):
        self.a, self.b0, self.b1 = a, b0, b1
        self.y = 0.0
        self.u = 0.0

    def step(self, u):
        self.y = self.a * self.y + self.b0 * u + self.b1 * self.u
        self.u = u
        return self.y


def lag(gain, tau, Ts, tustin):
    """gain / (tau s + 1)."""
    if tustin:
        return Section((2 * tau - Ts) / (2 * tau + Ts), gain * Ts / (2 * tau + Ts),
                       gain * Ts / (2 * tau + Ts))
    return Section(tau / (tau + Ts), gain * Ts / (tau + Ts), 0.0)


def lead(gain, tau, Ts, tustin):
    """gain s / (tau s + 1)."""
    if tustin:
        return Section((2 * tau - Ts) / (2 * tau + Ts), 2 * gain / (2 * tau + Ts),
                       -2 * gain / (2 * tau + Ts))
    return Section(tau / (tau + Ts), gain / (tau + Ts), -gain / (tau + Ts))


class VelocityLoop:
    """eq 20 + eq 29 (docs/controllers.md `velocity_p`)."""

    def __init__(self, d, misread):
        self.gain = d.get("gain", 19000.0)
        self.fc = d.get("friction_compensation", 250.0)
        self.fcg = d.get("friction_compensation_gain", 20000.0)
        self.ff = d.get("acceleration_feed_forward", False)
        self.m = d.get("mass_estimate", 250.0)
        self.misread = misread

    def force(self, vref, vhat):
        vf = vref if self.misread == "friction_on_vref" else vhat
        return self.gain * (vref - vhat) + self.fc * math.tanh(self.fcg * vf)


class PositionPid:
    """eq 24 + eq 28 (docs/controllers.md `position_pid`)."""

    def __init__(self, d, Ts, misread, cov):
        self.Ts, self.misread, self.cov = Ts, misread, cov
        self.kp, self.tau_p = d.get("kp", 32.0), d.get("tau_p", 0.015)
        self.ki, self.kd, self.tau_d = d.get("ki", 120.0), d.get("kd", 0.4), d.get("tau_d", 0.002)
        self.dz = d.get("integrator_dead_zone", 3e-4)
        self.entry = d.get("entry", "velocity_feed_forward")
        self.m = d.get("mass_estimate", 250.0)
        self.tustin = {"backward_euler": False, "tustin": True}[d.get("discretisation", "backward_euler")]
        self.deriv = d.get("derivative", "error")
        if self.entry not in ("feedback", "velocity_feed_forward",
                              "velocity_acceleration_feed_forward"):
            raise SystemExit(f"loopcheck: entry {self.entry!r} is not in the docs")
        self.vel = VelocityLoop(d.get("velocity", {}), misread)
        if self.misread == "ff_inner_mass":
            self.m = self.vel.m
        self.p = lag(self.kp, self.tau_p, Ts, self.tustin)
        if self.deriv == "error":
            self.dsec = lead(self.kd, self.tau_d, Ts, self.tustin)
        elif self.deriv == "velocity_estimate":
            self.dsec = lag(self.kd, self.tau_d, Ts, self.tustin)
        else:
            raise SystemExit(f"loopcheck: derivative {self.deriv!r} is not in the docs")
        self.i = 0.0
        self.ei_prev = 0.0

    def force(self, xref, vtraj, atraj, xmeas, vhat):
        e = xref - xmeas
        inside = abs(e) <= self.dz if self.misread == "dead_zone_strict" else abs(e) < self.dz
        if abs(e) == self.dz:
            self.cov["dead_zone_edge"] += 1
        ei = 0.0 if inside else e
        self.cov["dead_zone_inside" if inside else "dead_zone_outside"] += 1
        p = self.p.step(ei if self.misread == "dead_zone_on_p" else e)
        if self.tustin and self.misread != "tustin_integrator_euler":
            self.i = self.i + self.ki * self.Ts / 2 * (ei + self.ei_prev)
        else:
            self.i = self.i + self.ki * self.Ts * ei
        if inside and self.misread == "integrator_reset":
            self.i = 0.0
        self.ei_prev = ei
        if self.deriv == "error":
            dterm = self.dsec.step(e)
        else:
            u = -vhat if self.misread == "d_on_minus_vhat" else vtraj - vhat
            dterm = self.dsec.step(u)
        vref = p + self.i + dterm
        if self.entry != "feedback":
            vref = vtraj + vref
        f = self.vel.force(vref, vhat)
        if self.entry == "velocity_acceleration_feed_forward":
            f += self.m * atraj
            if atraj != 0.0:
                self.cov["acceleration_feed_forward"] += 1
        if self.i != 0.0:
            self.cov["integrator_nonzero"] += 1
        return f


class Column:
    def __init__(self, name, scale):
        self.name, self.scale = name, scale
        self.samples = 0
        self.max_rel = 0.0
        self.over = 0
        self.first = None
        self.worst = None

    def compare(self, t, mine, dh):
        self.samples += 1
        rd = abs(mine - dh) / self.scale
        if not rd <= self.max_rel:  # NaN too
            self.max_rel = rd if rd == rd else math.inf
            self.worst = (t, mine, dh)
        if not rd <= TOLERANCE:
            self.over += 1
            if self.first is None:
                self.first = (t, mine, dh)

    def summary(self):
        return {"samples": self.samples, "max_rel": self.max_rel, "over": self.over,
                "first": self.first}


def main():
    args = sys.argv[1:]
    misread = None
    if "--misread" in args:
        i = args.index("--misread")
        misread = args[i + 1]
        del args[i:i + 2]
        if misread not in MISREADINGS:
            raise SystemExit(f"loopcheck: unknown misreading {misread!r}: {sorted(MISREADINGS)}")
    d = args[0]
    sc, head, rows, pl, (Ts, T, every) = replay.load_run(d)
    if sc["run"].get("trace_every", 1) != 1:
        raise SystemExit("loopcheck: needs a trace with run.trace_every = 1")
    ol = sc.get("outer_loop")
    kind = ol["type"] if ol else None
    traj = Trajectory(sc["trajectory"], misread)
    force_scale = (pl.pS - pl.pT) * pl.AA
    stroke = sc["cylinder"]["stroke"]
    if ol:
        ref_cols = [("position_ref_m", stroke, 0), ("velocity_ref_m_per_s", 1.0, 1)]
    else:
        ref_cols = [("force_ref_signal_n", force_scale, 0),
                    ("force_ref_rate_n_per_s", force_scale / Ts, 1)]
    cols = {n: Column(n, s) for n, s, _ in ref_cols}
    cols["estimated_velocity_m_per_s"] = Column("estimated_velocity_m_per_s", 1.0)
    cols["force_reference_n"] = Column("force_reference_n", force_scale)
    cols["force_reference_n_held"] = Column("force_reference_n_held", force_scale)
    # the rest of the command's columns, held exactly: how many differ from the last
    # controller sample's (0)
    cols["controller_columns_held"] = Column("controller_columns_held", 1.0)
    held_cols = [c for c in ("pressure_a_ref_pa", "pressure_b_ref_pa", "pressure_a_predicted_pa",
                             "pressure_b_predicted_pa", "force_predicted_n", "code_pa",
                             "code_at", "code_pb", "code_bt") if c in head]
    cov = {"rows": len(rows), "controller_samples": 0, "reference_moving": 0,
           "reference_accelerating": 0, "dead_zone_inside": 0, "dead_zone_outside": 0, "dead_zone_edge": 0,
           "integrator_nonzero": 0, "acceleration_feed_forward": 0,
           "friction_compensation": 0, "initial_measured_differs": 0}
    x0 = rows[0]["measured_position_m"]
    if misread == "filter_true_x0":
        x0 = sc["plant"].get("initial_position", 0.2)
    filt = Filter(sc["velocity_filter"]["type"], T, Ts, x0, misread)
    if rows[0]["measured_position_m"] != sc["plant"].get("initial_position", 0.2):
        cov["initial_measured_differs"] = 1
    if kind == "position_pid":
        loop = PositionPid(ol, Ts, misread, cov)
    elif kind == "velocity_p":
        loop = VelocityLoop(ol, misread)
    elif kind is None:
        loop = None
    else:
        raise SystemExit(f"loopcheck: outer loop {kind!r} is not in the docs")
    phase = every - 1 if misread == "controller_late" else 0
    held = None
    for k, r in enumerate(rows):
        t = k * T
        x, v, a = traj.at(t)
        for n, _, j in ref_cols:
            cols[n].compare(t, (x, v)[j], r[n])
        if v != 0.0:
            cov["reference_moving"] += 1
        if a != 0.0:
            cov["reference_accelerating"] += 1
        vf = filt.update(r["measured_position_m"])
        cols["estimated_velocity_m_per_s"].compare(t, vf, r["estimated_velocity_m_per_s"])
        if k % every == phase:
            cov["controller_samples"] += 1
            xm, vh = r["measured_position_m"], r["estimated_velocity_m_per_s"]
            if loop is None:
                f = x
            elif kind == "velocity_p":
                f = loop.force(v, vh)
                if loop.ff:
                    f += loop.m * a
                    if a != 0.0:
                        cov["acceleration_feed_forward"] += 1
            else:
                f = loop.force(x, v, a, xm, vh)
            if loop is not None:
                vl = loop if kind == "velocity_p" else loop.vel
                if vl.fc != 0.0 and vh != 0.0:
                    cov["friction_compensation"] += 1
            cols["force_reference_n"].compare(t, f, r["force_reference_n"])
            held = f
            held_row = r
        elif held is not None:
            cols["force_reference_n_held"].compare(t, held, r["force_reference_n"])
            changed = sum(1 for c in held_cols if r[c] != held_row[c])
            cols["controller_columns_held"].compare(t, 0.0, float(changed))
    print(f"== {d}: {kind or 'no outer loop'}, {sc['trajectory']['type']}, "
          f"{sc['velocity_filter']['type']}, Ts {Ts}, T {T}"
          + (f", misreading {misread}: {MISREADINGS[misread]}" if misread else ""))
    for c in cols.values():
        w = c.worst
        print(f"  {c.name:30s} {c.samples:6d} samples, max rel {c.max_rel:.2e}"
              + (f" at t={w[0]:.6g} mine {w[1]!r} dh {w[2]!r}" if w else "")
              + (f"; {c.over} over {TOLERANCE:g}, first at t={c.first[0]:.6g}" if c.over else ""))
    print("  coverage", cov)
    print("ORACLE " + json.dumps({"dir": d, "misread": misread, "tolerance": TOLERANCE,
                                  "columns": {n: c.summary() for n, c in cols.items()},
                                  "coverage": cov}))


if __name__ == "__main__":
    main()
