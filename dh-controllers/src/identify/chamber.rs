//! A chamber's flow-balance rows and their fits (greedy and L1): the per-chamber state of
//! [`FlowBalance`](super::FlowBalance).

use super::*;

/// One valve of a chamber's two DFCUs.
#[derive(Debug, Clone, Copy)]
pub(super) struct ValveRef {
    pub(super) path: Path,
    pub(super) index: usize,
    /// Signed coefficient: `+K` for the inlet (into the chamber), `-K` for the outlet.
    pub(super) k: f64,
    /// Index into the chamber's unit flows.
    pub(super) class: usize,
}

/// Running sums (with forgetting) of one deviation's regressor `x_j`: `sum x_0 x_j`,
/// `sum x_j^2`, `sum x_j z`.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Sums {
    pub(super) cross: f64,
    pub(super) square: f64,
    pub(super) rhs: f64,
}

/// A single-deviation model: one valve's deviation of one kind, how much it explains and
/// what it leaves. The greedy fit's best of a solve or of one valve; the L1 fit's
/// detected deviation.
#[derive(Debug, Clone, Copy)]
pub(super) struct Candidate {
    /// How much it lowers the residual (valve-rows^2).
    pub(super) gain: f64,
    /// Its residual.
    pub(super) residual: f64,
    pub(super) valve: usize,
    pub(super) kind: FaultKind,
    pub(super) deviation: f64,
}

/// What a chamber's solve proposes, for either fit: the deviation that explains the most,
/// and how well it is told from any other valve's.
#[derive(Debug, Clone, Copy)]
pub(super) struct Detection {
    /// The deviation that explains the most.
    pub(super) best: Candidate,
    /// How much less the best deviation of another valve would lower the residual instead.
    pub(super) margin: f64,
}

/// The kind of a deviation `deviation` of the closed side (`open = false`: a loss when
/// open, `delta`) or the open side (`epsilon`), if it is a fault's: stuck (from
/// [`STUCK_DEVIATION`]), degraded (closed side, from `band`).
pub(super) fn kind_of(open: bool, deviation: f64, band: f64) -> Option<FaultKind> {
    if open {
        (deviation >= STUCK_DEVIATION).then_some(FaultKind::StuckOpen)
    } else if deviation >= STUCK_DEVIATION {
        Some(FaultKind::StuckClosed)
    } else if deviation >= band {
        Some(FaultKind::Degraded)
    } else {
        None
    }
}

/// The fit of one chamber: its valves, the present row and the running sums.
#[derive(Debug, Clone)]
pub(super) struct ChamberFit {
    pub(super) model: ChamberModel,
    pub(super) valves: Vec<ValveRef>,
    /// The distinct (class, inlet?) pairs of the valves, with their unit flows at the last
    /// sample and now.
    pub(super) classes: Vec<(FlowClass, bool)>,
    pub(super) u_last: Vec<f64>,
    pub(super) u_now: Vec<f64>,
    /// What the fit believes of each valve (open and closed flow relative to nominal), and
    /// whether it is reported.
    pub(super) open_flow: Vec<f64>,
    pub(super) closed_flow: Vec<f64>,
    pub(super) reported: Vec<bool>,
    /// The valve and kind flagged at the last solves, and how many solves in a row.
    pub(super) flagged: Option<(usize, FaultKind)>,
    pub(super) streak: usize,
    /// The present row: per valve `Phi_on` and `Phi_off` (m^3, signed), the pressure term
    /// and the volume change (m^3).
    pub(super) phi_on: Vec<f64>,
    pub(super) phi_off: Vec<f64>,
    pub(super) z: f64,
    pub(super) dv: f64,
    /// Running sums: rows (weights), `sum x_0^2`, `sum x_0 z`, `sum z^2` over every row
    /// since the restart, and per change-point bank and valve those of its `a` (loss when
    /// open) and `b` (flow when closed) deviations over the rows since the bank started
    /// (`[bank * N + valve]`); which banks hold data.
    pub(super) weight: f64,
    pub(super) g00: f64,
    pub(super) h0: f64,
    pub(super) zz: f64,
    pub(super) a: Vec<Sums>,
    pub(super) b: Vec<Sums>,
    pub(super) live: Vec<bool>,
    /// The bank restarted next.
    pub(super) next_bank: usize,
    /// The healthy model's scale at the last solve.
    pub(super) scale: f64,
    /// Scale: one nominal valve over a row (m^3).
    pub(super) unit: f64,
    /// `fit = "l1"`: per change-point bank, the lasso's sums over the rows since the bank
    /// started and its solution (columns: the scale, then `a_i` of every valve, then
    /// `b_i`); empty under `greedy`.
    pub(super) lassos: Vec<Lasso>,
    /// `fit = "l1"`: the present row's regressors.
    pub(super) xrow: Vec<f64>,
    /// Greedy: the best model of each valve at the last solve.
    pub(super) valve_best: Vec<Option<Candidate>>,
    /// The valves (and kinds) that explain the data within `margin` of the detection's,
    /// the detection's first (room for every valve: pushing does not allocate).
    pub(super) suspects: Vec<(usize, FaultKind)>,
    /// Since when (s) detections have passed every test but the margin, solve after solve.
    pub(super) ambiguous_since: Option<f64>,
    /// `fit = "l1"`: the largest removal gain of any deviation the lasso selected at the
    /// last solve, before pruning, in residual variances.
    pub(super) peak: f64,
}

