#!/usr/bin/env python3
"""Outsider's audit of the numbers dh's commands other than `simulate` write.

usage: audit.py DH WORKDIR

Every number `dh compare`, `dh sweep` (grid and Monte Carlo), `dh merge`, `dh faults` and
`dh reproduce --quick` write is checked against what the docs define it to be: against the
`dh simulate` of the run it stands for (run again here, one at a time), or recomputed from
those runs' files (docs/cli.md, docs/simulation.md, docs/model.md section 9, docs/faults.md).
Each output directory is also checked for wholeness: the documented files, no NaN/inf text,
CSV headers as documented. Python 3, standard library only; written from the docs, never
from dh's sources. The last line is `AUDIT {json}`: numbers checked per command and the
findings (empty when everything agreed); exit status 1 if there are findings.
"""

import csv
import hashlib
import json
import math
import os
import re
import shutil
import subprocess
import sys

PATHS = ["pa", "at", "pb", "bt"]
DUR = "0.6"  # simulated seconds of every tracking run here (the move starts at 0.5 s)


class Audit:
    def __init__(self, dh, work):
        self.dh, self.work = dh, work
        self.checked = {}
        self.findings = []
        self.section = "?"
        self._sim = {}

    # -- running dh -------------------------------------------------------------------
    def dh_run(self, args, ok=(0,)):
        p = subprocess.run([self.dh, "--no-progress"] + args, capture_output=True, text=True)
        if p.returncode not in ok:
            raise SystemExit(f"dh {' '.join(args)}: exit {p.returncode}\n{p.stderr}")
        return p.stdout

    def out(self, name):
        d = os.path.join(self.work, name)
        if os.path.exists(d) and not os.path.exists(os.path.join(d, ".dh-output")):
            shutil.rmtree(d)
        return d

    def simulate(self, scenario, sets=(), faults=()):
        """`dh simulate` of one run (cached): its summary.json and the directory."""
        key = (scenario, tuple(sets), tuple(faults))
        if key not in self._sim:
            d = self.out(f"sim-{len(self._sim)}")
            args = ["-q", "simulate", scenario, "--out", d, "--no-plots"]
            for s in sets:
                args += ["--set", s]
            for f in faults:
                args += ["--fault", f]
            self.dh_run(args)
            self._sim[key] = (load_json(os.path.join(d, "summary.json")), d)
        return self._sim[key]

    # -- comparing --------------------------------------------------------------------
    def count(self, n=1):
        self.checked[self.section] = self.checked.get(self.section, 0) + n

    def finding(self, what, theirs, expected, note=""):
        self.findings.append({"command": self.section, "what": what, "written": theirs,
                              "expected": expected, "note": note})
        print(f"  FINDING [{self.section}] {what}: written {theirs!r}, expected {expected!r}"
              + (f" ({note})" if note else ""))

    def eq(self, what, theirs, expected, note=""):
        self.count()
        if not same(theirs, expected):
            self.finding(what, theirs, expected, note)

    def close(self, what, theirs, expected, rel, note=""):
        self.count()
        if theirs is None or expected is None:
            if theirs is not expected:
                self.finding(what, theirs, expected, note)
        elif abs(theirs - expected) > rel * max(abs(expected), 1e-300):
            self.finding(what, theirs, expected, note + f" (tolerance {rel:g} relative)")

    def tree(self, what, theirs, expected, skip=("wall_s",)):
        """Every leaf of two JSON values equal (bit for bit), keys alike."""
        if isinstance(expected, dict):
            if not isinstance(theirs, dict) or set(theirs) != set(expected):
                self.count()
                self.finding(what + " keys", sorted(theirs or {}), sorted(expected))
                return
            for k in expected:
                if k not in skip:
                    self.tree(f"{what}.{k}", theirs[k], expected[k], skip)
        elif isinstance(expected, list):
            if not isinstance(theirs, list) or len(theirs) != len(expected):
                self.count()
                self.finding(what + " length", theirs, expected)
                return
            for i, (a, b) in enumerate(zip(theirs, expected)):
                self.tree(f"{what}[{i}]", a, b, skip)
        else:
            self.eq(what, theirs, expected)

    def shown(self, what, text, value, digits=3, unit_scale=1.0):
        """A printed number (human units) against the value it shows."""
        self.count()
        if value is None:
            if text.strip() not in ("-", "null", "none", ""):
                self.finding(what + " (printed)", text, None)
            return
        try:
            t = float(text)
        except ValueError:
            self.finding(what + " (printed, not a number)", text, value)
            return
        v = value * unit_scale
        if v == 0:
            ok = t == 0
        else:
            # the printed text is the value rounded to `digits` significant digits (or more)
            tol = 0.5 * 10 ** (math.floor(math.log10(abs(v))) - digits + 1) * 1.0000001
            ok = abs(t - v) <= tol
        if not ok:
            self.finding(what + " (printed)", text, v, f"{digits} significant digits")


def same(a, b):
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    return a == b


def load_json(path):
    def bad(c):
        raise ValueError(f"{path}: non-finite number {c}")
    with open(path) as f:
        return json.load(f, parse_constant=bad)


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def num(cell):
    if cell == "":
        return None
    return float(cell)


def flat_metric(m, col):
    """A sweep.csv column from a summary's metrics (docs/cli.md, `dh sweep`)."""
    e = m.get("energy") or {}
    if col == "valve_switches":
        return sum(m["valve_switches"].values())
    if col.startswith("valve_switches_"):
        return m["valve_switches"][col.rsplit("_", 1)[1]]
    if col == "throttling_loss_j":
        t = e.get("throttling_loss_j")
        return None if t is None else sum(t[p] for p in PATHS)
    if col.endswith("_j") or col == "efficiency":
        return e.get(col)
    return m[col]


def chacha20_words(key, stream, counter):
    """One ChaCha20 block (djb's layout: 64-bit counter, 64-bit nonce) as 16 words."""
    m = 0xFFFFFFFF
    st = [0x61707865, 0x3320646E, 0x79622D32, 0x6B206574]
    st += [int.from_bytes(key[4 * i:4 * i + 4], "little") for i in range(8)]
    st += [counter & m, counter >> 32, stream & m, stream >> 32]
    x = st[:]

    def qr(a, b, c, d):
        for (p, q, r, n) in ((a, b, d, 16), (c, d, b, 12), (a, b, d, 8), (c, d, b, 7)):
            x[p] = (x[p] + x[q]) & m
            x[r] ^= x[p]
            x[r] = ((x[r] << n) | (x[r] >> (32 - n))) & m
    for _ in range(10):
        qr(0, 4, 8, 12), qr(1, 5, 9, 13), qr(2, 6, 10, 14), qr(3, 7, 11, 15)
        qr(0, 5, 10, 15), qr(1, 6, 11, 12), qr(2, 7, 8, 13), qr(3, 4, 9, 14)
    return [(x[i] + st[i]) & m for i in range(16)]


def unit_numbers(seed, sample, key, n):
    """docs/cli.md, Monte Carlo: the first n unit numbers of (seed, sample, key)."""
    k = hashlib.sha256(b"dh-sweep-sample-v1\0" + seed.to_bytes(8, "little")
                       + key.encode()).digest()
    words = chacha20_words(k, sample, 0)
    out = []
    for i in range(n):
        w = words[2 * i] | words[2 * i + 1] << 32
        out.append(((w >> 11) + 0.5) / 2 ** 53)
    return out


