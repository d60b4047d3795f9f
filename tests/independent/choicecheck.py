"""Check the force controller's CHOICE (which four codes it commands) against dh's trace.

usage: python3 choicecheck.py DH_OUT_DIR

Written from dh's docs alone (docs/controllers.md "Force controllers", docs/model.md
section 4 and readings R12, R20-R25, R43-R44, docs/faults.md sections 2 and 3,
docs/scenarios.md "valve" and "controller"), never from dh's Rust sources. Where the docs
were silent (the side tables' order, where a ring of the circulating assignment starts and
how the rings are formed again when the conditions change), the reading was settled
against dh's traces alone, and the docs now state it.

At every controller sample of a `dh simulate --out DIR` run (trace_every = 1), from the
row's measurements (encoder position, velocity estimate, measured pressures, supply and tank
pressures) and force reference, the command is chosen again:

  * the candidate tables: each DFCU's openings in their table order (equal_size: opening k
    opens valves 0..k-1, k = 0..count; binary: codes 0 .. 2^bits - 1; custom: `openings`
    as listed, else every code in ascending order), a side's candidates every (inlet,
    outlet) pair, the inlet's opening index major;
  * eq 6 references, the estimator's prediction (euler, heun, rk4) of every candidate;
  * n_cand_search: eq 7 keeps the n_cand least J_side (ties: lower table index), eq 8 over
    the kept pairs (ties: lower (A index, B index)); exhaustive_search: eq 8 over every pair;
  * switch_weight: W_s times the valves whose state the candidate's command (its realised
    codes, circulated under wear levelling) changes from the previous command (the trace's
    codes at the previous controller sample; closed before the first), in eq 8 only;
  * fault_handling = "known": from each onset, the tables re-realised (faults.md sec. 2);
  * fault_handling.wear_levelling: the circulating assignment (faults.md sec. 3).

The chosen codes are compared with the row's codes. A sample where they differ but dh's
choice is, in this implementation's own arithmetic, within rounding (TIE_RELATIVE of the
cost's scale) of being the least cost is a `near_tie`, counted apart from a `mismatch`.
The last line is `ORACLE {json}`: samples compared, matches, near ties, mismatches, the
first mismatch, and what the run exercised (README.md).
"""

import json
import math
import sys

import dhmodel
import replay
from dhmodel import PATHS, unit_flow

# A difference of costs below this fraction of its scale ((pS - pT) for eq 7, (pS - pT) A_A
# for eq 8) is rounding: the two implementations order their sums differently.
TIE_RELATIVE = 1e-12
# faults.md section 2: a duplicate opening's size.
DUPLICATE_SIZE = 1e6


def popcount(c):
    return bin(c).count("1")


class Dfcu:
    """One path's valves, sizes and openings (docs/scenarios.md, model.md R12)."""

    def __init__(self, vd):
        self.specs = dhmodel.dfcu_valves(vd)
        n = len(self.specs)
        t = vd["type"]
        if t == "equal_size":
            self.sizes = [1.0] * n
            self.openings = [(1 << k) - 1 for k in range(n + 1)]
        elif t == "binary":
            self.sizes = [float(2 ** i) for i in range(n)]
            self.openings = list(range(2 ** n))
        else:
            kmin = min(s.k for s in self.specs)
            self.sizes = [e["size"] if "size" in e else s.k / kmin
                          for e, s in zip(vd["valves"], self.specs)]
            self.openings = list(vd["openings"]) if "openings" in vd else list(range(2 ** n))
        # faults.md: "valves with identical descriptions are interchangeable"
        self.ident = [(s.k, s.x, s.b, s.delay, s.ramp, z) for s, z in zip(self.specs, self.sizes)]
        self.set_conditions([(1.0, 0.0, True)] * n)

    def set_conditions(self, cond):
        """faults.md section 2: per valve (open flow, closed flow, may be commanded)."""
        self.cond = cond
        n = len(self.specs)
        self.real = []      # per opening: the code of the valves that realise it
        self.classes = []   # per opening: [((x, b), summed coefficient)] in valve order
        self.size = []      # per opening: b^T u of the valves commanded
        seen = {}
        for oi, code in enumerate(self.openings):
            real = 0
            for i in range(n):
                if not (code >> i) & 1:
                    continue
                if cond[i][2]:
                    real |= 1 << i
                    continue
                for j in range(n):
                    if (cond[j][2] and self.ident[j] == self.ident[i]
                            and not (code >> j) & 1 and not (real >> j) & 1):
                        real |= 1 << j
                        break
            cls = {}
            for i, s in enumerate(self.specs):
                fac = cond[i][0] if (real >> i) & 1 else cond[i][1]
                if fac != 0.0:
                    key = (s.x, s.b)
                    cls[key] = cls.get(key, 0.0) + fac * s.k
            size = 0.0
            for i in range(n):
                if (real >> i) & 1:
                    size += self.sizes[i]
            if real in seen:
                size = DUPLICATE_SIZE
            else:
                seen[real] = oi
            self.real.append(real)
            self.classes.append(list(cls.items()))
            self.size.append(size)