impl ChamberFit {
    pub(super) fn new(
        model: ChamberModel,
        dfcus: [(Path, &dh_core::DfcuTable); 2],
        unit: f64,
        banks: usize,
        fit: Fit,
    ) -> Self {
        let mut valves = Vec::new();
        let mut classes: Vec<(FlowClass, bool)> = Vec::new();
        for (side, (path, table)) in dfcus.iter().enumerate() {
            let inlet = side == 0;
            for (index, e) in table.elements.iter().enumerate() {
                let class = match classes.iter().position(|c| *c == (e.class, inlet)) {
                    Some(i) => i,
                    None => {
                        classes.push((e.class, inlet));
                        classes.len() - 1
                    }
                };
                valves.push(ValveRef {
                    path: *path,
                    index,
                    k: if inlet {
                        e.flow_coefficient
                    } else {
                        -e.flow_coefficient
                    },
                    class,
                });
            }
        }
        let n = valves.len();
        let banks = banks + 1;
        // Greedy: sums per bank and deviation; L1: a lasso per bank.
        let (sums, lassos) = match fit {
            Fit::Greedy => (n * banks, 0),
            Fit::L1 => (0, banks),
        };
        Self {
            model,
            valves,
            u_last: vec![0.0; classes.len()],
            u_now: vec![0.0; classes.len()],
            classes,
            open_flow: vec![1.0; n],
            closed_flow: vec![0.0; n],
            reported: vec![false; n],
            flagged: None,
            streak: 0,
            phi_on: vec![0.0; n],
            phi_off: vec![0.0; n],
            z: 0.0,
            dv: 0.0,
            weight: 0.0,
            g00: 0.0,
            h0: 0.0,
            zz: 0.0,
            a: vec![Sums::default(); sums],
            b: vec![Sums::default(); sums],
            live: vec![false; banks],
            next_bank: 0,
            scale: 1.0,
            unit,
            lassos: vec![Lasso::new(1 + 2 * n); lassos],
            xrow: vec![0.0; 1 + 2 * n],
            valve_best: vec![None; n],
            suspects: Vec::with_capacity(2 * n),
            peak: 0.0,
            ambiguous_since: None,
        }
    }

    /// The unit flows of every class at the chamber pressure `p`.
    pub(super) fn unit_flows(&mut self, m: &Measurements, p: f64) {
        for (u, (class, inlet)) in self.u_now.iter_mut().zip(&self.classes) {
            *u = if *inlet {
                class.unit_flow(m.supply_pressure, p)
            } else {
                class.unit_flow(p, m.tank_pressure)
            };
        }
    }