def wholeness(a, d, files, csv_headers=None):
    """The documented files present, nothing else but the marker, no NaN/inf text."""
    present = sorted(f for f in os.listdir(d) if f != ".dh-output")
    a.eq(f"{os.path.basename(d)}: files", present, sorted(files))
    for root, _, fs in os.walk(d):
        for f in fs:
            p = os.path.join(root, f)
            if not f.endswith((".csv", ".json", ".md", ".toml", ".svg", ".html")):
                continue
            text = open(p, encoding="utf-8").read()
            a.count()
            # a token standing alone (not inside a word such as "info" or "Infinite")
            bad = re.findall(r"(?<![A-Za-z_#-])(NaN|nan|-?inf|-?Infinity)(?![A-Za-z_-])", text)
            if bad:
                a.finding(f"{os.path.relpath(p, a.work)}: non-finite text", bad[:3], [])
            if f.endswith(".json"):
                try:
                    load_json(p)
                except ValueError as e:
                    a.finding(f"{os.path.relpath(p, a.work)}: JSON", str(e), "finite JSON")
    for name, header in (csv_headers or {}).items():
        a.eq(f"{name}: header", read_csv(os.path.join(d, name))[0], header)


# ----------------------------------------------------------------------------------------
def audit_simulate(a):
    """Switching and energy of `dh simulate` against its trace (what the trace allows)."""
    a.section = "simulate"
    for scen in ["paper-250kg", "binary-4x4-exhaustive", "paper-force-1200mpa"]:
        s, d = a.simulate(scen, [f"run.duration={DUR}"])
        m = s["metrics"]
        # every metric is over every sensor sample, whatever run.trace_every keeps
        s7, _ = a.simulate(scen, [f"run.duration={DUR}", "run.trace_every=7"])
        a.tree(f"{scen} metrics with trace_every=7", s7["metrics"], m)
        hdr, rows = read_csv(os.path.join(d, "trace.csv"))
        col = {h: i for i, h in enumerate(hdr)}
        a.eq(f"{scen} trace columns", len(hdr), 30)
        t = [float(r[col["time_s"]]) for r in rows]
        per = {}
        last, least = {}, None
        for p in PATHS:
            n = len(m["valve_switches_per_valve"][p])
            per[p] = [0] * n
            codes = [int(r[col["code_" + p]]) for r in rows]
            for k in range(1, len(codes)):
                x = codes[k] ^ codes[k - 1]
                for i in range(n):
                    if x >> i & 1:
                        per[p][i] += 1
                        if (p, i) in last:
                            iv = t[k] - last[(p, i)]
                            least = iv if least is None else min(least, iv)
                        last[(p, i)] = t[k]
            a.eq(f"{scen} valve_switches_per_valve.{p}", m["valve_switches_per_valve"][p], per[p])
            a.eq(f"{scen} valve_switches.{p}", m["valve_switches"][p], sum(per[p]))
        busiest = max(max(v) for v in per.values())
        a.close(f"{scen} max_valve_switching_frequency_hz", m["max_valve_switching_frequency_hz"],
                busiest / (t[-1] - t[0]), 1e-12)
        a.close(f"{scen} min_valve_switch_interval_s", m["min_valve_switch_interval_s"], least, 1e-12)
        e = m["energy"]
        th = sum(e["throttling_loss_j"][p] for p in PATHS)
        res = e["supply_j"] - e["returned_to_tank_j"] - (th + e["mechanical_work_j"]
                                                          + e["stored_change_j"]
                                                          + e["cavitation_floor_j"])
        a.count()
        if abs(res - e["balance_residual_j"]) > 1e-12 * e["supply_j"]:
            a.finding(f"{scen} balance_residual_j", e["balance_residual_j"], res)
        a.close(f"{scen} balance_residual_relative", e["balance_residual_relative"],
                e["balance_residual_j"] / e["supply_j"], 1e-12)
        a.close(f"{scen} efficiency", e["efficiency"], e["mechanical_work_out_j"] / e["supply_j"],
                1e-12)
        a.count()
        if e["mechanical_work_out_j"] < e["mechanical_work_j"] - 1e-12 * e["supply_j"]:
            a.finding(f"{scen} mechanical_work_out_j >= mechanical_work_j",
                      e["mechanical_work_out_j"], e["mechanical_work_j"])
        # from the trace, at 1 ms (so to about 1 %): the hydraulic work, F v by trapezoids
        F = [float(r[col["force_n"]]) for r in rows]
        v = [float(r[col["velocity_m_per_s"]]) for r in rows]
        w = sum(0.5 * (F[k] * v[k] + F[k - 1] * v[k - 1]) * (t[k] - t[k - 1])
                for k in range(1, len(t)))
        a.count()
        if abs(w - e["mechanical_work_j"]) > 0.02 * max(abs(e["mechanical_work_j"]),
                                                         1e-3 * e["supply_j"]):
            a.finding(f"{scen} mechanical_work_j vs trapezoid of force_n * velocity",
                      e["mechanical_work_j"], w, "2 % (1-ms trace)")
        # the mechanical side: work = friction + load + kinetic change (no end stop here)
        sc = open(os.path.join(d, "scenario.toml")).read()
        mass = float(re.search(r"(?m)^mass = (\S+)", sc).group(1))
        ke = 0.5 * mass * (v[-1] ** 2 - v[0] ** 2)
        a.close(f"{scen} mechanical_work_j = friction + load + kinetic change",
                e["mechanical_work_j"], e["friction_loss_j"] + e["load_work_j"] + ke, 1e-6)
        # docs/model.md section 9: the kinetic terms and the mechanical residual
        a.close(f"{scen} kinetic_change_j = m (v_end^2 - v_0^2) / 2 of the trace",
                e["kinetic_change_j"], ke, 1e-9 if abs(ke) > 1e-9 else 1.0)
        a.eq(f"{scen} end_stop_loss_j (no end stop here)", e["end_stop_loss_j"], 0.0)
        a.close(f"{scen} mechanical_residual_j = what the mechanical side leaves",
                e["mechanical_residual_j"],
                e["mechanical_work_j"] - (e["friction_loss_j"] + e["friction_hold_loss_j"]
                                          + e["load_work_j"] + e["kinetic_change_j"]
                                          + e["end_stop_loss_j"]), 1e-9)
        # the stored change against the state function sum V p^2 / (2 B) of the end states
        # (model.md section 9: they differ by integral p^2 dV / (2 B), 1e-4 of the supply)
        geo = {k: float(re.search(rf"(?m)^{k} = (\S+)", sc).group(1))
               for k in ("piston_diameter", "rod_diameter", "stroke", "dead_volume_a",
                         "dead_volume_b", "bulk_modulus")}
        aa = math.pi / 4 * geo["piston_diameter"] ** 2
        ab = aa - math.pi / 4 * geo["rod_diameter"] ** 2

        def state_energy(r):
            x = float(r[col["position_m"]])
            pa, pb = float(r[col["pressure_a_pa"]]), float(r[col["pressure_b_pa"]])
            va = geo["dead_volume_a"] + aa * x
            vb = geo["dead_volume_b"] + ab * (geo["stroke"] - x)
            return (va * pa ** 2 + vb * pb ** 2) / (2 * geo["bulk_modulus"])
        de = state_energy(rows[-1]) - state_energy(rows[0])
        a.count()
        if abs(de - e["stored_change_j"]) > 1e-3 * e["supply_j"]:
            a.finding(f"{scen} stored_change_j vs the end states' sum V p^2 / (2 B)",
                      e["stored_change_j"], de, "1e-3 of the supply")
        # the trace's derived columns, in the units their names say
        fe = pe = fq = mq = 0.0
        for r in rows:
            f = float(r[col["force_n"]])
            fq = max(fq, abs(f - (float(r[col["pressure_a_pa"]]) * aa
                                  - float(r[col["pressure_b_pa"]]) * ab)) / 1e4)
            fe = max(fe, abs(float(r[col["force_error_n"]])
                             - (float(r[col["force_reference_n"]]) - f)))
            if r[col["position_error_m"]] != "":
                pe = max(pe, abs(float(r[col["position_error_m"]])
                                 - (float(r[col["position_ref_m"]]) - float(r[col["position_m"]]))))
            xm = float(r[col["measured_position_m"]])
            mq = max(mq, abs(xm - float(r[col["position_m"]])), abs(xm / 1e-5 - round(xm / 1e-5)) * 1e-5)
        a.count(4)
        for what, got, lim in (("force_n - (pA A_A - pB A_B), relative to 10 kN", fq, 1e-12),
                               ("force_error_n - (force_reference_n - force_n), N", fe, 1e-9),
                               ("position_error_m - (position_ref_m - position_m), m", pe, 1e-15),
                               ("measured_position_m: the 0.01 mm encoder, m", mq, 0.5e-5 + 1e-12)):
            if got > lim:
                a.finding(f"{scen} trace {what}", got, f"<= {lim}")
        # the printed summary in human units
        txt = a.dh_run(["simulate", scen, "--set", f"run.duration={DUR}", "--out",
                        a.out("sim-print"), "--no-plots"])
        g = re.search(r"valve switches\s+(\d+) \(PA (\d+), AT (\d+), PB (\d+), BT (\d+)\)", txt)
        a.eq(f"{scen} printed valve switches", [int(x) for x in g.groups()],
             [sum(m["valve_switches"].values())] + [m["valve_switches"][p] for p in PATHS])
        g = re.search(r"busiest valve\s+(\d+) switches \((\w+) valve (\d+)\)", txt)
        a.eq(f"{scen} printed busiest valve count", int(g.group(1)), busiest)
        first = next((p, i) for p in PATHS for i, n in enumerate(per[p]) if n == busiest)
        a.eq(f"{scen} printed busiest valve (the first on ties)",
             (g.group(2).lower(), int(g.group(3))), first)
        a.shown(f"{scen} max valve switching frequency",
                re.search(r"max valve switching frequency\s+(\S+) Hz", txt).group(1),
                m["max_valve_switching_frequency_hz"])
        a.shown(f"{scen} supply energy", re.search(r"supply energy\s+(\S+) J", txt).group(1),
                e["supply_j"])
        a.shown(f"{scen} efficiency", re.search(r"efficiency\s+(\S+) %", txt).group(1),
                e["efficiency"], unit_scale=100)
        for side in ("a", "b"):
            pr = [float(r[col[f"pressure_{side}_pa"]]) for r in rows]
            g = re.search(rf"pressure {side.upper()}\s+(\S+) \.\.\. (\S+) MPa", txt)
            a.shown(f"{scen} pressure {side.upper()} min", g.group(1), min(pr), unit_scale=1e-6)
            a.shown(f"{scen} pressure {side.upper()} max", g.group(2), max(pr), unit_scale=1e-6)
        g = re.search(r"throttling losses\s+(\S+) (k?J) \(PA (\S+) (k?J), AT (\S+) (k?J), "
                      r"PB (\S+) (k?J), BT (\S+) (k?J)\)", txt)
        vals = [th] + [e["throttling_loss_j"][p] for p in PATHS]
        for j, v in enumerate(vals):
            scale = 1e-3 if g.group(2 * j + 2) == "kJ" else 1.0
            a.shown(f"{scen} throttling losses [{j}]", g.group(2 * j + 1), v, unit_scale=scale)
        g = re.search(r"mechanical work\s+(\S+) J \(delivered (\S+) J; friction (\S+) J, "
                      r"load (\S+) J\)", txt)
        for j, k in enumerate(["mechanical_work_j", "mechanical_work_out_j", "friction_loss_j",
                               "load_work_j"]):
            a.shown(f"{scen} printed {k}", g.group(j + 1), e[k])
        a.shown(f"{scen} stored energy change",
                re.search(r"stored energy change\s+(\S+) J", txt).group(1), e["stored_change_j"])
        g = re.search(r"energy balance residual\s+(\S+) J \((\S+) of supply\)", txt)
        a.shown(f"{scen} balance residual", g.group(1), e["balance_residual_j"], digits=2)
        a.shown(f"{scen} balance residual relative", g.group(2), e["balance_residual_relative"],
                digits=2)
        a.shown(f"{scen} max force error",
                re.search(r"max force error\s+(\S+) kN", txt).group(1), m["max_force_error_n"],
                unit_scale=1e-3)
        a.shown(f"{scen} peak velocity", re.search(r"\n  peak velocity\s+(\S+) mm/s", txt).group(1),
                m["peak_velocity_m_per_s"], unit_scale=1e3)
        if m["max_position_error_m"] is not None:
            a.shown(f"{scen} rms position error",
                    re.search(r"rms position error\s+(\S+) mm", txt).group(1),
                    m["rms_position_error_m"], unit_scale=1e3)
            a.shown(f"{scen} trajectory peak velocity",
                    re.search(r"trajectory peak velocity\s+(\S+) mm/s", txt).group(1),
                    m["reference_peak_velocity_m_per_s"], unit_scale=1e3)
            a.shown(f"{scen} performance index",
                    re.search(r"performance index\s+(\S+) s", txt).group(1),
                    m["performance_index_s"])
        if m["max_position_error_m"] is not None:
            a.shown(f"{scen} max position error",
                    re.search(r"max position error\s+(\S+) mm", txt).group(1),
                    m["max_position_error_m"], unit_scale=1e3)
        wholeness(a, d, ["summary.json", "trace.csv", "scenario.toml"])


