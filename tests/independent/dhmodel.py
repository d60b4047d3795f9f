"""An independent re-implementation of dh's cylinder plant, written from dh's docs alone.

Sources followed (never dh's Rust sources):
  docs/model.md sections 1-3, 9, eq 6 of section 4, and readings R1-R19, R42-R43
  docs/plant.md (equations, valve dynamics, end stops, cavitation floor, integration and
                 its step partition, the "friction never adds energy" check, sensors)
  docs/scenarios.md (keys), docs/faults.md section 1 (fault kinds), docs/simulation.md
  docs/controllers.md (eq 4's estimators: Euler, Heun, RK4)

Pure Python 3.11+ (tomllib), standard library only. replay.py drives the plant open loop
with the opening codes that dh recorded in a trace.csv. README.md in this folder says more.
"""

import math
import sys

if sys.version_info < (3, 11):
    sys.exit(f"tests/independent needs Python 3.11 or later (tomllib); this is {sys.version}")

import tomllib  # noqa: E402

PATHS = ("pa", "at", "pb", "bt")
# plant.md, Integration: "Instants closer than 1e-12 s are one" (TIME_EPSILON).
TIME_EPSILON = 1e-12
# plant.md, "Friction never adds energy": speeds up to this are rounding noise.
SPEED_NOISE = 1e-12


# ---------------------------------------------------------------- pressure references (eq 6)
def pressure_references(F, pS, pT, AA, AB):
    """Eq 6: the chamber pressure references (A, B) for the force reference F. model.md
    sec. 4; R19 (the minus sign in pB_ref)."""
    return (F + (pS + pT) * AB) / (AA + AB), (-F + (pS + pT) * AA) / (AA + AB)


# ---------------------------------------------------------------- one-step prediction (eq 4)
def predict(est, f, p0, x, v, Ts):
    """Eq 4 and its variants (docs/controllers.md): the chamber pressure one controller
    sample Ts after p0, by the estimator `est` ("euler", "heun", else RK4) on
    dp/dt = f(p, x), the piston at x moving at v."""
    if est == "euler":
        return p0 + Ts * f(p0, x)
    if est == "heun":
        k1 = f(p0, x)
        pt = p0 + Ts * k1
        return p0 + Ts / 2 * (k1 + f(pt, x + Ts * v))
    k1 = f(p0, x)
    k2 = f(p0 + Ts / 2 * k1, x + Ts / 2 * v)
    k3 = f(p0 + Ts / 2 * k2, x + Ts / 2 * v)
    k4 = f(p0 + Ts * k3, x + Ts * v)
    return p0 + Ts / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


class ControllerModel:
    """The force controller's model of a chamber (docs/controllers.md): eq 1 with the
    controller's bulk modulus estimate Bh (`controller.bulk_modulus_estimate`), integrated
    by its estimator est (`controller.estimator.type`) over one controller sample Ts, for
    the cylinder of the plant pl (its areas, stroke and dead volumes)."""

    def __init__(self, sc, pl, Ts):
        ctl = sc["controller"]
        self.Bh = ctl["bulk_modulus_estimate"]
        self.est = ctl["estimator"]["type"]
        self.Ts = Ts
        self.pl = pl

    def predict(self, chamber, p0, x, v, qin, qout):
        """Eq 4: the pressure of chamber ("A" or "B") one sample after p0, the piston at x
        moving at v, on dp/dt = Bh / V(x) (qin(p) - qout(p) - dV/dx v), where qin(p) and
        qout(p) are the flows into the chamber from supply and out of it to tank at its
        pressure p; V_A = A_A x + V0A, V_B = A_B (xmax - x) + V0B."""
        Bh, pl = self.Bh, self.pl
        if chamber == "A":
            def f(p, xx):
                return Bh / (pl.AA * xx + pl.V0A) * (qin(p) - qout(p) - pl.AA * v)
        else:
            def f(p, xx):
                return Bh / (pl.AB * (pl.xmax - xx) + pl.V0B) * (qin(p) - qout(p) + pl.AB * v)
        return predict(self.est, f, p0, x, v, self.Ts)


# ---------------------------------------------------------------- flow law (eq 2)
def unit_flow(px, py, x, b):
    """Eq 2 for K = 1: flow from port X to port Y. model.md sec. 2; R9 (p < 0 -> 0)."""
    if px < 0.0:
        px = 0.0
    if py < 0.0:
        py = 0.0
    if py <= px:
        if py <= b * px:
            dp = (1.0 - b) * px
        else:
            dp = px - py
        return powx(dp, x)
    else:
        if px <= b * py:
            dp = (1.0 - b) * py
        else:
            dp = py - px
        return -powx(dp, x)


