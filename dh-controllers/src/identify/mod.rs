//! Online fault identification of the valves from the chamber flow balances:
//! [`FlowBalanceConfig`] (`flow_balance`) builds [`FlowBalance`], the identifier of
//! `fault_handling.mode = "identify"`.
//!
//! ## The model
//!
//! Over an interval, eq 1 integrated for one chamber reads
//!
//! ```text
//! sum V(x) dp / B_hat  =  s ( sum_i integral Q_i dt  -  dV )          s = B / B_hat
//! ```
//!
//! where the left side comes from the measured pressures and positions (`V(x)` the
//! chamber volume at the measured position, `B_hat` the assumed bulk modulus), `dV` is the
//! chamber's volume change `A dx` from the measured positions, and `Q_i` the flow of each
//! valve of the chamber's two DFCUs (inlet positive, outlet negative). The oil's true bulk
//! modulus is unknown (the paper's 700-1200 MPa against `B_hat` = 1500 MPa), so the ratio
//! `s` scales the chamber's whole balance, the piston term included, by 0.47-0.8, worth
//! several valves: it is estimated per chamber, and a common scale error is never taken
//! for a fault.
//!
//! Each valve's flow is modelled from the commanded openings with the valves' nominal
//! delay and ramp (dh-valves' [`ValveDynamics`], the plant's own valve model, fed the
//! commands as issued) and the eq-2 flow law at the measured pressures: over each sensor
//! interval, `Phi_on,i = K_i integral s_i(t) u(t) dt` while valve `i` is modelled open and
//! `Phi_off,i = K_i integral (1 - s_i(t)) u(t) dt` while it is modelled closed (the opening
//! `s_i` piecewise linear between its break points, the unit flow `u` linear between the
//! sensor samples: the product is integrated exactly). A valve's true flow is
//! `(1 - delta_i) Phi_on,i + epsilon_i Phi_off,i`: `delta_i = 0`, `epsilon_i = 0` healthy,
//! `delta_i = 1` stuck closed, `epsilon_i = 1` stuck open, `0 < delta_i < 1` degraded. With
//! `a_i = s delta_i`, `b_i = s epsilon_i`, each row (one control interval, `Ts` = 4 ms in
//! the paper) is linear in the unknowns:
//!
//! ```text
//! z  =  s (F - dV)  -  sum_i a_i Phi_on,i  +  sum_i b_i Phi_off,i
//! ```
//!
//! with `F = sum_i Phi_on,i` the nominal flow (valves already identified enter `F` with
//! their identified flows, and their own deviations are fixed at zero).
//!
//! All flows are scaled to one nominal valve's flow over a row (1.3 l/min at 3.5 MPa for
//! 4 ms: 87 mm^3), so the excitation counts "valve-rows". The sums over the rows are
//! running sums with exponential forgetting (time constant `memory`); so that rows before
//! a fault do not dilute it, a deviation may start at any of the last `change_points`
//! candidate change times (one every `change_interval` rows, a *bank* of sums each) or with
//! the fit (bank 0), while `s` is fitted over every row. Faults are few, so the fit is
//! sparse, in one of two ways (`fit`).
//!
//! ## The L1 fit (`fit = "l1"`, the default)
//!
//! As Ersfolk et al. (2018): per chamber and bank, the non-negative lasso over all `2N`
//! deviations of the chamber's `N` valves plus the unpenalised scale `s`,
//!
//! ```text
//! minimise  1/2 |z - X beta|^2  +  sum_j lambda_j beta_j,   beta_j >= 0 (j > 0),
//! lambda_j  =  sqrt(penalty  sigma^2  G_jj)
//! ```
//!
//! from running sums of the Gram matrix `G = X^T X` (`(2N + 1)^2` entries per bank, updated
//! once per row) and the cross term `X^T z`, solved at each periodic solve by cyclic
//! coordinate descent warm-started from the last solution. The weight `lambda_j` puts the
//! penalty in units of the residual variance `sigma^2`: a deviation alone enters when it
//! would lower the residual by more than `penalty` variances, whatever the scenario's
//! scale, so it needs no per-scenario tuning.
//! `sigma^2` is re-estimated from the fit (as the scaled lasso, Sun and Zhang 2012),
//! starting from `noise_floor^2` at each solve, so that a large unexplained fault cannot
//! hold the penalty up. The lasso's support is then refitted by plain non-negative least
//! squares (the relaxed lasso: unshrunk deviations) and pruned backwards: a deviation whose
//! removal costs less than `penalty` variances leaves (one fault's deviation spread over
//! columns the data do not yet tell apart gathers on one). The detection of the bank is
//! the deviation whose removal costs the most (its *gain*); the chamber's is that of the
//! bank where the gain is largest in variances. Its margin is how much less the best
//! deviation of any other valve in its place (a refit with that column instead) would
//! explain. Cost per row: one `(2N + 1)^2` update per live bank; per solve, the descent
//! and a few refits of at most 12 columns per bank, and up to `2N` refits for the margin.
//!
//! ## The greedy fit (`fit = "greedy"`)
//!
//! One valve at a time, as orthogonal matching pursuit does: the least squares of the
//! healthy model (`s` alone) is compared with every model of one deviation (`s` and one
//! `a_i`, or `s` and one `b_i`, with `a_i, b_i >= 0`) in every bank; the deviation that
//! lowers the residual the most is the detection, its margin the difference to the best
//! deviation of another valve. Each comparison is a 2 x 2 least squares from running
//! sums, so the sums cost `O(N)` per row and bank and a solve `O(N)` per bank.
//!
//! ## Flagging (both fits)
//!
//! A chamber's detection is flagged when (at a solve every `solve_every` rows)
//!
//! * it lowers the residual by at least `evidence` times the residual variance (that of
//!   the detection's model per row, at least `noise_floor^2`),
//! * by at least `margin` times the variance more than the best deviation of any other
//!   valve (so two valves the data do not yet tell apart are left until they do),
//! * its excitation (the sum of its squared regressor) is at least `min_information`,
//! * and its deviation is that of a fault: `epsilon_i >= 0.75` stuck open, `delta_i >=
//!   0.75` stuck closed, `band < delta_i < 0.75` degraded (`flow_factor = 1 - delta_i`);
//!
//! and reported ([`FaultIdentifier::identified`]) when the same valve and kind are flagged
//! at `confirmations` consecutive solves. The chamber's sums then restart with the valve's
//! identified flow in `F`, so a second fault is found the same way.
//!
//! Without the circulating assignment ([`IdentifierContext::wear_levelling`] false), a
//! detection that passes every test but the margin for `unresolved_after` seconds is
//! reported *unresolved*: [`IdentifiedFault::consistent_with`] lists the valves (and the
//! fault each would have) whose deviation in its place explains the data within `margin`
//! variances, the smallest set the data cannot split. The other members are then not
//! commanded (modelled nominal, their deviations fixed), so that whichever member is
//! faulty the model stays right.
//!
//! What cannot be identified: a fault that never changes the flow (a stuck-closed valve
//! never commanded open); under the paper's fixed assignment, valves that the commands
//! never tell apart (so `identify` turns the circulating assignment on by default); a
//! `slow` valve (only its timing differs, which the flow balance over a sample barely
//! sees).
//!
//! ## Reference
//! Ersfolk, Linjama et al. (2018), *Online fault identification of digital hydraulic
//! valves using a combined model-based and data-driven approach*: a flow-balance model,
//! pressure measurements in normal operation, an L1-regularised fit because faults are
//! few. The per-chamber scale, the open/closed deviations, the change-point banks, the
//! penalty in residual variances, the relaxed refit and pruning, the greedy alternative,
//! the forgetting and the tests are our reading. Sun, Zhang (2012), *Scaled sparse linear
//! regression*, for estimating the noise level with the lasso.
//!
//! [`ValveDynamics`]: dh_valves::dynamics::ValveDynamics