    /// Adds the piece `[t0, t1]` of the sensor interval `[ta, ta + h]` to the row, with
    /// the modelled openings at `t0` and `t1`.
    pub(super) fn add_piece(
        &mut self,
        dynamics: &ValveDynamics,
        ta: f64,
        h: f64,
        t0: f64,
        t1: f64,
    ) {
        let d = t1 - t0;
        if d <= 0.0 {
            return;
        }
        let (f0, f1) = ((t0 - ta) / h, (t1 - ta) / h);
        for (i, v) in self.valves.iter().enumerate() {
            let (ul, un) = (self.u_last[v.class], self.u_now[v.class]);
            let (u0, u1) = (ul + (un - ul) * f0, ul + (un - ul) * f1);
            let o0 = dynamics.valve_opening(v.path, v.index, t0).unwrap_or(0.0);
            let o1 = dynamics.valve_opening(v.path, v.index, t1).unwrap_or(0.0);
            // Both linear on the piece: the product is quadratic, integrated exactly.
            let on = d / 6.0 * (o0 * (2.0 * u0 + u1) + o1 * (u0 + 2.0 * u1));
            let full = d * 0.5 * (u0 + u1);
            self.phi_on[i] += v.k * on;
            self.phi_off[i] += v.k * (full - on);
        }
    }

    /// Ends the row: adds it to the running sums with forgetting `forget`.
    pub(super) fn end_row(&mut self, forget: f64) {
        let n = self.valves.len();
        let scale = 1.0 / self.unit;
        let mut nominal = 0.0;
        for i in 0..n {
            nominal += self.open_flow[i] * self.phi_on[i] + self.closed_flow[i] * self.phi_off[i];
        }
        let x0 = (nominal - self.dv) * scale;
        let z = self.z * scale;
        self.weight = forget * self.weight + 1.0;
        self.g00 = forget * self.g00 + x0 * x0;
        self.h0 = forget * self.h0 + x0 * z;
        self.zz = forget * self.zz + z * z;
        if !self.lassos.is_empty() {
            self.xrow[0] = x0;
            for i in 0..n {
                let free = !self.reported[i];
                self.xrow[1 + i] = if free { -self.phi_on[i] * scale } else { 0.0 };
                self.xrow[1 + n + i] = if free { self.phi_off[i] * scale } else { 0.0 };
            }
            for (l, &live) in self.lassos.iter_mut().zip(&self.live) {
                if live {
                    l.add_row(&self.xrow, forget, z);
                }
            }
        }
        for (bank, &live) in self.live.iter().enumerate() {
            if !live || self.a.is_empty() {
                continue;
            }
            for i in 0..n {
                let free = !self.reported[i];
                let xa = if free { -self.phi_on[i] * scale } else { 0.0 };
                let xb = if free { self.phi_off[i] * scale } else { 0.0 };
                let k = bank * n + i;
                for (s, x) in [(&mut self.a[k], xa), (&mut self.b[k], xb)] {
                    s.cross = forget * s.cross + x0 * x;
                    s.square = forget * s.square + x * x;
                    s.rhs = forget * s.rhs + x * z;
                }
            }
        }
        self.phi_on.fill(0.0);
        self.phi_off.fill(0.0);
        self.z = 0.0;
        self.dv = 0.0;
    }

    /// Starts a change-point bank afresh: deviations starting from now. Bank 0 starts
    /// with the fit and is never restarted (a deviation older than every other bank); the
    /// others are restarted in turn, the oldest first.
    pub(super) fn start_bank(&mut self) {
        let n = self.valves.len();
        let k = self.next_bank;
        if let Some(l) = self.lassos.get_mut(k) {
            l.clear();
        } else {
            self.a[k * n..(k + 1) * n].fill(Sums::default());
            self.b[k * n..(k + 1) * n].fill(Sums::default());
        }
        self.live[k] = true;
        let banks = self.live.len();
        self.next_bank = if banks == 1 { 0 } else { 1 + k % (banks - 1) };
    }