def audit_compare(a):
    a.section = "compare"
    variants = ["paper-250kg", "binary-4x4-ncand", "binary-4x4-exhaustive"]
    d = a.out("compare")
    txt = a.dh_run(["compare"] + variants + ["--set", f"run.duration={DUR}", "--out", d])
    c = load_json(os.path.join(d, "compare.json"))
    a.eq("variants", [v["name"] for v in c["variants"]], variants)
    a.eq("execution", c["execution"], "sequential")
    # A release binary is the one to audit by hand; the Rust test runs its test profile's
    # binary and says so (AUDIT_DEBUG_BUILD=any: a boolean, either way).
    if os.environ.get("AUDIT_DEBUG_BUILD") == "any":
        a.eq("debug_build is a boolean", isinstance(c["debug_build"], bool), True)
    else:
        a.eq("debug_build", c["debug_build"], False)
    a.eq("overrides", c["overrides"], [f"run.duration={DUR}"])
    lines = {ln.split()[0]: ln.split() for ln in txt.splitlines()[2:] if ln.strip()}
    for v in c["variants"]:
        s, sd = a.simulate(v["source"], [f"run.duration={DUR}"])
        a.tree(f"{v['name']}.metrics", v["metrics"], s["metrics"])
        a.tree(f"{v['name']}.diagnostics", v["diagnostics"], s["diagnostics"])
        a.eq(f"{v['name']}.run.simulated_s", v["run"]["simulated_s"], s["run"]["simulated_s"])
        st = v["step_time_us"]
        sc = open(os.path.join(sd, "scenario.toml")).read()
        ts = float(re.search(r"(?m)^sample_time = (\S+)", sc).group(1))
        a.eq(f"{v['name']}.step_time_us.samples", st["samples"],
             int(round(s["run"]["simulated_s"] / ts)) + 1)
        a.count()
        if not st["median"] <= st["p99"] <= st["max"]:
            a.finding(f"{v['name']} median <= p99 <= max", [st["median"], st["p99"], st["max"]],
                      "ordered")
        row = lines[v["name"]]
        m = v["metrics"]
        a.shown(f"{v['name']} max error (mm)", row[1], m["max_position_error_m"], unit_scale=1e3)
        a.shown(f"{v['name']} max force error (N)", row[2], m["max_force_error_n"])
        a.eq(f"{v['name']} switches", int(row[3]), sum(m["valve_switches"].values()))
        a.shown(f"{v['name']} max sw. freq. (Hz)", row[4], m["max_valve_switching_frequency_hz"])
        a.shown(f"{v['name']} supply (kJ)", row[5], m["energy"]["supply_j"], unit_scale=1e-3)
        for i, k in enumerate(["median", "p99", "max"]):
            a.shown(f"{v['name']} step {k} (us)", row[6 + i], st[k])
    wholeness(a, d, ["compare.json", "compare.svg"])
    d = a.out("compare-no-plots")
    a.dh_run(["-q", "compare", "paper-250kg", "binary-4x4-ncand", "--set", f"run.duration={DUR}",
              "--no-plots", "--out", d])
    wholeness(a, d, ["compare.json"])
    # force scenarios: no outer loop, '-' for the position error
    d = a.out("compare-force")
    txt = a.dh_run(["compare", "paper-force-700mpa", "paper-force-1200mpa",
                    "--set", f"run.duration={DUR}", "--out", d])
    c = load_json(os.path.join(d, "compare.json"))
    lines = {ln.split()[0]: ln.split() for ln in txt.splitlines()[2:] if ln.strip()}
    for v in c["variants"]:
        s, _ = a.simulate(v["source"], [f"run.duration={DUR}"])
        a.tree(f"{v['name']}.metrics", v["metrics"], s["metrics"])
        a.tree(f"{v['name']}.diagnostics", v["diagnostics"], s["diagnostics"])
        row = lines[v["name"]]
        a.eq(f"{v['name']} max error (mm) without an outer loop", row[1], "-")
        a.shown(f"{v['name']} max force error (N)", row[2], v["metrics"]["max_force_error_n"])
    svg = open(os.path.join(d, "compare.svg")).read().lower()
    a.count()
    if "force error" not in svg:
        a.finding("compare.svg of force scenarios: the max force error bars", "absent", "present")
    wholeness(a, d, ["compare.json", "compare.svg"])