class Rings:
    """faults.md section 3, the circulating assignment of one DFCU.

    Each ring is kept as its members in ring order from the open run's start: the first
    `n` are open (opened longest ago first), the rest closed (closed longest ago first).
    """

    def __init__(self, dfcu):
        self.dfcu = dfcu
        self.rings = []
        self.current = 0  # the physical code last commanded
        self.regroup()

    def regroup(self):
        """New rings for new conditions (every path's, at every change): each ring's open
        members first, then its closed members, each by valve number (what dh does; the
        run's history is not kept across a change)."""
        d = self.dfcu
        groups = {}
        for i, (ident, c) in enumerate(zip(d.ident, d.cond)):
            if c[2]:
                groups.setdefault((ident, c), []).append(i)
        self.rings = []
        for g in groups.values():
            if len(g) < 2:
                continue
            opened = [v for v in g if (self.current >> v) & 1]
            closed = [v for v in g if not (self.current >> v) & 1]
            self.rings.append((opened + closed, len(opened)))

    def physical(self, paper_code, commit):
        """The code that realises paper_code (a realised code of the paper assignment)."""
        out = paper_code
        new_rings = []
        for ring, n in self.rings:
            mask = 0
            for v in ring:
                mask |= 1 << v
            n_new = popcount(paper_code & mask)
            if n == 0 and n_new > 0:
                # "opening from all closed starts one valve past the last run's end": the
                # valve skipped waits one turn more
                ring = ring[1:] + ring[:1]
            elif n_new < n:
                # closing drops valves at the run's start (opened longest ago); they are now
                # the valves closed most recently
                ring = ring[n - n_new:n] + ring[n:] + ring[:n - n_new]
            # opening more extends the run at its end (the valves closed longest ago)
            code = 0
            for v in ring[:n_new]:
                code |= 1 << v
            out = (out & ~mask) | code
            new_rings.append((ring, n_new))
        if commit:
            self.rings = new_rings
            self.current = out
        return out