    /// The best and second-best (another valve) single-deviation models, and the healthy
    /// model's residual.
    pub(super) fn candidates(&mut self, cfg: &FlowBalanceConfig) -> (Option<Candidate>, f64, f64) {
        if self.g00 <= 0.0 {
            return (None, 0.0, self.zz);
        }
        self.scale = self.h0 / self.g00;
        let healthy = (self.zz - self.h0 * self.h0 / self.g00).max(0.0);
        let mut best: Option<Candidate> = None;
        let mut second = 0.0f64;
        let n = self.valves.len();
        self.valve_best.fill(None);
        for i in 0..n {
            if self.reported[i] {
                continue;
            }
            let mut valve_best: Option<Candidate> = None;
            let banks = self.live.iter().enumerate().filter(|(_, l)| **l);
            for (sums, open) in
                banks.flat_map(|(k, _)| [(self.a[k * n + i], false), (self.b[k * n + i], true)])
            {
                if sums.square < cfg.min_information {
                    continue;
                }
                // Least squares of z on (x_0, x_j): scale s and deviation c >= 0.
                let det = self.g00 * sums.square - sums.cross * sums.cross;
                if det <= 1e-9 * self.g00 * sums.square {
                    continue;
                }
                let s = (sums.square * self.h0 - sums.cross * sums.rhs) / det;
                let c = (self.g00 * sums.rhs - sums.cross * self.h0) / det;
                if s <= 0.0 || c <= 0.0 {
                    continue;
                }
                let residual = (self.zz - (s * self.h0 + c * sums.rhs)).max(0.0);
                let gain = healthy - residual;
                let deviation = c / s;
                let kind = if open {
                    FaultKind::StuckOpen
                } else if deviation >= STUCK_DEVIATION {
                    FaultKind::StuckClosed
                } else {
                    FaultKind::Degraded
                };
                if valve_best.map_or(true, |b| gain > b.gain) {
                    valve_best = Some(Candidate {
                        gain,
                        residual,
                        valve: i,
                        kind,
                        deviation,
                    });
                }
            }
            self.valve_best[i] = valve_best;
            let Some(v) = valve_best else { continue };
            match best {
                Some(b) if v.gain <= b.gain => second = second.max(v.gain),
                _ => {
                    if let Some(b) = best {
                        second = second.max(b.gain);
                    }
                    best = Some(v);
                }
            }
        }
        (best, second, healthy)
    }

    /// The greedy fit's detection: the best single deviation, its margin over the best of
    /// another valve; the suspects are the valves whose best deviation, of a fault's kind,
    /// comes within `margin` residual variances of it.
    pub(super) fn greedy_detection(&mut self, cfg: &FlowBalanceConfig) -> Option<(Detection, f64)> {
        let (best, second, _) = self.candidates(cfg);
        let best = best?;
        let variance = (best.residual / self.weight.max(1.0)).max(cfg.noise_floor.powi(2));
        self.suspects.clear();
        self.suspects.push((best.valve, best.kind));
        for v in self.valve_best.iter().flatten() {
            let open = v.kind == FaultKind::StuckOpen;
            if v.valve != best.valve
                && best.gain - v.gain < cfg.margin * variance
                && kind_of(open, v.deviation, cfg.band).is_some()
            {
                self.suspects.push((v.valve, v.kind));
            }
        }
        let d = Detection {
            best,
            margin: best.gain - second,
        };
        Some((d, variance))
    }