SWEEP_COLS = ["max_position_error_m", "rms_position_error_m", "peak_velocity_m_per_s",
              "reference_peak_velocity_m_per_s", "performance_index_s",
              "performance_index_simulated_peak_s", "max_force_error_n", "valve_switches",
              "valve_switches_pa", "valve_switches_at", "valve_switches_pb", "valve_switches_bt",
              "max_valve_switching_frequency_hz", "min_valve_switch_interval_s", "supply_j",
              "returned_to_tank_j", "throttling_loss_j", "mechanical_work_j",
              "mechanical_work_out_j", "friction_loss_j", "load_work_j", "kinetic_change_j",
              "end_stop_loss_j", "friction_hold_loss_j", "mechanical_residual_j", "stored_change_j",
              "cavitation_floor_j", "balance_residual_j", "efficiency", "simulated_s", "wall_s",
              "error"]


def check_sweep_rows(a, d, scenario, sets, label, faults=()):
    js = load_json(os.path.join(d, "sweep.json"))
    hdr, rows = read_csv(os.path.join(d, "sweep.csv"))
    grid = [v["key"] for v in js["vary"]]
    rand = [v["key"] for v in js["random"]]
    mc = js["samples"] is not None
    a.eq(f"{label} sweep.csv header", hdr,
         ["run"] + (["sample"] if mc else []) + grid + rand + SWEEP_COLS)
    a.eq(f"{label} rows", len(rows), len(js["runs"]))
    col = {h: i for i, h in enumerate(hdr)}
    for r, run in zip(rows, js["runs"]):
        i = run["index"]
        a.eq(f"{label} run {i}: csv run", int(r[col["run"]]), i)
        if mc:
            a.eq(f"{label} run {i}: sample = index mod N", run["sample"], i % js["samples"])
        sv = [f"{k}={json.dumps(run['values'][k])}" for k in grid + rand]
        for k in grid + rand:
            cell = r[col[k]]
            val = run["values"][k]
            if isinstance(val, str):  # the TOML text as written: a quoted string
                a.eq(f"{label} run {i}: csv {k}", cell, json.dumps(val))
            else:
                a.eq(f"{label} run {i}: csv {k}", float(cell), float(val))
        s, _ = a.simulate(scenario, list(sets) + sv, faults)
        a.tree(f"{label} run {i}: metrics", run["metrics"], s["metrics"])
        # docs/cli.md: a run's `faults` is summary.json's, present exactly when it is
        a.eq(f"{label} run {i}: has faults as summary.json has", "faults" in run, "faults" in s)
        if "faults" in s:
            a.tree(f"{label} run {i}: faults", run.get("faults"), s["faults"])
        a.eq(f"{label} run {i}: simulated_s", run["run"]["simulated_s"], s["run"]["simulated_s"])
        for c in SWEEP_COLS[:-2]:
            want = s["run"]["simulated_s"] if c == "simulated_s" else flat_metric(s["metrics"], c)
            a.eq(f"{label} run {i}: csv {c}", num(r[col[c]]), want)
    return js, rows