use serde::{Deserialize, Serialize};

use dh_core::error::{
    check_at_least_one, check_at_most, check_positive, check_range, DhError, Result,
};
use dh_core::{
    build_tables, Chamber, ChamberModel, ConsistentSet, Diagnostics, FaultIdentifier,
    FaultIdentifierConfig, FaultKind, FlowClass, IdentifiedFault, IdentifiedList,
    IdentifierContext, Measurements, Path, Suspect, ValveCommand, Within,
};
use dh_valves::dynamics::{ValveDynamics, TIME_EPSILON};

mod lasso;

use lasso::{Columns, Lasso, Refit};

/// How the flow-balance identifier fits the deviations (`fit`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Fit {
    /// The non-negative lasso over every deviation of a chamber and its scale, from
    /// running sums of the Gram matrix, by coordinate descent (the [module](self)'s
    /// "The L1 fit").
    #[default]
    L1,
    /// One deviation at a time, as orthogonal matching pursuit (the [module](self)'s
    /// "The greedy fit").
    Greedy,
}

/// The deviation from which a valve counts as stuck (closed for `delta`, open for
/// `epsilon`); below it and above `band`, a `delta` is a degraded valve.
pub const STUCK_DEVIATION: f64 = 0.75;

/// The flow-balance identifier (`[fault_handling.identifier] type = "flow_balance"`);
/// builds a [`FlowBalance`]. Every field has a default:
///
/// ```toml
/// type = "flow_balance"
/// fit = "l1"
/// penalty = 25.0
/// bulk_modulus_estimate = 1.5e9
/// memory = 0.25
/// solve_every = 5
/// evidence = 50.0
/// margin = 10.0
/// band = 0.5
/// confirmations = 2
/// min_information = 0.3
/// noise_floor = 0.02
/// change_points = 16
/// change_interval = 10
/// unresolved_after = 0.5
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FlowBalanceConfig {
    /// How the deviations are fitted: `"l1"` (default) or `"greedy"`.
    pub fit: Fit,
    /// The L1 penalty of `fit = "l1"`, in residual variances (> 0): a deviation enters
    /// the lasso when, alone, it would lower the residual by more than `penalty` times the
    /// residual variance (its weight is `sqrt(penalty variance G_jj)`).
    pub penalty: f64,
    /// The bulk modulus assumed in the balance, `B_hat` (Pa, > 0). Default 1.5e9, the
    /// paper's controller's; the per-chamber scale absorbs its error.
    pub bulk_modulus_estimate: f64,
    /// Time constant of the exponential forgetting (s, > 0): how far back the fit looks.
    pub memory: f64,
    /// Rows (control intervals) between two solves, >= 1.
    pub solve_every: usize,
    /// How much a deviation must lower the residual, in residual variances (> 0).
    pub evidence: f64,
    /// How much more than any other valve's it must lower it, in residual variances
    /// (>= 0).
    pub margin: f64,
    /// The least deviation of a degraded valve (the band around healthy), in (0, 0.75).
    pub band: f64,
    /// Consecutive solves that must flag the same valve and kind, >= 1.
    pub confirmations: usize,
    /// Excitation (valve-rows squared) a deviation needs before it may be flagged (> 0).
    pub min_information: f64,
    /// The least residual standard deviation per row assumed (valve-rows, > 0).
    pub noise_floor: f64,
    /// Candidate change times: a deviation may start at any of the last `change_points`
    /// starts (1 to 64), one every `change_interval` rows, or with the fit.
    pub change_points: usize,
    /// Rows between two candidate change times.
    pub change_interval: usize,
    /// Without the circulating assignment only: how long (s, > 0) a detection may pass
    /// every test but the margin before it is reported unresolved, with the set of valves
    /// consistent with the data (`consistent_with`).
    pub unresolved_after: f64,
}