    /// The L1 fit's detection. The lasso (penalty in residual variances, the variance
    /// re-estimated from the refit on the lasso's support, at most eight rounds) selects
    /// the deviations; the refit on its support (unshrunk) gives their values; the
    /// detection is the deviation whose removal raises the refit's residual most, its
    /// margin how much less the best deviation of another valve in its place would
    /// explain, and the suspects the other valves within `margin` residual variances.
    /// Returns the detection with the variance, and the passes of coordinate descent.
    pub(super) fn l1_detection(
        &mut self,
        cfg: &FlowBalanceConfig,
    ) -> (Option<(Detection, f64)>, usize) {
        let n = self.valves.len();
        let floor = cfg.noise_floor.powi(2);
        let (g00, h0, zz, weight) = (self.g00, self.h0, self.zz, self.weight);
        if g00 <= 0.0 || self.lassos.is_empty() {
            return (None, 0);
        }
        let mut passes = 0;
        self.peak = 0.0;
        // Per live bank: the lasso, its refit, the deviation whose removal costs the most;
        // the bank where that costs the most wins: (bank, column, gain, deviation, refit,
        // variance).
        let mut best: Option<(usize, usize, f64, f64, Refit, f64)> = None;
        let mut scale = h0 / g00;
        for (k, l) in self.lassos.iter_mut().enumerate() {
            if !self.live[k] {
                continue;
            }
            l.set_scale_sums(g00, h0);
            for i in 0..n {
                let free = !self.reported[i];
                l.free[1 + i] = free;
                l.free[1 + n + i] = free;
            }
            // The variance: the last solve's to start with (the floor at first), then the
            // refit's.
            let mut variance = floor;
            let mut fit: Refit = l.refit(Columns::scale_only(), zz);
            for _ in 0..8 {
                passes += l.descend(cfg.penalty, variance);
                fit = l.refit(l.support(), zz);
                let next = (fit.residual / weight.max(1.0)).max(floor);
                let settled = (next / variance - 1.0).abs() < 0.1;
                variance = next;
                if settled {
                    break;
                }
            }
            // Backward pruning: a deviation whose removal costs less than the penalty
            // leaves (one fault's deviation spread over columns the data do not yet tell
            // apart gathers on one of them).
            let mut first = true;
            loop {
                let mut weakest: Option<(usize, f64)> = None;
                for &j in &fit.columns.as_slice()[1..] {
                    let gain = l.refit(fit.columns.without(j), zz).residual - fit.residual;
                    if first {
                        self.peak = self.peak.max(gain / variance);
                    }
                    if weakest.map_or(true, |(_, g)| gain < g) {
                        weakest = Some((j, gain));
                    }
                }
                first = false;
                match weakest {
                    Some((j, gain)) if gain < cfg.penalty * variance => {
                        fit = l.refit(fit.columns.without(j), zz);
                    }
                    _ => break,
                }
            }
            variance = (fit.residual / weight.max(1.0)).max(floor);
            let s = fit.coef_of(0);
            if k == 0 {
                scale = s;
            }
            if s <= 0.0 {
                continue;
            }
            for &j in &fit.columns.as_slice()[1..] {
                let c = fit.coef_of(j);
                if c <= 0.0 || l.diagonal(j) < cfg.min_information {
                    continue;
                }
                let without = l.refit(fit.columns.without(j), zz);
                let gain = without.residual - fit.residual;
                if best.map_or(true, |b| gain / variance > b.2 / b.5) {
                    best = Some((k, j, gain, c / s, fit, variance));
                }
            }
        }
        self.scale = scale;
        let Some((k, j, gain, deviation, fit, variance)) = best else {
            return (None, passes);
        };
        let l = &self.lassos[k];
        let valve_of = |col: usize| (col - 1) % n;
        let open_of = |col: usize| col > n;
        // Not a fault's deviation yet: the tests refuse it, but it is the candidate.
        let kind = kind_of(open_of(j), deviation, cfg.band).unwrap_or(if open_of(j) {
            FaultKind::StuckOpen
        } else {
            FaultKind::Degraded
        });
        // Another valve's deviation in its place.
        let rest = fit.columns.without(j);
        let mut margin = f64::INFINITY;
        self.suspects.clear();
        self.suspects.push((valve_of(j), kind));
        for k in 1..l.columns() {
            if valve_of(k) == valve_of(j) || !l.free[k] || l.diagonal(k) < cfg.min_information {
                continue;
            }
            let mut alt = rest;
            alt.push(k);
            let r = l.refit(alt, zz);
            let worse = r.residual - fit.residual;
            margin = margin.min(worse);
            if worse < cfg.margin * variance {
                let ck = r.coef_of(k) / r.coef_of(0).max(f64::MIN_POSITIVE);
                if let Some(kk) = kind_of(open_of(k), ck, cfg.band) {
                    if !self.suspects.iter().any(|(v, _)| *v == valve_of(k)) {
                        self.suspects.push((valve_of(k), kk));
                    }
                }
            }
        }
        let d = Detection {
            best: Candidate {
                gain,
                residual: fit.residual,
                valve: valve_of(j),
                kind,
                deviation,
            },
            margin,
        };
        (Some((d, variance)), passes)
    }

    /// Restarts the sums (after a valve is reported).
    pub(super) fn restart(&mut self) {
        for l in &mut self.lassos {
            l.clear();
        }
        self.weight = 0.0;
        self.g00 = 0.0;
        self.h0 = 0.0;
        self.zz = 0.0;
        self.a.fill(Sums::default());
        self.b.fill(Sums::default());
        self.live.fill(false);
        self.next_bank = 0;
        self.flagged = None;
        self.streak = 0;
    }
}