def powx(dp, x):
    # model.md: "the exponents 0.5 and 1 take the exact law's square root and identity"
    # (stated for the fast law; for the exact law the libm pow is said to be used).
    if x == 1.0:
        return dp
    if x == 0.5:
        return math.sqrt(dp)
    return dp ** x if dp > 0.0 else 0.0


# ---------------------------------------------------------------- valves
class ValveSpec:
    def __init__(self, d, scale=1.0, size=None):
        if "flow_coefficient" in d:
            k = d["flow_coefficient"]
        else:
            # R8: K = (1.3 l/min) / (3.5 MPa)^0.53
            q = d["nominal_flow_l_per_min"] / 60000.0
            dp = d["nominal_pressure_drop_mpa"] * 1e6
            k = q / dp ** d["exponent"]
        self.k = k * scale
        self.x = d["exponent"]
        self.b = d["choke_ratio"]
        self.delay = d["delay"]
        self.ramp = d["ramp"]
        self.size = size


def dfcu_valves(vd):
    t = vd["type"]
    if t == "equal_size":
        return [ValveSpec(vd["unit"]) for _ in range(vd["count"])]
    if t == "binary":
        return [ValveSpec(vd["unit"], scale=float(2 ** i)) for i in range(vd["bits"])]
    if t == "custom":
        return [ValveSpec(e) for e in vd["valves"]]
    raise ValueError("valve type " + t)


class Valve:
    """One on/off valve: delay then linear ramp (plant.md 'Valve dynamics', R10, R11)."""

    def __init__(self, spec):
        self.spec = spec
        self.k = spec.k           # present coefficient (degraded scales it)
        self.delay = spec.delay
        self.ramp = spec.ramp
        self.s0 = 0.0             # opening at t_ref
        self.t_ref = 0.0
        self.d = 0                # direction of motion (-1, 0, +1)
        self.t_end = 0.0
        self.target = 0           # where it is going (or is)
        self.queued_target = 0    # target after every queued event
        self.events = []          # [(t_issue, target)] effective at t_issue + delay
        self.fault = None         # (kind, factor)

    def opening(self, t):
        if self.d == 0:
            return self.s0
        if t >= self.t_end:
            return float(self.target)
        s = self.s0 + self.d * (t - self.t_ref) / self.ramp
        return min(1.0, max(0.0, s))

    def slope(self):
        return 0.0 if self.d == 0 else self.d / self.ramp

    def event_time(self, ev):
        # faults.md: a slow valve waits its new delay before each motion it has not
        # started yet, so a queued command takes the present delay
        return ev[0] + self.delay

    def command(self, t, bit):
        if self.fault is not None and self.fault[0] in ("stuck_closed", "stuck_open"):
            return
        if bit != self.queued_target:
            self.events.append((t, bit))
            self.queued_target = bit

    def start_motion(self, t, target):
        s = self.opening(t)
        self.target = target
        if self.ramp == 0.0:
            self.s0 = float(target)
            self.d = 0
            self.t_ref = t
            return
        if s == float(target):
            self.s0 = s
            self.d = 0
            self.t_ref = t
            return
        self.s0 = s
        self.t_ref = t
        self.d = 1 if target > s else -1
        self.t_end = t + self.ramp * abs(target - s)

    def process(self, t):
        """Apply every motion end and queued event at or before t."""
        if self.d != 0 and self.t_end <= t + TIME_EPSILON:
            self.s0 = float(self.target)
            self.d = 0
            self.t_ref = self.t_end
        while self.events and self.event_time(self.events[0]) <= t + TIME_EPSILON:
            ev = self.events.pop(0)
            # due within TIME_EPSILON of t: applied now, its motion timed from its due time
            te = self.event_time(ev)
            if ev[1] != self.target or self.d != 0:
                self.start_motion(te, ev[1])
            if self.d != 0 and self.t_end <= t + TIME_EPSILON:
                self.s0 = float(self.target)
                self.d = 0
                self.t_ref = self.t_end

    def next_break(self, t):
        nb = math.inf
        if self.d != 0 and self.t_end > t + TIME_EPSILON:
            nb = self.t_end
        if self.events:
            te = self.event_time(self.events[0])
            if te > t + TIME_EPSILON:
                nb = min(nb, te)
        return nb

    def apply_fault(self, t, kind, factor):
        """docs/faults.md section 1."""
        self.process(t)
        self.fault = (kind, factor)
        if kind == "stuck_closed" or kind == "stuck_open":
            tgt = 0 if kind == "stuck_closed" else 1
            self.events = []
            self.queued_target = tgt
            if self.target != tgt or self.d != 0:
                self.start_motion(t, tgt)
        elif kind == "degraded":
            self.k = self.spec.k * factor
        elif kind == "slow":
            self.delay = self.spec.delay * factor