impl Default for FlowBalanceConfig {
    fn default() -> Self {
        Self {
            fit: Fit::L1,
            penalty: 25.0,
            bulk_modulus_estimate: 1.5e9,
            memory: 0.25,
            solve_every: 5,
            evidence: 50.0,
            margin: 10.0,
            band: 0.5,
            confirmations: 2,
            min_information: 0.3,
            noise_floor: 0.02,
            change_points: 16,
            change_interval: 10,
            unresolved_after: 0.5,
        }
    }
}

impl FlowBalanceConfig {
    /// Validates the description and builds the identifier.
    pub fn build_identifier(&self, ctx: &IdentifierContext<'_>) -> Result<FlowBalance> {
        check_positive("bulk_modulus_estimate", self.bulk_modulus_estimate)?;
        check_positive("memory", self.memory)?;
        check_at_least_one("solve_every", self.solve_every)?;
        check_positive("evidence", self.evidence)?;
        check_positive("penalty", self.penalty)?;
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return Err(DhError::InvalidParameter {
                field: "margin".to_owned(),
                value: self.margin,
                reason: "must be finite and >= 0".to_owned(),
            });
        }
        check_range("band", self.band, 0.0, STUCK_DEVIATION, false)?;
        if self.band == 0.0 {
            return Err(DhError::InvalidParameter {
                field: "band".to_owned(),
                value: 0.0,
                reason: format!("must lie in (0, {STUCK_DEVIATION})"),
            });
        }
        check_at_least_one("confirmations", self.confirmations)?;
        check_positive("min_information", self.min_information)?;
        check_positive("noise_floor", self.noise_floor)?;
        check_positive("unresolved_after", self.unresolved_after)?;
        check_at_least_one("change_points", self.change_points)?;
        check_at_least_one("change_interval", self.change_interval)?;
        check_at_most("change_points", self.change_points, 64)?;
        check_positive("sample_time", ctx.sample_time)?;
        check_positive("sensor_period", ctx.sensor_period)?;
        let tables = build_tables(ctx.valve).within("valve")?;
        let row_samples = (ctx.sample_time / ctx.sensor_period).round().max(1.0) as usize;
        let row_time = row_samples as f64 * ctx.sensor_period;
        // One nominal valve (the mean coefficient of every valve, its class at a 3.5 MPa
        // drop) over one row.
        let (mut k_sum, mut count, mut class) = (0.0, 0usize, FlowClass::PAPER);
        for p in Path::ALL {
            for e in &tables.get(p).elements {
                k_sum += e.flow_coefficient;
                count += 1;
                class = e.class;
            }
        }
        let unit = k_sum / count as f64 * class.unit_flow(10e6, 6.5e6) * row_time;
        let forget = (-row_time / self.memory).exp();
        let chambers = [Chamber::A, Chamber::B].map(|c| {
            let (inlet, outlet) = match c {
                Chamber::A => (Path::PA, Path::AT),
                Chamber::B => (Path::PB, Path::BT),
            };
            ChamberFit::new(
                ctx.geometry.chamber(c),
                [(inlet, tables.get(inlet)), (outlet, tables.get(outlet))],
                unit,
                self.change_points,
                self.fit,
            )
        });
        Ok(FlowBalance {
            config: self.clone(),
            dynamics: ValveDynamics::new(&tables),
            chambers,
            row_samples,
            forget,
            unit,
            samples: 0,
            rows: 0,
            solves: 0,
            last: None,
            identified: IdentifiedList::new(),
            largest_evidence: 0.0,
            report_sets: !ctx.wear_levelling,
            passes: 0,
        })
    }
}

