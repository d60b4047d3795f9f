"""Runs dh's online fault identifier (`fault_handling.mode = "identify"`, identifier
`flow_balance`, `fit = "greedy"` or `"l1"`) again from a dh run's trace, and compares what
it reports with the run's summary.json.

usage: python3 identcheck.py DH_OUT_DIR [--log]

DH_OUT_DIR is what `dh simulate ... --set run.trace_every=1 --out DH_OUT_DIR` wrote
(scenario.toml resolved, trace.csv, summary.json) for a scenario under
`fault_handling.mode = "identify"`. The identifier sees, at every sensor sample, what dh's
identifier sees: the trace's measured position and pressures, the supply and tank
pressures and the codes in force (after that sample's control step); its nominal valves are
dhmodel's valve dynamics (the plant's, fed the codes as issued) and its flows dhmodel's eq 2.
Every report (valve, kind, solve instant, flows, consistent set), the per-fault times
(`fault_effective_at_s` from the trace's codes, `identified_at_s`, `identification_delay_s`,
`suspected_at_s`) and the identifier's diagnostics (rows, solves, the fitted scales, the
largest evidence not flagged, the unit volume) are compared; times exactly, the rest to
1e-9 relative. `--log` prints every solve's detection per chamber.

Follows docs/faults.md section 4 and its list "Every step, for an independent
implementation", docs/scenarios.md (`fault_handling.identifier`), docs/simulation.md and
docs/plugins.md. The docs did not say enough to rebuild the identifier when this was
begun; the questions were written down, the identifier's code was then read to answer
them, and the answers are that list (tests/independent/README.md): so this checks the
code against the list, not an independent reading of the paper. Python 3.11+, standard
library only.

The last line, `IDENT {json}`, is the machine-readable result.
"""

import json
import math
import sys

import dhmodel
from dhmodel import PATHS, TIME_EPSILON, unit_flow
from audit import effective_from_trace
from replay import load_run

# docs/scenarios.md, `fault_handling.identifier`
DEFAULTS = dict(fit="l1", penalty=25.0, bulk_modulus_estimate=1.5e9, memory=0.25,
                solve_every=5, evidence=50.0, margin=10.0, band=0.5, confirmations=2,
                min_information=0.3, noise_floor=0.02, change_points=16,
                change_interval=10, unresolved_after=0.5)
# faults.md section 4: delta or epsilon from 0.75 is a stuck valve.
STUCK = 0.75
# faults.md, "Rebuilding the identifier": the L1 fit's constants.
MAX_SUPPORT = 12
MAX_PASSES = 200
PIVOT_TOLERANCE = 1e-9
VARIANCE_ROUNDS = 8


def kind_of(open_side, dev, band):
    """The fault a deviation stands for, if any (faults.md section 4)."""
    if open_side:
        return "stuck_open" if dev >= STUCK else None
    if dev >= STUCK:
        return "stuck_closed"
    if dev >= band:
        return "degraded"
    return None