def main():
    d = sys.argv[1]
    sc, head, rows, pl, (Ts, T, every) = replay.load_run(d)
    model = dhmodel.ControllerModel(sc, pl, Ts)
    AA, AB = pl.AA, pl.AB
    ctl = sc["controller"]
    kind = ctl["type"]
    Wup, WuF = ctl["pressure_weight"], ctl["force_weight"]
    Ws = ctl.get("switch_weight", 0.0)
    dfcu = {p: Dfcu(sc["valve"][p]) for p in PATHS}
    fh = sc.get("fault_handling", {})
    mode = fh.get("mode", "none")
    if mode == "identify":
        sys.exit("choicecheck.py: fault_handling.mode = identify is not covered")
    wear = fh.get("wear_levelling", False)
    faults = sorted(sc.get("faults", []), key=lambda f: f.get("at", 0.0))
    told = 0
    rings = {p: Rings(dfcu[p]) for p in PATHS} if wear else None
    span = pl.pS - pl.pT
    tol_p = TIE_RELATIVE * span
    tol_f = TIE_RELATIVE * span * AA

    def tell(upto):
        """faults.md section 2: the conditions of every fault with onset <= upto."""
        nonlocal told
        changed = set()
        while told < len(faults) and faults[told].get("at", 0.0) <= upto:
            f = faults[told]
            p, i, k = f["path"], f["valve"], f["kind"]
            cond = list(dfcu[p].cond)
            if k == "stuck_closed":
                cond[i] = (0.0, 0.0, False)
            elif k == "stuck_open":
                cond[i] = (1.0, 1.0, False)
            elif k == "degraded":
                cond[i] = (f.get("flow_factor", 0.5), 0.0, True)
            else:  # slow: treated as unavailable
                cond[i] = (1.0, 0.0, False)
            dfcu[p].cond = cond
            changed.add(p)
            told += 1
        for p in changed:
            dfcu[p].set_conditions(dfcu[p].cond)
        if changed and rings:
            # every path's rings are formed again whenever the conditions change
            for p in PATHS:
                rings[p].regroup()

    def sides():
        A = [(i, o) for i in range(len(dfcu["pa"].openings)) for o in range(len(dfcu["at"].openings))]
        B = [(i, o) for i in range(len(dfcu["pb"].openings)) for o in range(len(dfcu["bt"].openings))]
        return A, B

    candA, candB = sides()
    n_keep = ctl.get("n_cand", 0)

    def side_predictions(chamber, inl, outl, cands, p0, x, v, pS, pT):
        res = []
        for (i, o) in cands:
            ci, co = inl.classes[i], outl.classes[o]

            def qin(p, ci=ci):
                q = 0.0
                for (xx, b), c in ci:
                    q += c * unit_flow(pS, p, xx, b)
                return q

            def qout(p, co=co):
                q = 0.0
                for (xx, b), c in co:
                    q += c * unit_flow(p, pT, xx, b)
                return q
            res.append(model.predict(chamber, p0, x, v, qin, qout))
        return res

    stats = dict(samples=0, matches=0, near_ties=0, mismatches=0, first_mismatch=None,
                 cut_ties=0, pair_ties=0, distinct_commands=0, duplicates_chosen=0,
                 reselected=0, circulated=0)
    commands_seen = set()
    prev = {p: 0 for p in PATHS}
    first_lines = []
    for k in range(0, len(rows), every):
        r = rows[k]
        tk = k * T
        if mode == "known":
            # faults.md section 2: told at the onset, acted on from the first controller
            # sample at or after it (an onset at a sample: that sample)
            tell(tk + dhmodel.TIME_EPSILON)
        pS, pT, F, par, pbr, x, v = replay.controller_inputs(r, pl)
        pa0, pb0 = r["measured_pressure_a_pa"], r["measured_pressure_b_pa"]
        phA = side_predictions("A", dfcu["pa"], dfcu["at"], candA, pa0, x, v, pS, pT)
        phB = side_predictions("B", dfcu["pb"], dfcu["bt"], candB, pb0, x, v, pS, pT)
        # per-side costs of eq 8 (size term + switching term, R43)
        # R43, controllers.md "The switching penalty": n_switch counts the valves whose
        # state the candidate's command changes from the previous command (the trace's
        # codes at the last controller sample): the command it would issue, so the
        # realised code, circulated under wear levelling (rings previewed, not advanced).
        def switches(p):
            dd = dfcu[p]
            out = []
            for oi, rc in enumerate(dd.real):
                if rings:
                    c = rings[p].physical(rc, commit=False)
                else:
                    c = rc
                out.append(popcount(c ^ prev[p]))
            return out

        def side_cost(cands, inl, outl, sin, sout):
            out = []
            for (i, o) in cands:
                s = WuF * (inl.size[i] + outl.size[o])
                if Ws != 0.0:
                    s += Ws * (sin[i] + sout[o])
                out.append(s)
            return out
        if Ws != 0.0:
            sw = {p: switches(p) for p in PATHS}
        else:
            sw = {p: None for p in PATHS}
        pvA, pvB = (sw["pa"], sw["at"]), (sw["pb"], sw["bt"])
        cA = side_cost(candA, dfcu["pa"], dfcu["at"], *pvA)
        cB = side_cost(candB, dfcu["pb"], dfcu["bt"], *pvB)
        fA = [p * AA for p in phA]
        fB = [p * AB for p in phB]

        def pair_J(a, b):
            return abs(F - fA[a] + fB[b]) + cA[a] + cB[b]

        if kind == "n_cand_search":
            JA = [abs(par - p) + Wup * (dfcu["pa"].size[i] + dfcu["at"].size[o])
                  for p, (i, o) in zip(phA, candA)]
            JB = [abs(pbr - p) + Wup * (dfcu["pb"].size[i] + dfcu["bt"].size[o])
                  for p, (i, o) in zip(phB, candB)]
            nA, nB = min(n_keep, len(candA)), min(n_keep, len(candB))
            ordA = sorted(range(len(candA)), key=lambda j: (JA[j], j))
            ordB = sorted(range(len(candB)), key=lambda j: (JB[j], j))
            keepA, keepB = sorted(ordA[:nA]), sorted(ordB[:nB])
            for ordX, JX, nX in ((ordA, JA, nA), (ordB, JB, nB)):
                if nX < len(ordX) and abs(JX[ordX[nX]] - JX[ordX[nX - 1]]) <= tol_p:
                    stats["cut_ties"] += 1
        else:
            keepA, keepB = range(len(candA)), range(len(candB))
        best, pair = math.inf, None
        second = math.inf
        for a in keepA:
            dA = F - fA[a]
            ca = cA[a]
            for b in keepB:
                j = abs(dA + fB[b]) + ca + cB[b]
                if j < best:
                    second = best
                    best, pair = j, (a, b)
                elif j < second:
                    second = j
        if second - best <= tol_f:
            stats["pair_ties"] += 1
        a, b = pair
        (ia, oa), (ib, ob) = candA[a], candB[b]
        paper = {"pa": dfcu["pa"].real[ia], "at": dfcu["at"].real[oa],
                 "pb": dfcu["pb"].real[ib], "bt": dfcu["bt"].real[ob]}
        if dfcu["pa"].size[ia] >= DUPLICATE_SIZE or dfcu["at"].size[oa] >= DUPLICATE_SIZE \
                or dfcu["pb"].size[ib] >= DUPLICATE_SIZE or dfcu["bt"].size[ob] >= DUPLICATE_SIZE:
            stats["duplicates_chosen"] += 1
        nominal = {"pa": dfcu["pa"].openings[ia], "at": dfcu["at"].openings[oa],
                   "pb": dfcu["pb"].openings[ib], "bt": dfcu["bt"].openings[ob]}
        if paper != nominal:
            stats["reselected"] += 1
        mine = dict(paper)
        if rings:
            for p in PATHS:
                mine[p] = rings[p].physical(paper[p], commit=False)
            if mine != paper:
                stats["circulated"] += 1
        dh = {p: int(r["code_" + p]) for p in PATHS}
        stats["samples"] += 1
        commands_seen.add(tuple(dh[p] for p in PATHS))
        if mine == dh:
            stats["matches"] += 1
            dh_paper = paper
        else:
            # dh's codes as candidates of this implementation's tables
            dh_paper = None
            if rings:
                # the opening whose circulated code is dh's
                inv = {}
                for p in PATHS:
                    for oi, rc in enumerate(dfcu[p].real):
                        if rings[p].physical(rc, commit=False) == dh[p]:
                            inv.setdefault(p, rc)
                if len(inv) == 4:
                    dh_paper = inv
            else:
                dh_paper = dh
            why = None
            tie = False
            if dh_paper is not None:
                try:
                    ia2 = next(i for i, c in enumerate(dfcu["pa"].real) if c == dh_paper["pa"])
                    oa2 = next(i for i, c in enumerate(dfcu["at"].real) if c == dh_paper["at"])
                    ib2 = next(i for i, c in enumerate(dfcu["pb"].real) if c == dh_paper["pb"])
                    ob2 = next(i for i, c in enumerate(dfcu["bt"].real) if c == dh_paper["bt"])
                    a2 = candA.index((ia2, oa2))
                    b2 = candB.index((ib2, ob2))
                    j2 = pair_J(a2, b2)
                    # equal costs are a tie the order decides: only a difference within
                    # rounding is a near tie
                    tie = 0.0 < j2 - best <= tol_f
                    why = f"dh's J {j2!r} vs least {best!r}"
                    if kind == "n_cand_search":
                        for X, JX, ordX, nX, jx in (("A", JA, ordA, nA, a2), ("B", JB, ordB, nB, b2)):
                            cut = JX[ordX[nX - 1]]
                            if JX[jx] - cut > tol_p:
                                tie = False
                                why += f"; dh's side {X} candidate J_side {JX[jx]!r} above the cut {cut!r}"
                except StopIteration:
                    why = "dh's code is not a realised opening of these tables"
            else:
                why = "dh's code is not a circulated opening"
            if tie:
                stats["near_ties"] += 1
            else:
                stats["mismatches"] += 1
                if stats["first_mismatch"] is None:
                    stats["first_mismatch"] = {"t": r["time_s"], "mine": mine, "dh": dh, "why": why}
            if len(first_lines) < 10:
                first_lines.append(f"  t={r['time_s']} mine {mine} dh {dh} ({'near tie' if tie else 'MISMATCH'}: {why})")
            if dh_paper is None:
                dh_paper = paper
        if rings:
            for p in PATHS:
                rings[p].physical(dh_paper[p], commit=True)
        prev = dh
    stats["distinct_commands"] = len(commands_seen)
    print(f"== {d}: {kind} ({model.est}), n_cand {n_keep if kind == 'n_cand_search' else '-'}, "
          f"switch_weight {Ws}, fault_handling {mode}, wear_levelling {wear}")
    print(f"  {stats['samples']} controller samples: {stats['matches']} match, "
          f"{stats['near_ties']} near ties, {stats['mismatches']} mismatches")
    for line in first_lines:
        print(line)
    print("ORACLE " + json.dumps({"dir": d, "choice": stats}))


if __name__ == "__main__":
    main()