#[typetag::serde(name = "flow_balance")]
impl FaultIdentifierConfig for FlowBalanceConfig {
    fn build(&self, ctx: &IdentifierContext<'_>) -> Result<Box<dyn FaultIdentifier>> {
        Ok(Box::new(self.build_identifier(ctx)?))
    }
}

/// One valve of a chamber's two DFCUs.
#[derive(Debug, Clone, Copy)]
struct ValveRef {
    path: Path,
    index: usize,
    /// Signed coefficient: `+K` for the inlet (into the chamber), `-K` for the outlet.
    k: f64,
    /// Index into the chamber's unit flows.
    class: usize,
}

/// Running sums (with forgetting) of one deviation's regressor `x_j`: `sum x_0 x_j`,
/// `sum x_j^2`, `sum x_j z`.
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    cross: f64,
    square: f64,
    rhs: f64,
}

/// The best single-deviation model of a solve (greedy), or of one valve.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    /// How much it lowers the residual.
    gain: f64,
    /// Its residual.
    residual: f64,
    valve: usize,
    kind: FaultKind,
    deviation: f64,
}

/// What a chamber's solve proposes, for either fit: the deviation that explains the most,
/// and how well it is told from any other valve's.
#[derive(Debug, Clone, Copy)]
struct Detection {
    valve: usize,
    kind: FaultKind,
    deviation: f64,
    /// How much it lowers the residual (valve-rows^2).
    gain: f64,
    /// How much less the best deviation of another valve would lower it instead.
    margin: f64,
}