# ---------------------------------------------------------------- friction and load
def make_friction(fd):
    t = fd["type"]
    if t == "paper":
        fc, fs, g, dec, cv = (fd["coulomb_force"], fd["stribeck_force"], fd["smoothing_gain"],
                              fd["stribeck_decay"], fd["viscous_coefficient"])
        return lambda v: math.tanh(g * v) * (fc + fs * math.exp(-dec * v * v)) + cv * v
    if t == "viscous":
        c = fd["coefficient"]
        return lambda v: c * v
    if t == "none":
        return lambda v: 0.0
    raise ValueError(t)


def make_load(ld):
    t = ld["type"]
    if t == "constant":
        f = ld["force"]
        return lambda tt, x, v: f
    if t == "spring":
        k, x0 = ld["stiffness"], ld["rest_position"]
        return lambda tt, x, v: k * (x - x0)
    raise ValueError(t)


# ---------------------------------------------------------------- the plant
class Plant:
    def __init__(self, sc):
        cy = sc["cylinder"]
        dp, dr = cy["piston_diameter"], cy["rod_diameter"]
        self.AA = math.pi * dp * dp / 4.0
        self.AB = math.pi * (dp * dp - dr * dr) / 4.0
        self.xmax = cy["stroke"]
        self.V0A, self.V0B = cy["dead_volume_a"], cy["dead_volume_b"]
        pl = sc["plant"]
        self.m = pl["mass"]
        self.B = pl["bulk_modulus"]
        self.pS = pl["supply_pressure"]
        self.pT = pl["tank_pressure"]
        self.h = pl["integration_step"]
        self.res = pl["encoder_resolution"]
        self.pfloor = pl["cavitation_pressure"]
        self.blocked = pl.get("blocked", False)
        self.fric = make_friction(pl["friction"])
        self.load = make_load(pl["load"])
        self.valves = {p: [Valve(s) for s in dfcu_valves(sc["valve"][p])] for p in PATHS}
        self.t = 0.0
        self.y = None  # [x, v, pA, pB], set by the caller (replay.py: dh's first row)
        self.energy = dict(supply=0.0, returned=0.0, pa=0.0, at=0.0, pb=0.0, bt=0.0,
                           mech=0.0, mech_out=0.0, stored=0.0, floor=0.0, friction=0.0,
                           load=0.0)
        self.friction_sticks = 0
        self.nsteps = 0
        # Constants of the friction check (plant.md, Integration, "Friction never adds
        # energy" and the stiffness estimate of the point before it).
        self.span = self.pS - self.pfloor
        self.a_span = self.span * max(self.AA, self.AB) / self.m
        # R: the fastest pressure rate B G / V at the two ends of the stroke, so each chamber
        # at its dead volume; G the secant flow gain of the chamber's two DFCUs, every valve
        # open: their eq 2 flows (choking included) from supply to tank pressure, over pS - pT.
        st = self.pS - self.pT

        def gain(paths):
            g = 0.0
            for p in paths:
                for v in self.valves[p]:
                    g += v.spec.k * unit_flow(self.pS, self.pT, v.spec.x, v.spec.b)
            return g / st

        self.rate = max(self.B * gain(("pa", "at")) / self.V0A,
                        self.B * gain(("pb", "bt")) / self.V0B)
        # w2: the largest squared natural frequency over the stroke (both ends), load
        # stiffness included (the load's secant stiffness over the stroke).
        k_load = abs(self.load(0.0, self.xmax, 0.0) - self.load(0.0, 0.0, 0.0)) / self.xmax

        def w2_at(x):
            va = self.AA * x + self.V0A
            vb = self.AB * (self.xmax - x) + self.V0B
            return self.B / self.m * (self.AA ** 2 / va + self.AB ** 2 / vb) + k_load / self.m

        self.w2 = max(w2_at(0.0), w2_at(self.xmax))

    # ---- valves
    def command(self, t, codes):
        for p in PATHS:
            c = codes[p]
            for i, v in enumerate(self.valves[p]):
                v.command(t, (c >> i) & 1)

    def openings(self, t):
        out = {}
        for p in PATHS:
            num = sum(v.opening(t) * v.k for v in self.valves[p])
            den = sum(v.spec.k for v in self.valves[p])
            out[p] = num / den
        return out

    def segment_lines(self, t):
        """Per path: list of (x, b, base, slope) per flow class; C(t') = base + slope (t'-t)."""
        lines = {}
        for p in PATHS:
            cls = {}
            for v in self.valves[p]:
                key = (v.spec.x, v.spec.b)
                base, slope = cls.get(key, (0.0, 0.0))
                cls[key] = (base + v.opening(t) * v.k, slope + v.slope() * v.k)
            lines[p] = [(k[0], k[1], bs[0], bs[1]) for k, bs in cls.items()
                        if bs[0] != 0.0 or bs[1] != 0.0]
        return lines

    # ---- the right-hand side
    def rhs(self, t, y, lines, t0, energy=False):
        x, v, pA, pB = y
        fl = self.pfloor
        pAc = pA if pA > fl else fl
        pBc = pB if pB > fl else fl
        dt = t - t0
        pS, pT = self.pS, self.pT

        def q(path, px, py):
            tot = 0.0
            for (ex, b, base, slope) in lines[path]:
                c = base + slope * dt
                if c != 0.0:
                    tot += c * unit_flow(px, py, ex, b)
            return tot

        qpa = q("pa", pS, pAc)
        qat = q("at", pAc, pT)
        qpb = q("pb", pS, pBc)
        qbt = q("bt", pBc, pT)
        if self.blocked:
            ve = 0.0
        else:
            ve = v
            if (x <= 0.0 and v < 0.0) or (x >= self.xmax and v > 0.0):
                ve = 0.0  # plant.md: at a stop moving into it, treated as at rest
        fh = pAc * self.AA - pBc * self.AB
        fmu = self.fric(ve)
        fld = self.load(t, x, ve)
        if self.blocked:
            acc = 0.0
        else:
            acc = (fh - fmu - fld) / self.m
            if ve == 0.0:
                if x <= 0.0 and acc < 0.0:
                    acc = 0.0
                if x >= self.xmax and acc > 0.0:
                    acc = 0.0
        VA = self.AA * x + self.V0A
        VB = self.AB * (self.xmax - x) + self.V0B
        nA = qpa - qat - self.AA * ve
        nB = qpb - qbt + self.AB * ve
        dpA = self.B / VA * nA
        dpB = self.B / VB * nB
        flA = flB = 0.0
        if pA <= fl and dpA < 0.0:
            dpA = 0.0
            flA = pAc * nA
        if pB <= fl and dpB < 0.0:
            dpB = 0.0
            flB = pBc * nB
        d = (ve, acc, dpA, dpB)
        if not energy:
            return d
        mech = fh * ve
        e = (pS * (qpa + qpb), pT * (qat + qbt), qpa * (pS - pAc), qat * (pAc - pT),
             qpb * (pS - pBc), qbt * (pBc - pT), mech, max(mech, 0.0),
             VA * pAc * dpA / self.B + VB * pBc * dpB / self.B, flA + flB, fmu * ve, fld * ve)
        return d, e

    def slope_at(self, v):
        """|dF/dv| by a central difference of half-width 1e-7 max(|v|, 1e-3); 0 if not finite."""
        d = 1e-7 * max(abs(v), 1e-3)
        s = abs((self.fric(v + d) - self.fric(v - d)) / (2.0 * d))
        return s if math.isfinite(s) else 0.0

    def friction_stiff(self, hh, v0, v1):
        """plant.md: the slope (the largest of the central differences at v0 and at rest and
        the secant from v0 to v1, magnitudes) times h / m above 1."""
        slope = max(self.slope_at(v0), self.slope_at(0.0))
        if v1 != v0:
            sec = abs((self.fric(v1) - self.fric(v0)) / (v1 - v0))
            if math.isfinite(sec):
                slope = max(slope, sec)
        return slope * hh / self.m > 1.0

    def implausible(self, t, y, yn, hh):
        """plant.md 'Friction never adds energy': True if the step is to be taken again
        with the piston held. Raises for an unstable step with friction that is not stiff."""
        v0, v1 = y[1], yn[1]
        if not (math.isfinite(v1) and math.isfinite(yn[0])):
            # overflowed: sticks if stiff for a step from v0 to rest, else the finite-state
            # check stops the run
            return self.friction_stiff(hh, v0, 0.0)
        if abs(v1) <= SPEED_NOISE:
            return False
        same = (v0 > 0.0 and v1 > 0.0) or (v0 < 0.0 and v1 < 0.0)
        if same and abs(v1) <= abs(v0):
            return False
        a0 = self.nonfriction_acc(t, y)
        s = 1.0
        for p in (y[2], y[3]):
            s = max(s, abs(p - self.pfloor) / self.span, abs(self.pS - p) / self.span)
        change = 2.0 * hh * hh * (self.rate * self.a_span * s
                                  + self.w2 * (abs(v0) + hh * (abs(a0) + self.a_span)))
        if same:
            bound = abs(v0) + 2.0 * hh * abs(a0) + change
        else:
            a1 = self.nonfriction_acc(t + hh, yn)
            if (v1 > 0.0 and (a0 > 0.0 or a1 > 0.0)) or (v1 < 0.0 and (a0 < 0.0 or a1 < 0.0)):
                bound = 2.0 * hh * abs(a0) + change
            else:
                bound = change
        if abs(v1) <= bound:
            return False
        if self.friction_stiff(hh, v0, v1):
            return True
        raise RuntimeError(f"StateOutOfBounds: piston speed {abs(v1)} after one step at t={t}, "
                           f"bound {bound}")

    def nonfriction_acc(self, t, y):
        x, v, pA, pB = y
        pAc = max(pA, self.pfloor)
        pBc = max(pB, self.pfloor)
        return (pAc * self.AA - pBc * self.AB - self.load(t, x, v)) / self.m

    # ---- one RK4 step
    def rk4(self, t, y, hh, lines, t0, hold=False):
        def f(tt, yy):
            if hold:
                yy = (yy[0], 0.0, yy[2], yy[3])
            d, e = self.rhs(tt, yy, lines, t0, energy=True)
            if hold:
                d = (0.0, 0.0, d[2], d[3])
            return d, e

        k1, e1 = f(t, y)
        y2 = tuple(y[i] + 0.5 * hh * k1[i] for i in range(4))
        k2, e2 = f(t + 0.5 * hh, y2)
        y3 = tuple(y[i] + 0.5 * hh * k2[i] for i in range(4))
        k3, e3 = f(t + 0.5 * hh, y3)
        y4 = tuple(y[i] + hh * k3[i] for i in range(4))
        k4, e4 = f(t + hh, y4)
        yn = [y[i] + hh / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) for i in range(4)]
        en = [hh / 6.0 * (e1[j] + 2.0 * e2[j] + 2.0 * e3[j] + e4[j]) for j in range(12)]
        return yn, en

    def step(self, t, y, hh, lines, t0):
        yn, en = self.rk4(t, y, hh, lines, t0)
        if not self.blocked and self.implausible(t, y, yn, hh):
            self.friction_sticks += 1
            yn, en = self.rk4(t, (y[0], 0.0, y[2], y[3]), hh, lines, t0, hold=True)
            yn[1] = 0.0
        # end stops (R3)
        if yn[0] <= 0.0:
            yn[0] = 0.0
            if yn[1] < 0.0:
                yn[1] = 0.0
        elif yn[0] >= self.xmax:
            yn[0] = self.xmax
            if yn[1] > 0.0:
                yn[1] = 0.0
        if self.blocked:
            yn[1] = 0.0
        # cavitation floor (R4)
        for i in (2, 3):
            if yn[i] < self.pfloor:
                yn[i] = self.pfloor
        keys = ("supply", "returned", "pa", "at", "pb", "bt", "mech", "mech_out", "stored",
                "floor", "friction", "load")
        for j, kname in enumerate(keys):
            self.energy[kname] += en[j]
        self.nsteps += 1
        return yn

    def process_valves(self, t):
        for p in PATHS:
            for v in self.valves[p]:
                v.process(t)

    def next_break(self, t):
        nb = math.inf
        for p in PATHS:
            for v in self.valves[p]:
                nb = min(nb, v.next_break(t))
        return nb

    def advance(self, t1):
        t = self.t
        y = self.y
        self.process_valves(t)
        while t < t1:
            nb = self.next_break(t)
            # a break point within TIME_EPSILON of the end of the advance is not a cut
            te = nb if nb < t1 - TIME_EPSILON else t1
            L = te - t
            # n = max(1, ceil((len / integration_step) (1 - 1e-9)))
            n = max(1, math.ceil(L / self.h * (1.0 - 1e-9)))
            hh = L / n
            lines = self.segment_lines(t)
            t0 = t
            for i in range(n):
                ts = t0 + i * hh
                y = self.step(ts, y, hh, lines, t0)
            t = te
            self.process_valves(t)
        self.t = t1
        self.y = y

    def sense(self):
        x = self.y[0]
        if self.res > 0:
            return math.floor(x / self.res + 0.5) * self.res
        return x


def load_scenario(path):
    with open(path, "rb") as f:
        return tomllib.load(f)