class Lasso:
    """One bank's running sums of the Gram matrix and cross term, and its solution."""

    def __init__(self, p):
        self.p = p
        self.gram = [[0.0] * p for _ in range(p)]
        self.rhs = [0.0] * p
        self.free = [True] * p
        self.beta = [0.0] * p

    def clear(self):
        p = self.p
        self.gram = [[0.0] * p for _ in range(p)]
        self.rhs = [0.0] * p
        self.free = [True] * p
        self.beta = [0.0] * p

    def add_row(self, x, f, z):
        rhs = self.rhs
        for j in range(self.p):
            xj = x[j]
            rhs[j] = f * rhs[j] + xj * z
            row = self.gram[j]
            if xj == 0.0:
                self.gram[j] = [f * g for g in row]
            else:
                self.gram[j] = [f * g + xj * xl for g, xl in zip(row, x)]

    def diag(self, j):
        return self.gram[j][j]

    def descend(self, penalty, variance):
        p = self.p
        beta = self.beta
        for j in range(p):
            if not self.free[j] or self.diag(j) <= 0.0:
                beta[j] = 0.0
        grad = []
        for j in range(p):
            acc = 0.0
            for a, b in zip(self.gram[j], beta):
                acc += a * b
            grad.append(self.rhs[j] - acc)
        tol = 1e-4 * variance
        passes = 0
        while passes < MAX_PASSES:
            passes += 1
            largest = 0.0
            for j in range(p):
                gjj = self.gram[j][j]
                if not self.free[j] or gjj <= 0.0:
                    continue
                old = beta[j]
                if j == 0:
                    new = old + grad[j] / gjj
                else:
                    lam = math.sqrt(penalty * variance * gjj)
                    new = max(old + (grad[j] - lam) / gjj, 0.0)
                d = new - old
                if d == 0.0:
                    continue
                beta[j] = new
                row = self.gram[j]
                grad = [g - d * gl for g, gl in zip(grad, row)]
                largest = max(largest, d * d * gjj)
            if largest <= tol:
                break
        return passes

    def support(self):
        """Column 0, then the nonzero deviations by their part of the fit (largest first;
        of equal parts the highest column), at most MAX_SUPPORT columns."""
        cols = [0]
        nz = [j for j in range(1, self.p) if self.beta[j] > 0.0]
        size = {j: self.beta[j] * math.sqrt(self.diag(j)) for j in nz}
        nz.sort(key=lambda j: (size[j], j), reverse=True)
        for j in nz:
            if len(cols) >= MAX_SUPPORT:
                break
            cols.append(j)
        return cols

    def refit(self, cols, zz):
        """Least squares of z on cols (column 0 first), deviations >= 0 (the most negative
        leaves, then again), a column whose Cholesky pivot is below PIVOT_TOLERANCE of its
        diagonal dropped. Returns (cols, coef by position, residual)."""
        k = len(cols)
        G = self.gram
        h = self.rhs
        active = [True] * k
        coef = [0.0] * k
        for _ in range(k + 1):
            L = [[0.0] * k for _ in range(k)]
            restart = False
            for a in range(k):
                if not active[a]:
                    continue
                for b in range(a + 1):
                    if not active[b]:
                        continue
                    s = G[cols[a]][cols[b]]
                    for c in range(b):
                        if active[c]:
                            s -= L[a][c] * L[b][c]
                    if a == b:
                        dg = G[cols[a]][cols[a]]
                        if s <= PIVOT_TOLERANCE * dg or dg <= 0.0:
                            active[a] = False
                            restart = True
                            break
                        L[a][a] = math.sqrt(s)
                    else:
                        L[a][b] = s / L[b][b]
                if restart:
                    break
            if restart:
                continue
            y = [0.0] * k
            for a in range(k):
                if not active[a]:
                    continue
                s = h[cols[a]]
                for c in range(a):
                    if active[c]:
                        s -= L[a][c] * y[c]
                y[a] = s / L[a][a]
            coef = [0.0] * k
            for a in range(k - 1, -1, -1):
                if not active[a]:
                    continue
                s = y[a]
                for c in range(a + 1, k):
                    if active[c]:
                        s -= L[c][a] * coef[c]
                coef[a] = s / L[a][a]
            worst = None
            for a in range(1, k):
                if active[a] and coef[a] < 0.0 and (worst is None or coef[a] < coef[worst]):
                    worst = a
            if worst is None:
                break
            active[worst] = False
        explained = 0.0
        for a in range(k):
            if not active[a]:
                coef[a] = 0.0
            explained += coef[a] * h[cols[a]]
        return (list(cols), coef, max(zz - explained, 0.0))


def coef_of(fit, j):
    cols, coef, _ = fit
    return coef[cols.index(j)] if j in cols else 0.0


def without(cols, j):
    return [c for c in cols if c != j] if j != 0 else list(cols)