/// The kind of a deviation `deviation` of the closed side (`open = false`: a loss when
/// open, `delta`) or the open side (`epsilon`), if it is a fault's: stuck (from
/// [`STUCK_DEVIATION`]), degraded (closed side, from `band`).
fn kind_of(open: bool, deviation: f64, band: f64) -> Option<FaultKind> {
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
struct ChamberFit {
    model: ChamberModel,
    valves: Vec<ValveRef>,
    /// The distinct (class, inlet?) pairs of the valves, with their unit flows at the last
    /// sample and now.
    classes: Vec<(FlowClass, bool)>,
    u_last: Vec<f64>,
    u_now: Vec<f64>,
    /// What the fit believes of each valve (open and closed flow relative to nominal), and
    /// whether it is reported.
    open_flow: Vec<f64>,
    closed_flow: Vec<f64>,
    reported: Vec<bool>,
    /// The valve and kind flagged at the last solves, and how many solves in a row.
    flagged: Option<(usize, FaultKind)>,
    streak: usize,
    /// The present row: per valve `Phi_on` and `Phi_off` (m^3, signed), the pressure term
    /// and the volume change (m^3).
    phi_on: Vec<f64>,
    phi_off: Vec<f64>,
    z: f64,
    dv: f64,
    /// Running sums: rows (weights), `sum x_0^2`, `sum x_0 z`, `sum z^2` over every row
    /// since the restart, and per change-point bank and valve those of its `a` (loss when
    /// open) and `b` (flow when closed) deviations over the rows since the bank started
    /// (`[bank * N + valve]`); which banks hold data.
    weight: f64,
    g00: f64,
    h0: f64,
    zz: f64,
    a: Vec<Sums>,
    b: Vec<Sums>,
    live: Vec<bool>,
    /// The bank restarted next.
    next_bank: usize,
    /// The healthy model's scale at the last solve.
    scale: f64,
    /// Scale: one nominal valve over a row (m^3).
    unit: f64,
    /// `fit = "l1"`: per change-point bank, the lasso's sums over the rows since the bank
    /// started and its solution (columns: the scale, then `a_i` of every valve, then
    /// `b_i`); empty under `greedy`.
    lassos: Vec<Lasso>,
    /// `fit = "l1"`: the present row's regressors.
    xrow: Vec<f64>,
    /// Greedy: the best model of each valve at the last solve.
    valve_best: Vec<Option<Candidate>>,
    /// The valves (and kinds) that explain the data within `margin` of the detection's,
    /// the detection's first (room for every valve: pushing does not allocate).
    suspects: Vec<(usize, FaultKind)>,
    /// Since when (s) detections have passed every test but the margin, solve after solve.
    ambiguous_since: Option<f64>,
    /// `fit = "l1"`: the largest removal gain of any deviation the lasso selected at the
    /// last solve, before pruning, in residual variances.
    peak: f64,
}

impl ChamberFit {
    fn new(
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
    fn unit_flows(&mut self, m: &Measurements, p: f64) {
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
    fn add_piece(&mut self, dynamics: &ValveDynamics, ta: f64, h: f64, t0: f64, t1: f64) {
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
    fn end_row(&mut self, forget: f64) {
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
    fn start_bank(&mut self) {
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
    fn candidates(&mut self, cfg: &FlowBalanceConfig) -> (Option<Candidate>, f64, f64) {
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
    fn greedy_detection(&mut self, cfg: &FlowBalanceConfig) -> Option<(Detection, f64)> {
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
            valve: best.valve,
            kind: best.kind,
            deviation: best.deviation,
            gain: best.gain,
            margin: best.gain - second,
        };
        Some((d, variance))
    }

    /// The L1 fit's detection. The lasso (penalty in residual variances, the variance
    /// re-estimated from the refit on the lasso's support, at most three rounds) selects
    /// the deviations; the refit on its support (unshrunk) gives their values; the
    /// detection is the deviation whose removal raises the refit's residual most, its
    /// margin how much less the best deviation of another valve in its place would
    /// explain, and the suspects the other valves within `margin` residual variances.
    /// Returns the detection with the variance, and the passes of coordinate descent.
    fn l1_detection(&mut self, cfg: &FlowBalanceConfig) -> (Option<(Detection, f64)>, usize) {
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
            valve: valve_of(j),
            kind,
            deviation,
            gain,
            margin,
        };
        (Some((d, variance)), passes)
    }

    /// Restarts the sums (after a valve is reported).
    fn restart(&mut self) {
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

/// The flow-balance identifier, built by [`FlowBalanceConfig`] (see the [module](self)).
#[derive(Debug, Clone)]
pub struct FlowBalance {
    config: FlowBalanceConfig,
    /// The nominal valves, fed the commands.
    dynamics: ValveDynamics,
    chambers: [ChamberFit; 2],
    /// Sensor samples per row.
    row_samples: usize,
    /// Forgetting factor per row.
    forget: f64,
    /// One nominal valve over a row (m^3).
    unit: f64,
    samples: usize,
    rows: u64,
    solves: u64,
    /// The last sample: time, position, pressures, and the command in force.
    last: Option<(f64, f64, f64, f64, ValveCommand)>,
    identified: IdentifiedList,
    /// The largest gain of a candidate not reported, in residual variances.
    largest_evidence: f64,
    /// Report unresolved detections with their consistent sets (no circulating
    /// assignment).
    report_sets: bool,
    /// Coordinate-descent passes so far (`fit = "l1"`).
    passes: u64,
}

impl FlowBalance {
    /// The healthy model's scale `s = B / B_hat` of `chamber` at the last solve.
    pub fn scale(&self, chamber: Chamber) -> f64 {
        self.chambers[chamber_index(chamber)].scale
    }

    /// The periodic solve, now (what [`FaultIdentifier::observe`] does every
    /// `solve_every` rows): both chambers' candidate deviations are tested and a valve
    /// that passes is flagged (reported at `confirmations` solves in a row, with `time`).
    /// For benchmarks and tests; does not allocate.
    pub fn solve(&mut self, time: f64) {
        self.solve_and_flag(time);
    }

    /// Solves both chambers' fits and flags, per chamber, the detection that passes the
    /// tests; reports it at `confirmations` solves in a row. Without the circulating
    /// assignment, a detection that passes every test but the margin is reported as
    /// unresolved, with the valves it cannot be told from (`consistent_with`).
    fn solve_and_flag(&mut self, time: f64) {
        self.solves += 1;
        let cfg = &self.config;
        for c in &mut self.chambers {
            let found = match cfg.fit {
                Fit::Greedy => c.greedy_detection(cfg),
                Fit::L1 => {
                    let (d, passes) = c.l1_detection(cfg);
                    self.passes += passes as u64;
                    d
                }
            };
            let Some((best, variance)) = found else {
                self.largest_evidence = self.largest_evidence.max(c.peak);
                c.flagged = None;
                c.streak = 0;
                continue;
            };
            let evidence = best.gain / variance;
            let open = best.kind == FaultKind::StuckOpen;
            let fault =
                evidence >= cfg.evidence && kind_of(open, best.deviation, cfg.band).is_some();
            let resolved = best.margin / variance >= cfg.margin;
            if !fault || !resolved {
                c.flagged = None;
                c.streak = 0;
            }
            if !fault {
                self.largest_evidence = self.largest_evidence.max(evidence).max(c.peak);
                c.ambiguous_since = None;
                continue;
            }
            if resolved {
                c.ambiguous_since = None;
                if c.flagged == Some((best.valve, best.kind)) {
                    c.streak += 1;
                } else {
                    c.flagged = Some((best.valve, best.kind));
                    c.streak = 1;
                }
                if c.streak < cfg.confirmations {
                    continue;
                }
            } else {
                // Unresolved: reported with its set once it has lasted (without the
                // circulating assignment only; with it, the commands tell the valves
                // apart in time).
                self.largest_evidence = self.largest_evidence.max(evidence);
                let since = *c.ambiguous_since.get_or_insert(time);
                if !self.report_sets || time - since < cfg.unresolved_after - 1e-9 {
                    continue;
                }
            }
            let i = best.valve;
            let (open_flow, closed_flow) = match best.kind {
                FaultKind::StuckOpen => (1.0, 1.0),
                FaultKind::StuckClosed => (0.0, 0.0),
                _ => ((1.0 - best.deviation).clamp(0.0, 1.0), 0.0),
            };
            let mut consistent_with = ConsistentSet::EMPTY;
            if !resolved {
                for &(v, kind) in &c.suspects {
                    consistent_with.push(Suspect {
                        path: c.valves[v].path,
                        valve: c.valves[v].index,
                        kind,
                    });
                    // The other members are not commanded from now on: modelled nominal,
                    // their deviations fixed.
                    c.reported[v] = true;
                }
            }
            c.reported[i] = true;
            c.open_flow[i] = open_flow;
            c.closed_flow[i] = closed_flow;
            self.identified.push(IdentifiedFault {
                path: c.valves[i].path,
                valve: c.valves[i].index,
                kind: best.kind,
                time_s: time,
                open_flow,
                closed_flow,
                consistent_with,
            });
            c.restart();
            c.ambiguous_since = None;
        }
    }
}

fn chamber_index(c: Chamber) -> usize {
    match c {
        Chamber::A => 0,
        Chamber::B => 1,
    }
}

impl FaultIdentifier for FlowBalance {
    fn observe(&mut self, m: &Measurements, command: &ValveCommand) {
        let t = m.time;
        let Some((t_last, x_last, pa_last, pb_last, cmd_last)) = self.last else {
            self.chambers[0].unit_flows(m, m.pressure_a);
            self.chambers[1].unit_flows(m, m.pressure_b);
            for c in &mut self.chambers {
                c.u_last.copy_from_slice(&c.u_now);
            }
            self.dynamics.command(t, command);
            self.dynamics.settle(t);
            self.last = Some((t, m.position, m.pressure_a, m.pressure_b, *command));
            return;
        };
        let h = t - t_last;
        if h <= 0.0 {
            return;
        }
        self.chambers[0].unit_flows(m, m.pressure_a);
        self.chambers[1].unit_flows(m, m.pressure_b);
        // The valve flows over [t_last, t], piece by piece between the break points of the
        // modelled openings.
        let mut t0 = t_last;
        loop {
            let brk = self.dynamics.next_break();
            let t1 = if brk < t - TIME_EPSILON { brk } else { t };
            for c in &mut self.chambers {
                c.add_piece(&self.dynamics, t_last, h, t0, t1);
            }
            if t1 >= t {
                break;
            }
            t0 = t1;
            self.dynamics.settle(t0);
        }
        self.dynamics.settle(t);
        // The pressure and volume terms.
        let x_mid = 0.5 * (x_last + m.position);
        let b_hat = self.config.bulk_modulus_estimate;
        for (c, dp) in self
            .chambers
            .iter_mut()
            .zip([m.pressure_a - pa_last, m.pressure_b - pb_last])
        {
            c.z += c.model.volume(x_mid) / b_hat * dp;
            c.dv += c.model.volume_slope * (m.position - x_last);
            c.u_last.copy_from_slice(&c.u_now);
        }
        if *command != cmd_last {
            self.dynamics.command(t, command);
            self.dynamics.settle(t);
        }
        self.last = Some((t, m.position, m.pressure_a, m.pressure_b, *command));
        self.samples += 1;
        if self.samples % self.row_samples == 0 {
            let start = self.rows % self.config.change_interval as u64 == 0;
            for c in &mut self.chambers {
                if start || !c.live.iter().any(|l| *l) {
                    c.start_bank();
                }
                c.end_row(self.forget);
            }
            self.rows += 1;
            if self.rows % self.config.solve_every as u64 == 0 {
                self.solve_and_flag(t);
            }
        }
    }

    fn identified(&self) -> &[IdentifiedFault] {
        self.identified.as_slice()
    }

    fn diagnostics(&self) -> Diagnostics {
        vec![
            ("rows".to_owned(), self.rows as f64),
            ("solves".to_owned(), self.solves as f64),
            ("scale_a".to_owned(), self.chambers[0].scale),
            ("scale_b".to_owned(), self.chambers[1].scale),
            (
                "largest_evidence_not_flagged".to_owned(),
                self.largest_evidence,
            ),
            ("unit_volume_m3".to_owned(), self.unit),
            ("descent_passes".to_owned(), self.passes as f64),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_documented_example_is_the_default_and_round_trips() {
        let doc = r#"
type = "flow_balance"
fit = "l1"
penalty = 25.0
bulk_modulus_estimate = 1.5e9
memory = 0.25
solve_every = 5
evidence = 50.0
margin = 10.0
band = 0.5
confirmations = 2
min_information = 0.3
noise_floor = 0.02
change_points = 16
change_interval = 10
unresolved_after = 0.5
"#;
        let c: Box<dyn FaultIdentifierConfig> = toml::from_str(doc).unwrap();
        let text = toml::to_string(&c).unwrap();
        let back: FlowBalanceConfig =
            toml::from_str(&text.replace("type = \"flow_balance\"\n", "")).unwrap();
        assert_eq!(back, FlowBalanceConfig::default());
        assert!(toml::from_str::<FlowBalanceConfig>("memroy = 1.0").is_err());
    }

    #[test]
    fn bad_settings_name_the_field() {
        let geometry = dh_core::CylinderGeometry::paper();
        let valve = dh_valves::paper_equal_4x16();
        let ctx = IdentifierContext {
            geometry: &geometry,
            valve: &valve,
            sample_time: 4e-3,
            sensor_period: 1e-3,
            wear_levelling: true,
        };
        for (c, field) in [
            (
                FlowBalanceConfig {
                    memory: 0.0,
                    ..Default::default()
                },
                "memory",
            ),
            (
                FlowBalanceConfig {
                    band: 0.8,
                    ..Default::default()
                },
                "band",
            ),
            (
                FlowBalanceConfig {
                    margin: -1.0,
                    ..Default::default()
                },
                "margin",
            ),
            (
                FlowBalanceConfig {
                    solve_every: 0,
                    ..Default::default()
                },
                "solve_every",
            ),
            (
                FlowBalanceConfig {
                    change_points: 65,
                    ..Default::default()
                },
                "change_points",
            ),
        ] {
            let e = c.build_identifier(&ctx).unwrap_err();
            assert_eq!(e.field(), Some(field), "{e}");
        }
        assert!(FlowBalanceConfig::default().build_identifier(&ctx).is_ok());
    }
}