def audit_sweep(a):
    a.section = "sweep"
    sets = [f"run.duration={DUR}"]
    # a grid
    d = a.out("sweep-grid")
    txt = a.dh_run(["sweep", "paper-250kg", "--vary", "plant.mass=250,400",
                    "--vary", "controller.n_cand=2,6", "--set", sets[0], "--out", d])
    js, rows = check_sweep_rows(a, d, "paper-250kg", sets, "grid")
    a.eq("grid order (first --vary slowest)",
         [(r["values"]["plant.mass"], r["values"]["controller.n_cand"]) for r in js["runs"]],
         [(250, 2), (250, 6), (400, 2), (400, 6)])
    printed = [ln.split() for ln in txt.splitlines()[2:] if ln.strip() and ln.split()[0][0].isdigit()]
    for p, r in zip(printed, js["runs"]):
        m = r["metrics"]
        a.shown(f"grid run {r['index']} max error (mm)", p[2], m["max_position_error_m"],
                unit_scale=1e3)
        a.shown(f"grid run {r['index']} perf. index (s)", p[3], m["performance_index_s"])
        a.eq(f"grid run {r['index']} switches", int(p[4]), sum(m["valve_switches"].values()))
    wholeness(a, d, ["sweep.csv", "sweep.json", "sweep.svg", "sweep-switches.svg"])
    svg = open(os.path.join(d, "sweep.svg")).read()
    a.count()
    if "position error" not in svg.lower():
        a.finding("grid sweep.svg: the metric named", "no 'position error' text", "the metric")
    # Monte Carlo over a grid key
    d = a.out("sweep-mc")
    mcargs = ["sweep", "paper-250kg", "--vary", "controller.n_cand=2,6",
              "--vary", "plant.mass=uniform:200:500", "--samples", "5", "--seed", "3",
              "--set", sets[0]]
    txt = a.dh_run(mcargs + ["--metric", "valve_switches", "--out", d])
    js, rows = check_sweep_rows(a, d, "paper-250kg", sets, "monte carlo")
    mc_js, mc_rows = js, rows
    for r in js["runs"]:
        (u,) = unit_numbers(3, r["sample"], "plant.mass", 1)
        a.close(f"monte carlo run {r['index']}: plant.mass = 200 + 300 u(3, sample, key)",
                r["values"]["plant.mass"], 200 + 300 * u, 0)
    a.eq("monte carlo common random numbers",
         [r["values"]["plant.mass"] for r in js["runs"][:5]],
         [r["values"]["plant.mass"] for r in js["runs"][5:]])
    v = sorted(sum(r["metrics"]["valve_switches"].values()) for r in js["runs"])
    g = re.search(r"over (\d+) runs: min (\S+), 5 % (\S+), median (\S+), 95 % (\S+), max (\S+)", txt)
    a.eq("monte carlo printed runs", int(g.group(1)), len(v))
    # docs/cli.md: interpolated linearly between the sorted values, at p (n - 1)
    def quantile(p):
        h = p * (len(v) - 1)
        lo = math.floor(h)
        hi = min(lo + 1, len(v) - 1)
        return v[lo] + (v[hi] - v[lo]) * (h - lo)
    for j, p in enumerate([0, 0.05, 0.5, 0.95, 1]):
        a.shown(f"monte carlo printed {p} quantile", g.group(2 + j), quantile(p), digits=4)
    wholeness(a, d, ["sweep.csv", "sweep.json", "sweep.svg", "sweep-switches.svg"])
    svg = open(os.path.join(d, "sweep.svg")).read().lower()
    a.count()
    if "switch" not in svg:
        a.finding("monte carlo sweep.svg: the metric named", "no 'switch' text", "valve_switches")
    # a force scenario, a --metric of its own column, and a key that is not numeric
    d = a.out("sweep-force")
    txt = a.dh_run(["sweep", "paper-force-1200mpa", "--vary", "plant.flow_law=\"exact\",\"fast\"",
                    "--set", sets[0], "--metric", "max_force_error_n", "--out", d])
    js, rows = check_sweep_rows(a, d, "paper-force-1200mpa", sets, "force")
    printed = [ln.split() for ln in txt.splitlines()[2:] if ln.strip()]
    for p, r in zip(printed, js["runs"]):
        a.shown(f"force run {r['index']} printed max_force_error_n (N)", p[-1],
                r["metrics"]["max_force_error_n"])
    wholeness(a, d, ["sweep.csv", "sweep.json"])
    # a valve fault under each handling mode: each run's fault outcome, as dh simulate's
    fault = "pa:3:stuck_closed@0.55"
    d = a.out("sweep-faults")
    a.dh_run(["-q", "sweep", "paper-250kg", "--fault", fault,
              "--vary", "fault_handling.mode=\"none\",\"known\",\"identify\"",
              "--set", sets[0], "--out", d])
    js, _ = check_sweep_rows(a, d, "paper-250kg", sets, "faults", faults=[fault])
    modes = [r["values"]["fault_handling.mode"] for r in js["runs"]]
    a.eq("faults sweep: one run per mode", modes, ["none", "known", "identify"])
    for r in js["runs"]:
        for k in ("fault_effective_at_s", "identified_at_s", "identification_delay_s"):
            a.eq(f"faults run {r['index']}: {k} present", k in r["faults"]["faults"][0], True)
    # shards and merge
    a.section = "merge"
    shards = []
    for k in (1, 2, 3):
        sd = a.out(f"shard-{k}")
        a.dh_run(["-q"] + mcargs + ["--metric", "valve_switches", "--shard", f"{k}/3", "--out", sd])
        shards.append(sd)
    md = a.out("merged")
    a.dh_run(["-q", "merge"] + shards + ["--out", md])
    mj = load_json(os.path.join(md, "sweep.json"))
    js, rows = mc_js, mc_rows
    a.tree("merged sweep.json", mj, js, skip=("wall_s", "jobs"))
    sj = [load_json(os.path.join(s, "sweep.json")) for s in shards]
    a.close("merged wall_s = sum over shards", mj["wall_s"], sum(x["wall_s"] for x in sj), 1e-12)
    a.eq("merged jobs = sum over shards", mj["jobs"], sum(x["jobs"] for x in sj))
    mh, mr = read_csv(os.path.join(md, "sweep.csv"))
    w = mh.index("wall_s")
    a.eq("merged sweep.csv rows (wall_s aside)", [r[:w] + r[w + 1:] for r in mr],
         [r[:w] + r[w + 1:] for r in rows])
    for s in sj:
        a.eq("shard slice", [r["index"] for r in s["runs"]],
             list(range(s["shard"]["index"] - 1, s["total_runs"], 3)))
    wholeness(a, md, ["sweep.csv", "sweep.json", "sweep.svg", "sweep-switches.svg"])


def effective_from_trace(d, r, at):
    """faults.md: the first command at or after the onset that asks a stuck-closed or
    degraded valve to be open, a stuck-open one to be closed; the onset itself if the
    command in force then does; None if never (the trace has every sensor sample)."""
    hdr, rows = read_csv(os.path.join(d, "trace.csv"))
    c, bit = hdr.index("code_" + r["path"]), 1 << r["valve"]
    want_open = r["kind"] in ("stuck_closed", "degraded")
    in_force = None
    for row in rows:
        t, asks = float(row[0]), (int(row[c]) & bit != 0) == want_open
        if t < at:
            in_force = asks
            continue
        if t > at and in_force:
            return at
        if asks:
            return t
        in_force = None
    return at if in_force else None


def check_fault_summary(a, label, s):
    """summary.json `faults` of one faulted run against its own numbers (faults.md)."""
    f = s["faults"]
    sf = f["faults"][0]
    if sf["identified_at_s"] is not None and sf["fault_effective_at_s"] is not None:
        a.close(f"{label} identification_delay_s = identified - effective",
                sf["identification_delay_s"], sf["identified_at_s"] - sf["fault_effective_at_s"],
                1e-12)
    w = f["wear"]
    # per path: the most of any valve, the mean, and the worst path's most over its mean
    for p in PATHS:
        v = w["valve_switches"][p]
        a.eq(f"{label} wear.max_valve_switches.{p}", w["max_valve_switches"][p], max(v))
        a.close(f"{label} wear.mean_valve_switches.{p}", w["mean_valve_switches"][p],
                sum(v) / len(v), 1e-12)
    a.eq(f"{label} wear.valve_switches = metrics.valve_switches_per_valve", w["valve_switches"],
         s["metrics"]["valve_switches_per_valve"])
    worst = max(max(w["valve_switches"][p]) / (sum(w["valve_switches"][p])
                                               / len(w["valve_switches"][p]))
                for p in PATHS if sum(w["valve_switches"][p]) > 0)
    a.close(f"{label} wear.max_over_mean", w["max_over_mean"], worst, 1e-12)