class Chamber:
    """One chamber's rows and fits (faults.md section 4)."""

    def __init__(self, name, v0, slope, dfcus, unit, banks, fit):
        self.name = name
        self.v0, self.slope = v0, slope
        self.valves = []      # (path, index, signed K, class index)
        self.classes = []     # (exponent, choke ratio, inlet?)
        for side, (path, specs) in enumerate(dfcus):
            inlet = side == 0
            for idx, sp in enumerate(specs):
                key = (sp.x, sp.b, inlet)
                if key not in self.classes:
                    self.classes.append(key)
                self.valves.append((path, idx, sp.k if inlet else -sp.k, self.classes.index(key)))
        n = self.n = len(self.valves)
        self.unit = unit
        self.u_last = [0.0] * len(self.classes)
        self.u_now = [0.0] * len(self.classes)
        self.open_flow = [1.0] * n
        self.closed_flow = [0.0] * n
        self.reported = [False] * n
        self.flagged = None
        self.streak = 0
        self.phi_on = [0.0] * n
        self.phi_off = [0.0] * n
        self.z = 0.0
        self.dv = 0.0
        self.nb = banks + 1
        self.fit = fit
        self.greedy = fit == "greedy"
        self.restart()
        self.scale = 1.0
        self.ambiguous_since = None
        self.peak = 0.0
        self.suspects = []
        self.valve_best = [None] * n
        self.lassos = [Lasso(1 + 2 * n) for _ in range(self.nb)] if not self.greedy else []

    def restart(self):
        n = self.n
        self.weight = self.g00 = self.h0 = self.zz = 0.0
        # greedy: per bank and valve [cross, square, rhs] of a (loss when open) and b
        self.a = [[0.0, 0.0, 0.0] for _ in range(self.nb * n)]
        self.b = [[0.0, 0.0, 0.0] for _ in range(self.nb * n)]
        self.live = [False] * self.nb
        self.next_bank = 0
        self.flagged = None
        self.streak = 0
        for lasso in getattr(self, "lassos", []):
            lasso.clear()

    def volume(self, x):
        return self.v0 + self.slope * x

    def unit_flows(self, pS, pT, p):
        for c, (x, b, inlet) in enumerate(self.classes):
            self.u_now[c] = unit_flow(pS, p, x, b) if inlet else unit_flow(p, pT, x, b)

    def add_piece(self, opening, ta, h, t0, t1):
        d = t1 - t0
        if d <= 0.0:
            return
        f0, f1 = (t0 - ta) / h, (t1 - ta) / h
        for i, (path, idx, k, c) in enumerate(self.valves):
            ul, un = self.u_last[c], self.u_now[c]
            u0, u1 = ul + (un - ul) * f0, ul + (un - ul) * f1
            o0 = opening(path, idx, t0)
            o1 = opening(path, idx, t1)
            on = d / 6.0 * (o0 * (2.0 * u0 + u1) + o1 * (u0 + 2.0 * u1))
            full = d * 0.5 * (u0 + u1)
            self.phi_on[i] += k * on
            self.phi_off[i] += k * (full - on)

    def start_bank(self):
        n = self.n
        k = self.next_bank
        if self.greedy:
            for i in range(k * n, (k + 1) * n):
                self.a[i] = [0.0, 0.0, 0.0]
                self.b[i] = [0.0, 0.0, 0.0]
        else:
            self.lassos[k].clear()
        self.live[k] = True
        self.next_bank = 0 if self.nb == 1 else 1 + k % (self.nb - 1)

    def end_row(self, f):
        n = self.n
        sc = 1.0 / self.unit
        nominal = 0.0
        for i in range(n):
            nominal += self.open_flow[i] * self.phi_on[i] + self.closed_flow[i] * self.phi_off[i]
        x0 = (nominal - self.dv) * sc
        z = self.z * sc
        self.weight = f * self.weight + 1.0
        self.g00 = f * self.g00 + x0 * x0
        self.h0 = f * self.h0 + x0 * z
        self.zz = f * self.zz + z * z
        xa = [(-self.phi_on[i] * sc if not self.reported[i] else 0.0) for i in range(n)]
        xb = [(self.phi_off[i] * sc if not self.reported[i] else 0.0) for i in range(n)]
        if self.greedy:
            for bank in range(self.nb):
                if not self.live[bank]:
                    continue
                for i in range(n):
                    for s, x in ((self.a[bank * n + i], xa[i]), (self.b[bank * n + i], xb[i])):
                        s[0] = f * s[0] + x0 * x
                        s[1] = f * s[1] + x * x
                        s[2] = f * s[2] + x * z
        else:
            xrow = [x0] + xa + xb
            for lasso, live in zip(self.lassos, self.live):
                if live:
                    lasso.add_row(xrow, f, z)
        self.phi_on = [0.0] * n
        self.phi_off = [0.0] * n
        self.z = 0.0
        self.dv = 0.0

    # ---- greedy
    def candidates(self, cfg):
        if self.g00 <= 0.0:
            return None, 0.0, self.zz
        self.scale = self.h0 / self.g00
        healthy = max(self.zz - self.h0 * self.h0 / self.g00, 0.0)
        best = None
        second = 0.0
        n = self.n
        self.valve_best = [None] * n
        for i in range(n):
            if self.reported[i]:
                continue
            vb = None
            for k in range(self.nb):
                if not self.live[k]:
                    continue
                for sums, open_side in ((self.a[k * n + i], False), (self.b[k * n + i], True)):
                    cross, square, rhs = sums
                    if square < cfg["min_information"]:
                        continue
                    det = self.g00 * square - cross * cross
                    if det <= 1e-9 * self.g00 * square:
                        continue
                    s = (square * self.h0 - cross * rhs) / det
                    c = (self.g00 * rhs - cross * self.h0) / det
                    if s <= 0.0 or c <= 0.0:
                        continue
                    residual = max(self.zz - (s * self.h0 + c * rhs), 0.0)
                    gain = healthy - residual
                    dev = c / s
                    kind = ("stuck_open" if open_side else
                            "stuck_closed" if dev >= STUCK else "degraded")
                    if vb is None or gain > vb["gain"]:
                        vb = dict(gain=gain, residual=residual, valve=i, kind=kind, dev=dev)
            self.valve_best[i] = vb
            if vb is None:
                continue
            if best is not None and vb["gain"] <= best["gain"]:
                second = max(second, vb["gain"])
            else:
                if best is not None:
                    second = max(second, best["gain"])
                best = vb
        return best, second, healthy

    def greedy_detection(self, cfg):
        best, second, _ = self.candidates(cfg)
        if best is None:
            return None
        var = max(best["residual"] / max(self.weight, 1.0), cfg["noise_floor"] ** 2)
        self.suspects = [(best["valve"], best["kind"])]
        for v in self.valve_best:
            if v is None:
                continue
            if (v["valve"] != best["valve"] and best["gain"] - v["gain"] < cfg["margin"] * var
                    and kind_of(v["kind"] == "stuck_open", v["dev"], cfg["band"]) is not None):
                self.suspects.append((v["valve"], v["kind"]))
        return dict(best=best, margin=best["gain"] - second), var

    # ---- l1
    def l1_detection(self, cfg):
        n = self.n
        floor = cfg["noise_floor"] ** 2
        g00, h0, zz, weight = self.g00, self.h0, self.zz, self.weight
        if g00 <= 0.0:
            return None, 0
        passes = 0
        self.peak = 0.0
        best = None  # (bank, column, gain, deviation, fit, variance)
        scale = h0 / g00
        for k, lasso in enumerate(self.lassos):
            if not self.live[k]:
                continue
            lasso.gram[0][0] = g00
            lasso.rhs[0] = h0
            for i in range(n):
                free = not self.reported[i]
                lasso.free[1 + i] = free
                lasso.free[1 + n + i] = free
            var = floor
            fit = lasso.refit([0], zz)
            for _ in range(VARIANCE_ROUNDS):
                passes += lasso.descend(cfg["penalty"], var)
                fit = lasso.refit(lasso.support(), zz)
                nxt = max(fit[2] / max(weight, 1.0), floor)
                settled = abs(nxt / var - 1.0) < 0.1
                var = nxt
                if settled:
                    break
            first = True
            while True:
                weakest = None
                for j in fit[0][1:]:
                    gain = lasso.refit(without(fit[0], j), zz)[2] - fit[2]
                    if first:
                        self.peak = max(self.peak, gain / var)
                    if weakest is None or gain < weakest[1]:
                        weakest = (j, gain)
                first = False
                if weakest is not None and weakest[1] < cfg["penalty"] * var:
                    fit = lasso.refit(without(fit[0], weakest[0]), zz)
                else:
                    break
            var = max(fit[2] / max(weight, 1.0), floor)
            s = coef_of(fit, 0)
            if k == 0:
                scale = s
            if s <= 0.0:
                continue
            for j in fit[0][1:]:
                c = coef_of(fit, j)
                if c <= 0.0 or lasso.diag(j) < cfg["min_information"]:
                    continue
                wo = lasso.refit(without(fit[0], j), zz)
                gain = wo[2] - fit[2]
                if best is None or gain / var > best[2] / best[5]:
                    best = (k, j, gain, c / s, fit, var)
        self.scale = scale
        if best is None:
            return None, passes
        k, j, gain, dev, fit, var = best
        lasso = self.lassos[k]

        def valve_of(col):
            return (col - 1) % n

        def open_of(col):
            return col > n

        kind = kind_of(open_of(j), dev, cfg["band"]) or (
            "stuck_open" if open_of(j) else "degraded")
        rest = without(fit[0], j)
        margin = math.inf
        self.suspects = [(valve_of(j), kind)]
        for kk in range(1, lasso.p):
            if (valve_of(kk) == valve_of(j) or not lasso.free[kk]
                    or lasso.diag(kk) < cfg["min_information"]):
                continue
            alt = list(rest)
            if len(alt) < MAX_SUPPORT and kk not in alt:
                alt.append(kk)
            r = lasso.refit(alt, zz)
            worse = r[2] - fit[2]
            margin = min(margin, worse)
            if worse < cfg["margin"] * var:
                ck = coef_of(r, kk) / max(coef_of(r, 0), sys.float_info.min)
                kd = kind_of(open_of(kk), ck, cfg["band"])
                if kd is not None and not any(v == valve_of(kk) for v, _ in self.suspects):
                    self.suspects.append((valve_of(kk), kd))
        best_c = dict(gain=gain, residual=fit[2], valve=valve_of(j), kind=kind, dev=dev)
        return (dict(best=best_c, margin=margin), var), passes


