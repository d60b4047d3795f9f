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
//! All flows are scaled to one mean valve's flow over a row (the mean over every valve of
//! its flow at a 3.5 MPa drop; the paper's 1.3 l/min for 4 ms: 87 mm^3), so the
//! excitation counts "valve-rows". The sums over the rows are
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

use dh_core::error::{check_at_least_one, check_at_most_of, check_positive, DhError, Result};
use dh_core::{
    build_tables, Chamber, ChamberModel, ConsistentSet, Diagnostics, FaultIdentifier,
    FaultIdentifierConfig, FaultKind, FlowClass, IdentifiedFault, IdentifiedList,
    IdentifierContext, Measurements, Path, Suspect, ValveCommand, Within,
};
use dh_valves::dynamics::{ValveDynamics, TIME_EPSILON};

mod chamber;
mod lasso;

use chamber::{kind_of, ChamberFit, Detection};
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
        // One message for both ends: the band is open at 0 as well as at 0.75.
        if !(self.band > 0.0 && self.band < STUCK_DEVIATION) {
            return Err(DhError::InvalidParameter {
                field: "band".to_owned(),
                value: self.band,
                reason: format!("must lie in (0, {STUCK_DEVIATION})"),
            });
        }
        check_at_least_one("confirmations", self.confirmations)?;
        check_positive("min_information", self.min_information)?;
        check_positive("noise_floor", self.noise_floor)?;
        check_positive("unresolved_after", self.unresolved_after)?;
        check_at_least_one("change_points", self.change_points)?;
        check_at_least_one("change_interval", self.change_interval)?;
        check_at_most_of("change_points", "change points", self.change_points, 64)?;
        check_positive("sample_time", ctx.sample_time)?;
        check_positive("sensor_period", ctx.sensor_period)?;
        let tables = build_tables(ctx.valve).within("valve")?;
        let row_samples = (ctx.sample_time / ctx.sensor_period).round().max(1.0) as usize;
        let row_time = row_samples as f64 * ctx.sensor_period;
        // One mean valve over one row: the mean over every valve of its flow at a
        // 3.5 MPa drop (10 to 6.5 MPa), summed per flow class (the class's coefficients
        // over the valve count, times its unit flow) in the order the classes first
        // appear, PA's valves first. With one class this is the mean coefficient times the
        // class's flow.
        let mut count = 0usize;
        let mut classes: Vec<(FlowClass, f64)> = Vec::new();
        for p in Path::ALL {
            for e in &tables.get(p).elements {
                count += 1;
                match classes.iter().position(|(c, _)| *c == e.class) {
                    Some(i) => classes[i].1 += e.flow_coefficient,
                    None => classes.push((e.class, e.flow_coefficient)),
                }
            }
        }
        let mut mean_flow = 0.0;
        for (class, k_sum) in &classes {
            mean_flow += k_sum / count as f64 * class.unit_flow(10e6, 6.5e6);
        }
        let unit = mean_flow * row_time;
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
            let Some((Detection { best, margin }, variance)) = found else {
                self.largest_evidence = self.largest_evidence.max(c.peak);
                c.flagged = None;
                c.streak = 0;
                continue;
            };
            let evidence = best.gain / variance;
            let open = best.kind == FaultKind::StuckOpen;
            let fault =
                evidence >= cfg.evidence && kind_of(open, best.deviation, cfg.band).is_some();
            let resolved = margin / variance >= cfg.margin;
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

    /// The context of the paper's cylinder with `valve`, sampled at 4 ms (sensors at 1 ms),
    /// wear levelling on.
    fn context<'a>(
        geometry: &'a dh_core::CylinderGeometry,
        valve: &'a dh_core::FourWayValve,
    ) -> IdentifierContext<'a> {
        IdentifierContext {
            geometry,
            valve,
            sample_time: 4e-3,
            sensor_period: 1e-3,
            wear_levelling: true,
        }
    }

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

    /// The unit volume is one mean valve's flow over a row at a 3.5 MPa drop, whatever
    /// the order of the valves: on a DFCU mixing flow laws it was the mean coefficient
    /// times the law of the last valve of BT (a coefficient of another law's units), so a
    /// laminar valve listed last made it 1170 times too large and the identifier blind
    /// (`pa:3` stuck closed on paper-250kg with such a BT: never found; listed first:
    /// found at 0.56 s).
    #[test]
    fn the_unit_volume_is_a_mean_valve_s_flow_in_any_valve_order() {
        use dh_valves::{Custom, CustomValve, EqualSize, ValveSpec};
        let laminar = ValveSpec {
            exponent: 1.0,
            choke_ratio: 0.0,
            ..ValveSpec::paper()
        };
        let dfcu = |first: bool| {
            let mut valves = vec![
                CustomValve {
                    spec: ValveSpec::paper(),
                    size: None
                };
                3
            ];
            let lam = CustomValve {
                spec: laminar.clone(),
                size: None,
            };
            if first {
                valves.insert(0, lam);
            } else {
                valves.push(lam);
            }
            Box::new(Custom {
                valves,
                openings: None,
            }) as Box<dyn dh_core::Valve>
        };
        let geometry = dh_core::CylinderGeometry::paper();
        let unit = |first: bool| {
            let valve = dh_core::PerPath::from_fn(|p| {
                if p == Path::BT {
                    dfcu(first)
                } else {
                    Box::new(EqualSize::paper()) as Box<dyn dh_core::Valve>
                }
            });
            FlowBalanceConfig::default()
                .build_identifier(&context(&geometry, &valve))
                .unwrap()
                .unit
        };
        // 1.3 l/min for 4 ms: every valve of the four DFCUs passes it at 3.5 MPa.
        let nominal = 1.3e-3 / 60.0 * 4e-3;
        for first in [true, false] {
            let u = unit(first);
            assert!(
                (u / nominal - 1.0).abs() < 1e-9,
                "laminar valve first: {first}: unit {u} m^3, a valve's row {nominal} m^3"
            );
        }
    }

    #[test]
    fn bad_settings_name_the_field() {
        let geometry = dh_core::CylinderGeometry::paper();
        let valve = dh_valves::paper_equal_4x16();
        let ctx = context(&geometry, &valve);
        // Each case spoils one setting of the default.
        type Spoil = fn(&mut FlowBalanceConfig);
        let cases: [(Spoil, &str); 5] = [
            (|c| c.memory = 0.0, "memory"),
            (|c| c.band = 0.8, "band"),
            (|c| c.margin = -1.0, "margin"),
            (|c| c.solve_every = 0, "solve_every"),
            (|c| c.change_points = 65, "change_points"),
        ];
        for (spoil, field) in cases {
            let mut c = FlowBalanceConfig::default();
            spoil(&mut c);
            let e = c.build_identifier(&ctx).unwrap_err();
            assert_eq!(e.field(), Some(field), "{e}");
        }
        assert!(FlowBalanceConfig::default().build_identifier(&ctx).is_ok());
    }
}