def label_of(row):
    """A faults.json run's kind as `--kind` gave it: `degraded=0.3` with its factor."""
    factor = row.get("flow_factor", row.get("delay_factor"))
    return row["kind"] if factor is None else f"{row['kind']}={factor:g}"


def audit_faults(a):
    a.section = "faults"
    d = a.out("faults")
    scen, at = "binary-4x4-ncand", 0.55
    sets = ["run.duration=0.8"]
    # a kind with its factor (cli.md): the runs are the --fault runs with that factor
    kinds = ["stuck_closed", "stuck_open", "degraded=0.3"]
    txt = a.dh_run(["faults", scen, "--kind", ",".join(kinds),
                    "--handling", "none,known,identify", "--at", str(at), "--set", sets[0],
                    "--out", d])
    fj = load_json(os.path.join(d, "faults.json"))
    runs = fj["runs"]
    healthy = {}
    for r in runs:
        mode = r["handling"]
        s_sets = sets + [f'fault_handling.mode="{mode}"']
        if r["kind"] is None:
            s, _ = a.simulate(scen, s_sets)
            healthy[mode] = s
            label = f"healthy {mode}"
        else:
            f = f"{r['path']}:{r['valve']}:{label_of(r)}@{at}"
            s, sd = a.simulate(scen, s_sets, [f])
            label = f"{f} {mode}"
            sf = s["faults"]["faults"][0]
            a.eq(f"{label} fault_effective_at_s from the trace's commands",
                 sf["fault_effective_at_s"], effective_from_trace(sd, r, at))
            a.eq(f"{label} fault_effective_at_s", r["fault_effective_at_s"],
                 sf["fault_effective_at_s"])
            if mode == "identify":
                a.eq(f"{label} identification_delay_s", r["identification_delay_s"],
                     sf["identification_delay_s"])
                a.eq(f"{label} identified", r["identified"],
                     [{k: x[k] for k in ("path", "valve", "kind", "time_s", "consistent_with")}
                      for x in s["faults"]["identified"]])
        a.tree(f"{label} metrics", r["metrics"], s["metrics"])
        if r["kind"] is not None:
            check_fault_summary(a, label, s)
        h = healthy[mode]["metrics"]["max_position_error_m"]
        a.eq(f"{label} relative_max_error", r["relative_max_error"],
             s["metrics"]["max_position_error_m"] / h)
        a.eq(f"{label} error", r["error"], None)
    a.eq("kinds", fj["kinds"], kinds)
    a.eq("valves", fj["valves"], {p: 4 for p in PATHS})
    a.eq("runs", len(runs), 3 + 3 * 3 * 16)
    # the printed table: range and median of the relative errors per kind and mode
    for kind in kinds:
        for mode in ["none", "known", "identify"]:
            rel = sorted(r["relative_max_error"] for r in runs
                         if label_of(r) == kind and r["handling"] == mode)
            g = re.search(rf"{kind}, {mode}\s+error x healthy: (\S+) \.\.\. (\S+) \(median (\S+)\)",
                          txt)
            n = len(rel)
            med = rel[n // 2] if n % 2 else 0.5 * (rel[n // 2 - 1] + rel[n // 2])
            a.shown(f"{kind}/{mode} min", g.group(1), rel[0])
            a.shown(f"{kind}/{mode} max", g.group(2), rel[-1])
            a.shown(f"{kind}/{mode} median", g.group(3), med)
            if mode == "identify":
                g = re.search(rf"{kind}, identify.*identified (\d+) of the (\d+)", txt)
                sel = [r for r in runs if label_of(r) == kind and r["handling"] == mode]
                a.eq(f"{kind}/identify found", int(g.group(1)),
                     sum(r["identification_delay_s"] is not None for r in sel))
                a.eq(f"{kind}/identify effective", int(g.group(2)),
                     sum(r["fault_effective_at_s"] is not None for r in sel))
            # the heat map's labels
            svg = open(os.path.join(d, f"heatmap-{kind.replace('=', '-')}-{mode}.svg")).read()
            texts = [t for t in re.findall(r"<text[^>]*>([^<]*)</text>", svg)]
            for p in PATHS:
                i = texts.index(p.upper())
                for v in range(4):
                    cell = next(r for r in runs if label_of(r) == kind and r["handling"] == mode
                                and r["path"] == p and r["valve"] == v)
                    a.shown(f"heatmap-{kind}-{mode}.svg {p} valve {v}", texts[i + 1 + v],
                            cell["relative_max_error"])
    wholeness(a, d, ["faults.json"] + [f"heatmap-{k.replace('=', '-')}-{m}.svg" for k in
                                       kinds
                                       for m in ["none", "known", "identify"]])


def check_robust(a, d, rob):
    """robust.json against its own robust_steps.csv and robust_curves.csv (docs/robust.md)."""
    hdr, rows = read_csv(os.path.join(d, "robust_steps.csv"))
    c = {h: i for i, h in enumerate(hdr)}
    for loop in ("velocity", "position"):
        sel = [r for r in rows if r[c["loop"]] == loop]
        a.eq(f"robust_steps.csv {loop} rows = plant_count", len(sel), rob["plant_count"])
        ov = max(float(r[c["overshoot_percent"]]) for r in sel)
        a.eq(f"robust.json {loop}_loop.max_overshoot_percent = max of robust_steps.csv",
             rob[f"{loop}_loop"]["max_overshoot_percent"], ov)
        st = [num(r[c["settling_time_2pct_s"]]) for r in sel]
        a.eq(f"robust.json {loop}_loop.worst_settling_time_s = max of robust_steps.csv",
             rob[f"{loop}_loop"]["worst_settling_time_s"], None if None in st else max(st))
    hdr, rows = read_csv(os.path.join(d, "robust_curves.csv"))
    c = {h: i for i, h in enumerate(hdr)}
    col = lambda k: [float(r[c[k]]) for r in rows]
    env, bound = col("delta_envelope"), col("delta_bound")
    vic, pic, penv = (col("velocity_inverse_complementary"),
                      col("position_inverse_complementary"), col("delta_pos_envelope"))
    grid_max = max(e / b for e, b in zip(env, bound))
    m = rob["delta_envelope_over_bound_max"]
    a.count()
    # refined between grid frequencies: at least the grid's maximum
    if not grid_max * (1 - 1e-12) <= m <= grid_max * 1.02:
        a.finding("delta_envelope_over_bound_max against the curves' grid maximum", m, grid_max,
                  "refined maximum: at least the grid's, within 2 %")
    a.eq("delta_bound_check.max_ratio", rob["delta_bound_check"]["max_ratio"], m)
    a.eq("delta_bound_check.covers", rob["delta_bound_check"]["covers"], m < 1)
    for loop, ratio in (("velocity", [x / b for x, b in zip(vic, bound)]),
                        ("position", [x / e for x, e in zip(pic, penv)])):
        m = rob[f"{loop}_loop"]["criterion_margin"]
        grid_min = min(ratio)
        a.count()
        # refined by a golden-section search between grid frequencies: at most the grid's
        if not (m <= grid_min * (1 + 1e-12) and m >= grid_min * (1 - 0.02)):
            a.finding(f"{loop}_loop.criterion_margin against the curves' grid minimum", m,
                      grid_min, "refined minimum: at most the grid's, within 2 %")
        a.eq(f"{loop}_loop.criterion_holds", rob[f"{loop}_loop"]["criterion_holds"], m > 1)


def check_bode(a, sub, bj):
    """The -90 degree bandwidth lies where the phases of bode.json cross -90 degrees."""
    pts = [p for p in bj["points"] if p["phase_deg"] is not None]
    bw = bj["bandwidth_minus90_rad_per_s"]
    cross = next(((p, q) for p, q in zip(pts, pts[1:])
                  if p["phase_deg"] > -90 >= q["phase_deg"]), None)
    a.count()
    if cross is None:
        if bw is not None:
            a.finding(f"{sub} bandwidth without a -90 degree crossing on the grid", bw, None)
    elif not cross[0]["omega_rad_per_s"] <= bw <= cross[1]["omega_rad_per_s"]:
        a.finding(f"{sub} bandwidth outside its grid bracket", bw,
                  [cross[0]["omega_rad_per_s"], cross[1]["omega_rad_per_s"]])


def audit_reproduce(a):
    a.section = "reproduce"
    d = a.out("reproduce")
    # AUDIT_REPRODUCE=full audits a whole `dh reproduce` (about 10 s more on 2 cores)
    full = os.environ.get("AUDIT_REPRODUCE") == "full"
    a.dh_run(["-q", "reproduce", "--out", d] + ([] if full else ["--quick"]))
    rj = load_json(os.path.join(d, "results.json"))
    ex = rj["experiments"]
    t250 = load_json(os.path.join(d, "tracking-250kg", "summary.json"))
    t500 = load_json(os.path.join(d, "tracking-500kg", "summary.json"))
    b700 = load_json(os.path.join(d, "bode-700mpa", "bode.json"))
    b1200 = load_json(os.path.join(d, "bode-1200mpa", "bode.json"))
    rob = load_json(os.path.join(d, "robust", "robust.json"))
    for name, s in (("tracking_250kg", t250), ("tracking_500kg", t500)):
        a.tree(f"experiments.{name}.metrics", ex[name]["metrics"], s["metrics"])
    for name, s in (("bode_700mpa", b700), ("bode_1200mpa", b1200)):
        a.tree(f"experiments.{name}.points", ex[name]["points"], s["points"])
        a.eq(f"experiments.{name}.bandwidth", ex[name]["bandwidth_minus90_rad_per_s"],
             s["bandwidth_minus90_rad_per_s"])
    # the tracking runs against dh simulate of the same scenario (quick: 1.6 s)
    for scen, s in (("paper-250kg", t250), ("paper-500kg", t500)):
        again, _ = a.simulate(scen, [f"run.duration={s['run']['simulated_s']}"])
        a.tree(f"tracking {scen} vs dh simulate", s["metrics"], again["metrics"])
    want = {
        "Force control, B = 700 MPa (Fig. 9)|-90 deg bandwidth": (b700["bandwidth_minus90_rad_per_s"], "rad/s"),
        "Force control, B = 1200 MPa (Fig. 9)|-90 deg bandwidth": (b1200["bandwidth_minus90_rad_per_s"], "rad/s"),
        "Multiplicative error (Fig. 3)|max |Delta| / Delta_M over w": (rob["delta_envelope_over_bound_max"], ""),
        "Velocity loop robustness (Fig. 4)|eq 19 margin (holds if > 1)": (rob["velocity_loop"]["criterion_margin"], ""),
        "Velocity step responses (Fig. 5)|max overshoot": (rob["velocity_loop"]["max_overshoot_percent"], "%"),
        "Velocity step responses (Fig. 5)|worst settling time (2 % band)": (rob["velocity_loop"]["worst_settling_time_s"], "s"),
        "Position loop robustness (Fig. 7)|eq 17 margin (holds if > 1)": (rob["position_loop"]["criterion_margin"], ""),
        "Position step responses (Fig. 8)|max overshoot": (rob["position_loop"]["max_overshoot_percent"], "%"),
    }
    for kg, s in (("250", t250), ("500", t500)):
        m = s["metrics"]
        f = "10" if kg == "250" else "11"
        want[f"Position tracking, {kg} kg (Fig. {f})|max position error"] = (m["max_position_error_m"] * 1e3, "mm")
        want[f"Position tracking, {kg} kg (Fig. {f})|performance index"] = (m["performance_index_s"], "s")
        want[f"Position tracking, {kg} kg (Fig. {f})|peak velocity"] = (m["peak_velocity_m_per_s"] * 1e3, "mm/s")
    md = open(os.path.join(d, "report.md")).read()
    for r in rj["rows"]:
        k = f"{r['experiment']}|{r['quantity']}"
        a.count()
        if k not in want:
            a.finding("results.json row without a check here", k, None)
            continue
        val, unit = want[k]
        a.close(f"{k}: measured", r["measured"], val, 1e-12)
        a.eq(f"{k}: unit", r["unit"], unit)
        if r["paper"] is not None:
            a.close(f"{k}: deviation_percent", r["deviation_percent"],
                    (r["measured"] - r["paper"]) / r["paper"] * 100, 1e-9)
            dev = abs(r["deviation_percent"])
            a.eq(f"{k}: agreement", r["agreement"],
                 "agrees" if dev <= 10 else "close" if dev <= 25 else "differs",
                 "agrees: within 10 %; close: within 25 %; differs: further off")
        else:
            a.eq(f"{k}: deviation_percent", r["deviation_percent"], None)
            holds = {"Multiplicative error (Fig. 3)": r["measured"] < 1,
                     "Position loop robustness (Fig. 7)": r["measured"] > 1,
                     "Position step responses (Fig. 8)": r["measured"] > 0}[r["experiment"]]
            a.eq(f"{k}: agreement", r["agreement"], "holds" if holds else "does not hold")
        # the measured text shows the number, in the row's unit
        mt = r["measured_text"].split()[0]
        a.shown(f"{k}: measured_text", mt, r["measured"], digits=3)
        html = open(os.path.join(d, "report.html")).read()
        a.count()
        if f">{r['measured_text']}<" not in html:
            a.finding(f"{k}: report.html cell", "missing", r["measured_text"])
        row = f"| {r['experiment']} | {r['quantity'].replace('|', chr(92) + '|')} | {r['paper_text']} | {r['measured_text']} |"
        a.count()
        if row not in md:
            a.finding(f"{k}: report.md row", "missing or different", row)
    # the switching and energy table of report.md
    tab = md.split("## Switching and energy")[1].split("## Figures")[0]
    cells = {ln.split("|")[1].strip(): [c.strip() for c in ln.split("|")[2:4]]
             for ln in tab.splitlines() if ln.startswith("| ") and "---" not in ln}
    for i, s in enumerate((t250, t500)):
        m, e = s["metrics"], s["metrics"]["energy"]
        sw = m["valve_switches"]
        a.eq(f"switching table {i}: valve switches", cells["valve switches"][i],
             f"{sum(sw.values())} (PA {sw['pa']}, AT {sw['at']}, PB {sw['pb']}, BT {sw['bt']})")
        busiest = max(max(m["valve_switches_per_valve"][p]) for p in PATHS)
        a.eq(f"switching table {i}: busiest", int(cells["busiest valve"][i].split()[0]), busiest)
        a.shown(f"switching table {i}: frequency", cells["max valve switching frequency"][i].split()[0],
                m["max_valve_switching_frequency_hz"])
        a.shown(f"switching table {i}: supply", cells["supply energy"][i].split()[0],
                e["supply_j"], digits=4, unit_scale=1e-3)
        a.shown(f"switching table {i}: efficiency", cells["efficiency"][i].split()[0],
                e["efficiency"], unit_scale=100)
        a.shown(f"switching table {i}: stored", cells["stored energy change"][i].split()[0],
                e["stored_change_j"])
    check_robust(a, os.path.join(d, "robust"), rob)
    for sub, bj in (("bode-700mpa", b700), ("bode-1200mpa", b1200)):
        check_bode(a, sub, bj)
    wholeness(a, d, ["report.html", "report.md", "results.json", "bode.svg", "tracking-250kg",
                     "tracking-500kg", "bode-700mpa", "bode-1200mpa", "robust"])
    for sub in ("bode-700mpa", "bode-1200mpa"):
        a.eq(f"{sub}/bode.csv header", read_csv(os.path.join(d, sub, "bode.csv"))[0],
             ["omega_rad_per_s", "gain", "gain_db", "phase_deg", "saturated_fraction"])
        _, br = read_csv(os.path.join(d, sub, "bode.csv"))
        bj = load_json(os.path.join(d, sub, "bode.json"))
        for row, p in zip(br, bj["points"]):
            a.eq(f"{sub} csv omega", float(row[0]), p["omega_rad_per_s"])
            a.eq(f"{sub} csv gain", float(row[1]), p["gain"])
            a.close(f"{sub} csv gain_db", float(row[2]), 20 * math.log10(p["gain"]), 1e-12)
            a.eq(f"{sub} csv phase", num(row[3]), p["phase_deg"])
            a.eq(f"{sub} csv saturated_fraction", float(row[4]), p["saturated_fraction"])


def audit_bode(a):
    a.section = "bode"
    d = a.out("bode")
    txt = a.dh_run(["bode", "paper-force-700mpa", "--omega", "60:600:5", "--bisection-steps",
                    "3", "--out", d])
    bj = load_json(os.path.join(d, "bode.json"))
    check_bode(a, "bode", bj)
    hdr, rows = read_csv(os.path.join(d, "bode.csv"))
    a.eq("bode.csv header", hdr, ["omega_rad_per_s", "gain", "gain_db", "phase_deg",
                                  "saturated_fraction"])
    lines = [ln.split() for ln in txt.splitlines()[2:] if ln.strip()[:1].isdigit()]
    a.eq("printed rows", len(lines), len(bj["points"]))
    for row, ln, p in zip(rows, lines, bj["points"]):
        w = p["omega_rad_per_s"]
        a.eq(f"csv omega {w:.4g}", float(row[0]), w)
        a.eq(f"csv gain {w:.4g}", float(row[1]), p["gain"])
        a.close(f"csv gain_db {w:.4g}", float(row[2]), 20 * math.log10(p["gain"]), 1e-12)
        a.eq(f"csv phase {w:.4g}", num(row[3]), p["phase_deg"])
        a.eq(f"csv saturated_fraction {w:.4g}", float(row[4]), p["saturated_fraction"])
        a.shown(f"printed omega {w:.4g}", ln[0], w, digits=4)
        a.shown(f"printed gain dB {w:.4g}", ln[1], 20 * math.log10(p["gain"]), digits=2)
        a.shown(f"printed phase {w:.4g}", ln[2], p["phase_deg"], digits=3)
        a.shown(f"printed valve fully open % {w:.4g}", ln[3].rstrip("*"),
                p["saturated_fraction"], digits=1, unit_scale=100)
        a.eq(f"printed * above 5 % {w:.4g}", ln[-1].endswith("*") or ln[-1] == "*",
             p["saturated_fraction"] > 0.05)
    g = re.search(r"-90 deg bandwidth: (\S+) rad/s \((\S+) Hz\)", txt)
    bw = bj["bandwidth_minus90_rad_per_s"]
    a.shown("printed bandwidth", g.group(1), bw, digits=4)
    a.shown("printed bandwidth (Hz)", g.group(2), bw / (2 * math.pi))
    wholeness(a, d, ["bode.json", "bode.csv", "bode.svg"])


def audit_robust(a):
    a.section = "robust"
    d = a.out("robust")
    txt = a.dh_run(["robust", "--set", "mass_points=2", "--set", "tau_points=2",
                    "--set", "delay_points=2", "--out", d])
    rob = load_json(os.path.join(d, "robust.json"))
    check_robust(a, d, rob)
    a.eq("plant_count", rob["plant_count"], 16)
    t = {ln[:22].strip(): ln[22:].split() for ln in txt.splitlines()[1:]}
    for j, loop in enumerate(("velocity", "position")):
        lp = rob[f"{loop}_loop"]
        a.eq(f"{loop} printed holds", t["criterion holds"][j], "yes" if lp["criterion_holds"] else "no")
        a.shown(f"{loop} printed margin", t["criterion margin"][j], lp["criterion_margin"], digits=4)
        a.shown(f"{loop} printed at omega", t["at omega"][2 * j], lp["margin_omega_rad_per_s"],
                digits=4)
        a.shown(f"{loop} printed max overshoot", t["max overshoot"][2 * j],
                lp["max_overshoot_percent"])
        a.shown(f"{loop} printed worst settling", t["worst settling (2 %)"][2 * j],
                lp["worst_settling_time_s"])
    a.shown("printed max gain passing (velocity)", t["max gain passing"][0],
            rob["velocity_loop"]["max_gain_passing"], digits=5)
    a.shown("printed max gain passing (position)", t["max gain passing"][3],
            rob["position_loop"]["max_gain_passing"], digits=5)
    wholeness(a, d, ["robust.json", "robust_config.toml", "robust_curves.csv",
                     "robust_steps.csv", "robust_delta.svg", "robust_velocity.svg",
                     "robust_position.svg", "steps_velocity.svg", "steps_position.svg"])


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    a = Audit(os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2]))
    os.makedirs(a.work, exist_ok=True)
    only = os.environ.get("AUDIT_ONLY", "simulate,compare,sweep,faults,reproduce,bode,robust").split(",")
    for name in only:
        print(f"== {name}")
        globals()[f"audit_{name}"](a)
    print("numbers checked: " + ", ".join(f"{k} {v}" for k, v in a.checked.items()))
    print(f"findings: {len(a.findings)}")
    print("AUDIT " + json.dumps({"checked": a.checked, "findings": a.findings}))
    sys.exit(1 if a.findings else 0)


if __name__ == "__main__":
    main()