class Identifier:
    """The flow-balance identifier of one run (faults.md section 4)."""

    def __init__(self, sc, cfg, wear_levelling, log=False):
        self.cfg = cfg
        self.log = log
        Ts, T = sc["run"]["sample_time"], sc["run"]["sensor_period"]
        self.row_samples = max(round(Ts / T), 1)
        row_time = self.row_samples * T
        # The plant model's valves, nominal: the identifier's model of the valves.
        self.plant = dhmodel.Plant(sc)
        specs = {p: [v.spec for v in self.plant.valves[p]] for p in PATHS}
        # faults.md step 5: one mean valve's flow at a 3.5 MPa drop over a row, summed
        # per flow class in the order the classes first appear.
        count, ksum = 0, {}
        for p in PATHS:
            for sp in specs[p]:
                count += 1
                ksum[(sp.x, sp.b)] = ksum.get((sp.x, sp.b), 0.0) + sp.k
        mean_flow = 0.0
        for (x, b), k in ksum.items():
            mean_flow += k / count * unit_flow(10e6, 6.5e6, x, b)
        self.unit = mean_flow * row_time
        self.forget = math.exp(-row_time / cfg["memory"])
        cy = sc["cylinder"]
        d, r = cy["piston_diameter"], cy["rod_diameter"]
        aa = math.pi * 0.25 * d * d
        ab = math.pi * 0.25 * (d * d - r * r)
        self.chambers = [
            Chamber("A", cy["dead_volume_a"], aa, [("pa", specs["pa"]), ("at", specs["at"])],
                    self.unit, cfg["change_points"], cfg["fit"]),
            Chamber("B", cy["dead_volume_b"] + ab * cy["stroke"], -ab,
                    [("pb", specs["pb"]), ("bt", specs["bt"])],
                    self.unit, cfg["change_points"], cfg["fit"]),
        ]
        self.samples = 0
        self.rows = 0
        self.solves = 0
        self.last = None
        self.identified = []
        self.largest_evidence = 0.0
        self.report_sets = not wear_levelling
        self.passes = 0
        self.solve_log = []

    def opening(self, path, idx, t):
        """A valve's modelled opening at t (at or after its last processing): while it
        moves, the ramp's linear value clamped to [0, 1], also at or past the ramp's end
        (where dhmodel's plant takes the target; the two differ by an ulp above 1 s)."""
        v = self.plant.valves[path][idx]
        if v.d == 0:
            return v.s0
        s = v.s0 + v.d * (t - v.t_ref) / v.ramp
        return min(1.0, max(0.0, s))

    def observe(self, t, x, pa, pb, pS, pT, codes):
        pl = self.plant
        if self.last is None:
            self.chambers[0].unit_flows(pS, pT, pa)
            self.chambers[1].unit_flows(pS, pT, pb)
            for c in self.chambers:
                c.u_last = list(c.u_now)
            pl.command(t, codes)
            pl.process_valves(t)
            self.last = (t, x, pa, pb, codes)
            return
        t_last, x_last, pa_last, pb_last, cmd_last = self.last
        h = t - t_last
        if h <= 0.0:
            return
        self.chambers[0].unit_flows(pS, pT, pa)
        self.chambers[1].unit_flows(pS, pT, pb)
        t0 = t_last
        while True:
            brk = pl.next_break(t0)
            t1 = brk if brk < t - TIME_EPSILON else t
            for c in self.chambers:
                c.add_piece(self.opening, t_last, h, t0, t1)
            if t1 >= t:
                break
            t0 = t1
            pl.process_valves(t0)
        pl.process_valves(t)
        x_mid = 0.5 * (x_last + x)
        bh = self.cfg["bulk_modulus_estimate"]
        for c, dp in zip(self.chambers, (pa - pa_last, pb - pb_last)):
            c.z += c.volume(x_mid) / bh * dp
            c.dv += c.slope * (x - x_last)
            c.u_last = list(c.u_now)
        if codes != cmd_last:
            pl.command(t, codes)
            pl.process_valves(t)
        self.last = (t, x, pa, pb, codes)
        self.samples += 1
        if self.samples % self.row_samples == 0:
            start = self.rows % self.cfg["change_interval"] == 0
            for c in self.chambers:
                if start or not any(c.live):
                    c.start_bank()
                c.end_row(self.forget)
            self.rows += 1
            if self.rows % self.cfg["solve_every"] == 0:
                self.solve(t)

    def solve(self, time):
        self.solves += 1
        cfg = self.cfg
        for c in self.chambers:
            if cfg["fit"] == "greedy":
                found = c.greedy_detection(cfg)
            else:
                found, passes = c.l1_detection(cfg)
                self.passes += passes
            if self.log:
                if found is None:
                    print(f"solve {time:.3f} {c.name}: none")
                else:
                    d, var = found
                    b = d["best"]
                    pth, idx = c.valves[b["valve"]][:2]
                    print(f"solve {time:.3f} {c.name}: {pth}:{idx} {b['kind']} dev={b['dev']:.3f} "
                          f"ev={b['gain'] / var:.1f} margin={d['margin'] / var:.1f} s={c.scale:.4f}")
            if found is None:
                self.largest_evidence = max(self.largest_evidence, c.peak)
                c.flagged = None
                c.streak = 0
                continue
            d, var = found
            best = d["best"]
            evidence = best["gain"] / var
            open_side = best["kind"] == "stuck_open"
            fault = evidence >= cfg["evidence"] and kind_of(open_side, best["dev"], cfg["band"]) is not None
            resolved = d["margin"] / var >= cfg["margin"]
            if not fault or not resolved:
                c.flagged = None
                c.streak = 0
            if not fault:
                self.largest_evidence = max(self.largest_evidence, evidence, c.peak)
                c.ambiguous_since = None
                continue
            if resolved:
                c.ambiguous_since = None
                if c.flagged == (best["valve"], best["kind"]):
                    c.streak += 1
                else:
                    c.flagged = (best["valve"], best["kind"])
                    c.streak = 1
                if c.streak < cfg["confirmations"]:
                    continue
            else:
                self.largest_evidence = max(self.largest_evidence, evidence)
                if c.ambiguous_since is None:
                    c.ambiguous_since = time
                if not self.report_sets or time - c.ambiguous_since < cfg["unresolved_after"] - 1e-9:
                    continue
            i = best["valve"]
            if best["kind"] == "stuck_open":
                of, cf = 1.0, 1.0
            elif best["kind"] == "stuck_closed":
                of, cf = 0.0, 0.0
            else:
                of, cf = min(max(1.0 - best["dev"], 0.0), 1.0), 0.0
            consistent = []
            if not resolved:
                for v, kind in c.suspects:
                    consistent.append(dict(path=c.valves[v][0], valve=c.valves[v][1], kind=kind))
                    c.reported[v] = True
            c.reported[i] = True
            c.open_flow[i] = of
            c.closed_flow[i] = cf
            self.identified.append(dict(path=c.valves[i][0], valve=c.valves[i][1],
                                        kind=best["kind"], time_s=time, open_flow=of,
                                        closed_flow=cf, consistent_with=consistent))
            c.restart()
            c.ambiguous_since = None


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    log = "--log" in sys.argv
    if len(args) != 1:
        sys.exit(__doc__)
    d = args[0]
    sc, head, rows, _plant, (Ts, T, n) = load_run(d)
    summ = json.load(open(d + "/summary.json"))
    fh = sc.get("fault_handling", {})
    if fh.get("mode") != "identify":
        sys.exit("identcheck.py: the run is not under fault_handling.mode = identify")
    cfg = dict(DEFAULTS)
    for k, v in fh.get("identifier", {}).items():
        if k != "type":
            cfg[k] = v
    if fh.get("identifier", {}).get("type", "flow_balance") != "flow_balance":
        sys.exit("identcheck.py: only the flow_balance identifier is covered")
    wear = fh.get("wear_levelling", True)
    if len(rows) > 1 and abs(rows[1]["time_s"] - rows[0]["time_s"] - T) > 1e-9 * T:
        sys.exit("identcheck.py: needs run.trace_every = 1")
    ident = Identifier(sc, cfg, wear, log=log)
    for i, r in enumerate(rows):
        t = i * T  # the simulator's clock (docs/simulation.md)
        codes = {p: int(r["code_" + p]) for p in PATHS}
        ident.observe(t, r["measured_position_m"], r["measured_pressure_a_pa"],
                      r["measured_pressure_b_pa"], r["supply_pressure_pa"],
                      r["tank_pressure_pa"], codes)

    dh_f = summ["faults"]
    findings = []

    def rel(a, b):
        return abs(a - b) / max(abs(a), abs(b), 1e-300)

    mine = ident.identified
    theirs = dh_f.get("identified", [])
    for k in range(max(len(mine), len(theirs))):
        a = mine[k] if k < len(mine) else None
        b = theirs[k] if k < len(theirs) else None
        if a is None or b is None:
            findings.append(f"identified[{k}]: oracle {a}, dh {b}")
            continue
        for key in ("path", "valve", "kind", "time_s", "consistent_with"):
            if a[key] != b[key]:
                findings.append(f"identified[{k}].{key}: oracle {a[key]}, dh {b[key]}")
        for key in ("open_flow", "closed_flow"):
            if rel(a[key], b[key]) > 1e-9:
                findings.append(f"identified[{k}].{key}: oracle {a[key]}, dh {b[key]}")
    per_fault = []
    for k, f in enumerate(dh_f.get("faults", [])):
        eff = effective_from_trace(d, f, f.get("at", 0.0))
        ida = next((x["time_s"] for x in mine
                    if (x["path"], x["valve"], x["kind"]) == (f["path"], f["valve"], f["kind"])), None)
        sus = next((x["time_s"] for x in mine
                    if (x["path"], x["valve"], x["kind"]) == (f["path"], f["valve"], f["kind"])
                    or any((m["path"], m["valve"], m["kind"]) == (f["path"], f["valve"], f["kind"])
                           for m in x["consistent_with"])), None)
        delay = ida - eff if ida is not None and eff is not None else None
        got = dict(fault_effective_at_s=eff, identified_at_s=ida, identification_delay_s=delay,
                   suspected_at_s=sus)
        per_fault.append(got)
        for key, v in got.items():
            w = f.get(key)
            same = (v is None and w is None) or (v is not None and w is not None and (
                v == w if key != "identification_delay_s" else abs(v - w) <= 1e-12))
            if not same:
                findings.append(f"faults[{k}].{key}: oracle {v}, dh {w}")
    diag = dict(dh_f.get("identifier", []))
    mine_diag = dict(rows=float(ident.rows), solves=float(ident.solves),
                     scale_a=ident.chambers[0].scale, scale_b=ident.chambers[1].scale,
                     largest_evidence_not_flagged=ident.largest_evidence,
                     unit_volume_m3=ident.unit, descent_passes=float(ident.passes))
    worst = {}
    for key, v in mine_diag.items():
        if key not in diag:
            findings.append(f"identifier.{key}: missing in dh's summary")
            continue
        e = rel(v, diag[key]) if (v != 0.0 or diag[key] != 0.0) else 0.0
        worst[key] = [v, diag[key]]
        tol = 0.0 if key in ("rows", "solves") else 1e-9
        if key == "descent_passes":
            tol = math.inf  # the passes depend on every rounding of the descent: shown only
        if e > tol:
            findings.append(f"identifier.{key}: oracle {v}, dh {diag[key]} (relative {e:.2e})")
    print(f"{d}: fit={cfg['fit']} wear_levelling={wear} rows={ident.rows} solves={ident.solves}")
    for x in mine:
        cw = ", ".join(f"{m['path']}:{m['valve']}:{m['kind']}" for m in x["consistent_with"])
        print(f"  oracle: {x['path']}:{x['valve']} {x['kind']} at {x['time_s']:.3f} s"
              + (f" consistent_with [{cw}]" if cw else ""))
    for x in theirs:
        cw = ", ".join(f"{m['path']}:{m['valve']}:{m['kind']}" for m in x["consistent_with"])
        print(f"  dh:     {x['path']}:{x['valve']} {x['kind']} at {x['time_s']:.3f} s"
              + (f" consistent_with [{cw}]" if cw else ""))
    for key, (a, b) in worst.items():
        print(f"  {key}: oracle {a!r}, dh {b!r}")
    for f in findings:
        print("  FINDING " + f)
    exact = sorted(k for k, (a, b) in worst.items() if a == b)
    print(f"  bit for bit: {', '.join(exact)}")
    out = dict(fit=cfg["fit"], exact=exact, rows=ident.rows, solves=ident.solves, identified=len(mine),
               dh_identified=len(theirs), faults=per_fault, diagnostics=worst,
               findings=findings, sets=sum(1 for x in mine if x["consistent_with"]))
    print("IDENT " + json.dumps(out))
    sys.exit(1 if findings else 0)


if __name__ == "__main__":
    main()
