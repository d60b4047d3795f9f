//! Envelopes of the multiplicative errors and the robust stability criteria (eq 17-19, 23).

use serde::{Deserialize, Serialize};

use dh_core::error::{check_positive, Number};
use dh_core::{DhError, Result};

use super::config::RobustConfig;
use super::response::{delta, delta_pos, inverse_complementary_magnitude, PlantParams};

/// Golden-section iterations of the local refinement around a grid extremum.
const REFINE_ITERATIONS: usize = 80;

/// Most halvings or doublings the gain search tries to bracket the largest passing gain.
const BRACKET_LIMIT: usize = 200;

/// The extremum of a ratio over frequency.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Extremum {
    /// The extreme value of the ratio (dimensionless).
    pub value: f64,
    /// Where it occurs (rad/s), refined between the neighbouring grid points.
    pub omega_rad_per_s: f64,
    /// False if the extremum sits at an end of the frequency grid (then widen the grid).
    pub interior: bool,
}

/// Which bound the velocity-loop criterion compares |(1 + G_N C)/(G_N C)| with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VelocityBound {
    /// Eq 19: the analytic bound Delta_M = K |tau j w + 1|.
    DeltaM,
    /// Eq 17: the envelope of |Delta| over the uncertainty grid.
    GridEnvelope,
}

/// The outcome of one robust stability criterion at the configured controller, and the
/// largest gain of the controller family that still passes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CriterionResult {
    /// Whether the criterion holds: `criterion_margin > 1`.
    pub criterion_holds: bool,
    /// min over w of |(1 + G C)/(G C)| / bound (dimensionless); > 1 passes.
    pub criterion_margin: f64,
    /// The frequency of that minimum (rad/s).
    pub margin_omega_rad_per_s: f64,
    /// False if the minimum sits at an end of the frequency grid.
    pub minimum_interior: bool,
    /// The controller gain evaluated: K_Pvel (N s/m) for the velocity loop, Kp (1/s) for
    /// the position loop.
    pub gain: f64,
    /// The largest gain that passes, found by bisection (same unit as `gain`); for the
    /// position loop Kp, KI and KD are scaled together. `None` if no gain passes, or if
    /// every gain tried passes (no upper limit found).
    pub max_gain_passing: Option<f64>,
}

/// Whether the bound Delta_M covers the grid's envelope of |Delta|.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoundCheck {
    /// Whether max over w of envelope / Delta_M is below 1.
    pub covers: bool,
    /// max over w of envelope(w) / Delta_M(w) (dimensionless).
    pub max_ratio: f64,
    /// Where that maximum occurs (rad/s).
    pub omega_rad_per_s: f64,
    /// False if the maximum sits at an end of the frequency grid.
    pub interior: bool,
}

/// The prepared analysis: the grid's plants, the frequency grid and the error envelopes,
/// built once from a [`RobustConfig`] and queried for margins at any gain.
#[derive(Debug, Clone)]
pub struct RobustProblem {
    config: RobustConfig,
    plants: Vec<PlantParams>,
    omega: Vec<f64>,
    delta_envelope: Vec<f64>,
    delta_pos_envelope: Vec<f64>,
}

impl RobustProblem {
    /// Validates `config`, builds the grids and the envelopes of |Delta| (eq 16) and
    /// |Delta_pos| (eq 23, at the configured velocity gain).
    pub fn new(config: &RobustConfig) -> Result<Self> {
        config.validate()?;
        let plants = config.uncertainty.plants()?;
        let omega = config.frequency.omegas()?;
        let mut problem = Self {
            config: config.clone(),
            plants,
            omega,
            delta_envelope: Vec::new(),
            delta_pos_envelope: Vec::new(),
        };
        problem.delta_envelope = problem
            .omega
            .iter()
            .map(|&w| problem.delta_envelope_at(w))
            .collect();
        problem.delta_pos_envelope = problem
            .omega
            .iter()
            .map(|&w| problem.delta_pos_envelope_at(w))
            .collect();
        Ok(problem)
    }

    /// The configuration.
    pub fn config(&self) -> &RobustConfig {
        &self.config
    }

    /// The plants of the uncertainty grid.
    pub fn plants(&self) -> &[PlantParams] {
        &self.plants
    }

    /// The frequency grid (rad/s).
    pub fn omega(&self) -> &[f64] {
        &self.omega
    }

    /// max over the grid of |Delta| at each grid frequency.
    pub fn delta_envelope(&self) -> &[f64] {
        &self.delta_envelope
    }

    /// max over the grid of |Delta_pos| at each grid frequency.
    pub fn delta_pos_envelope(&self) -> &[f64] {
        &self.delta_pos_envelope
    }

    /// max over the grid of |Delta(j omega)| at any `omega` (rad/s).
    pub fn delta_envelope_at(&self, omega: f64) -> f64 {
        let c = &self.config;
        self.plants
            .iter()
            .map(|p| delta(omega, p, &c.nominal, c.area_a, c.area_b).norm())
            .fold(0.0, nan_max)
    }

    /// max over the grid of |Delta_pos(j omega)| at any `omega` (rad/s), with the
    /// configured velocity gain.
    pub fn delta_pos_envelope_at(&self, omega: f64) -> f64 {
        let c = &self.config;
        self.plants
            .iter()
            .map(|p| delta_pos(omega, p, &c.nominal, c.velocity_gain, c.area_a, c.area_b).norm())
            .fold(0.0, nan_max)
    }

    /// Delta_M (eq 18) at each grid frequency.
    pub fn delta_bound_curve(&self) -> Vec<f64> {
        self.omega
            .iter()
            .map(|&w| self.config.delta_bound.at(w))
            .collect()
    }

    /// |(1 + G_N K)/(G_N K)| of the velocity loop with gain `k_pvel` (N s/m) at `omega`.
    pub fn velocity_inverse_complementary(&self, k_pvel: f64, omega: f64) -> f64 {
        inverse_complementary_magnitude(self.config.nominal.response(omega) * k_pvel)
    }

    /// |(1 + G_N,pos G_p)/(G_N,pos G_p)| of the position loop with the PID scaled by
    /// `scale` at `omega` (G_N,pos of eq 21 at the configured velocity gain).
    pub fn position_inverse_complementary(&self, scale: f64, omega: f64) -> f64 {
        let c = &self.config;
        let gpos = super::response::position_plant_response(
            c.nominal.response(omega),
            c.velocity_gain,
            omega,
        );
        inverse_complementary_magnitude(gpos * c.position_pid.scaled(scale).response(omega))
    }

    /// Whether Delta_M covers the envelope of |Delta|: the largest ratio envelope/Delta_M.
    /// An error naming `frequency` if the ratio is NaN somewhere (see [`Self::velocity_margin`]).
    pub fn bound_check(&self) -> Result<BoundCheck> {
        let b = self.config.delta_bound;
        let grid: Vec<f64> = self
            .omega
            .iter()
            .zip(&self.delta_envelope)
            .map(|(&w, &e)| e / b.at(w))
            .collect();
        let ext = extremum(
            &self.omega,
            &grid,
            |w| self.delta_envelope_at(w) / b.at(w),
            -1.0,
        );
        let ext = finite_verdict(ext, "the ratio of the |Delta| envelope to Delta_M")?;
        Ok(BoundCheck {
            covers: ext.value < 1.0,
            max_ratio: ext.value,
            omega_rad_per_s: ext.omega_rad_per_s,
            interior: ext.interior,
        })
    }

    /// The velocity-loop margin at gain `k_pvel` (N s/m): min over w of
    /// |(1 + G_N K)/(G_N K)| / bound, with Delta_M (eq 19) or the grid envelope (eq 17).
    ///
    /// A margin that is NaN somewhere (a response that overflows a 64-bit float, such as
    /// the integrators' `1/omega` at `frequency.min_rad_per_s = 1e-300`) is an error naming
    /// `frequency` and the frequency: no verdict, nor a gain search, is built on a NaN.
    pub fn velocity_margin(&self, k_pvel: f64, bound: VelocityBound) -> Result<Extremum> {
        check_positive("velocity_gain", k_pvel)?;
        let b = self.config.delta_bound;
        let ratio_at = |w: f64, env: f64| self.velocity_inverse_complementary(k_pvel, w) / env;
        let what = match bound {
            VelocityBound::DeltaM => "the velocity-loop criterion (eq 19)",
            VelocityBound::GridEnvelope => "the velocity-loop criterion (eq 17)",
        };
        let ext = match bound {
            VelocityBound::DeltaM => {
                let grid: Vec<f64> = self.omega.iter().map(|&w| ratio_at(w, b.at(w))).collect();
                extremum(&self.omega, &grid, |w| ratio_at(w, b.at(w)), 1.0)
            }
            VelocityBound::GridEnvelope => {
                let grid: Vec<f64> = self
                    .omega
                    .iter()
                    .zip(&self.delta_envelope)
                    .map(|(&w, &e)| ratio_at(w, e))
                    .collect();
                extremum(
                    &self.omega,
                    &grid,
                    |w| ratio_at(w, self.delta_envelope_at(w)),
                    1.0,
                )
            }
        };
        self.gain_verdict(k_pvel, ext)?;
        finite_verdict(ext, what)
    }

    /// An error naming `velocity_gain` if `ext` is NaN where the loop gain `L = G_N K_Pvel`
    /// overflows while `G_N` does not (a gain such as 1e300 N s/m, not the frequency grid):
    /// where `|L|^2 max(omega^2, 1)`, the squared magnitude a complex division by `L` or by
    /// `j omega (1 + L)` (eq 21) takes, is not finite.
    fn gain_verdict(&self, k_pvel: f64, ext: Extremum) -> Result<()> {
        let w = ext.omega_rad_per_s;
        let g = self.config.nominal.response(w);
        let overflows = !((g * k_pvel).norm_sqr() * (w * w).max(1.0)).is_finite();
        if ext.value.is_nan() && g.norm_sqr().is_finite() && overflows {
            return Err(DhError::InvalidParameter {
                field: "velocity_gain".into(),
                value: k_pvel,
                reason: format!(
                    "the loop gain G_N K_Pvel overflows a 64-bit float at omega = {} rad/s, so \
                     the analysis can give no verdict: a gain far beyond any a plant allows",
                    Number(w)
                ),
            });
        }
        Ok(())
    }

    /// The position-loop margin with the PID's gains scaled by `scale`: min over w of
    /// |(1 + G_N,pos G_p)/(G_N,pos G_p)| / envelope of |Delta_pos| (eq 17 applied to the
    /// position loop, as in the paper's Fig. 7). A NaN is an error, as in
    /// [`Self::velocity_margin`].
    pub fn position_margin(&self, scale: f64) -> Result<Extremum> {
        check_positive("position_pid scale", scale)?;
        let grid: Vec<f64> = self
            .omega
            .iter()
            .zip(&self.delta_pos_envelope)
            .map(|(&w, &e)| self.position_inverse_complementary(scale, w) / e)
            .collect();
        let ext = extremum(
            &self.omega,
            &grid,
            |w| self.position_inverse_complementary(scale, w) / self.delta_pos_envelope_at(w),
            1.0,
        );
        self.gain_verdict(self.config.velocity_gain, ext)?;
        finite_verdict(ext, "the position-loop criterion (eq 17)")
    }

    /// The velocity-loop criterion at the configured K_Pvel and the largest passing K_Pvel.
    pub fn velocity_criterion(&self, bound: VelocityBound) -> Result<CriterionResult> {
        let k = self.config.velocity_gain;
        let m = self.velocity_margin(k, bound)?;
        let max = largest_passing(k, self.config.gain_tolerance, |g| {
            Ok(self.velocity_margin(g, bound)?.value > 1.0)
        })?;
        Ok(CriterionResult {
            criterion_holds: m.value > 1.0,
            criterion_margin: m.value,
            margin_omega_rad_per_s: m.omega_rad_per_s,
            minimum_interior: m.interior,
            gain: k,
            max_gain_passing: max,
        })
    }

    /// The largest scale of the PID's gains (Kp, KI, KD together) for which the
    /// position-loop criterion passes, by bisection; `None` as in
    /// [`CriterionResult::max_gain_passing`].
    pub fn max_position_scale(&self) -> Result<Option<f64>> {
        largest_passing(1.0, self.config.gain_tolerance, |s| {
            Ok(self.position_margin(s)?.value > 1.0)
        })
    }

    /// The position-loop criterion at the configured PID and the largest passing Kp (KI
    /// and KD scaled with it).
    pub fn position_criterion(&self) -> Result<CriterionResult> {
        let m = self.position_margin(1.0)?;
        let kp = self.config.position_pid.kp;
        let scale = self.max_position_scale()?;
        Ok(CriterionResult {
            criterion_holds: m.value > 1.0,
            criterion_margin: m.value,
            margin_omega_rad_per_s: m.omega_rad_per_s,
            minimum_interior: m.interior,
            gain: kp,
            max_gain_passing: scale.map(|s| s * kp),
        })
    }
}

/// `ext` if its value is a number; else an error naming `frequency` and where `what` is NaN.
fn finite_verdict(ext: Extremum, what: &str) -> Result<Extremum> {
    if ext.value.is_nan() {
        return Err(DhError::InvalidConfig {
            field: "frequency".into(),
            reason: format!(
                "{what} is NaN at omega = {} rad/s: a frequency response overflows a 64-bit \
                 float there, so no verdict can be given; keep the grid where the responses \
                 are finite (raise `frequency.min_rad_per_s` or lower `frequency.max_rad_per_s`)",
                Number(ext.omega_rad_per_s)
            ),
        });
    }
    Ok(ext)
}

fn nan_max(a: f64, b: f64) -> f64 {
    if b.is_nan() || a.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

/// The extremum of `f` over the grid (`grid[i] = f(omega[i])`): its minimum for
/// `sign = 1`, its maximum for `sign = -1`, refined by a golden-section search in ln omega
/// between the neighbours of the best grid point. A NaN counts as the worst value (it is
/// returned, and [`finite_verdict`] turns it into an error).
fn extremum(omega: &[f64], grid: &[f64], f: impl Fn(f64) -> f64, sign: f64) -> Extremum {
    // Minimise key = sign * f; NaN maps to -inf so it wins and is reported.
    let key = |v: f64| {
        if v.is_nan() {
            f64::NEG_INFINITY
        } else {
            sign * v
        }
    };
    let mut best_i = 0;
    let mut best = key(grid[0]);
    for (i, &v) in grid.iter().enumerate().skip(1) {
        let k = key(v);
        if k < best {
            best = k;
            best_i = i;
        }
    }
    let n = omega.len();
    let interior = best_i != 0 && best_i + 1 != n;
    let mut best_w = omega[best_i];
    if best.is_finite() {
        let fk = |u: f64| key(f(u.exp()));
        let mut a = omega[best_i.saturating_sub(1)].ln();
        let mut b = omega[(best_i + 1).min(n - 1)].ln();
        let r = 0.5 * (5f64.sqrt() - 1.0);
        let mut c = b - r * (b - a);
        let mut d = a + r * (b - a);
        let (mut fc, mut fd) = (fk(c), fk(d));
        for _ in 0..REFINE_ITERATIONS {
            if b - a < 1e-12 {
                break;
            }
            if fc < fd {
                b = d;
                d = c;
                fd = fc;
                c = b - r * (b - a);
                fc = fk(c);
            } else {
                a = c;
                c = d;
                fc = fd;
                d = a + r * (b - a);
                fd = fk(d);
            }
        }
        for (u, v) in [(c, fc), (d, fd)] {
            if v < best {
                best = v;
                best_w = u.exp();
            }
        }
    }
    let value = if best == f64::NEG_INFINITY {
        f64::NAN
    } else {
        sign * best
    };
    Extremum {
        value,
        omega_rad_per_s: best_w,
        interior,
    }
}

/// The largest `g` for which `passes(g)` holds, by bracketing from `start` (halving until
/// it passes, doubling until it fails) and bisection in ln g to relative tolerance `tol`.
/// Returns the passing end of the final bracket. Assumes the passing set is an interval
/// `(0, g_max]`, which holds for the loops of this module (see the module docs).
pub fn largest_passing(
    start: f64,
    tol: f64,
    mut passes: impl FnMut(f64) -> Result<bool>,
) -> Result<Option<f64>> {
    check_positive("gain search start", start)?;
    if !(tol.is_finite() && tol > 0.0) {
        return Err(DhError::InvalidParameter {
            field: "gain_tolerance".into(),
            value: tol,
            reason: "must be finite and > 0".into(),
        });
    }
    let (mut lo, mut hi);
    if passes(start)? {
        lo = start;
        hi = start * 2.0;
        let mut n = 0;
        while passes(hi)? {
            lo = hi;
            hi *= 2.0;
            n += 1;
            if n >= BRACKET_LIMIT || !hi.is_finite() {
                return Ok(None);
            }
        }
    } else {
        hi = start;
        lo = start * 0.5;
        let mut n = 0;
        while !passes(lo)? {
            hi = lo;
            lo *= 0.5;
            n += 1;
            if n >= BRACKET_LIMIT || lo == 0.0 {
                return Ok(None);
            }
        }
    }
    // Ends when the bracket is within `tol`, or when it cannot shrink any further (its
    // ends are neighbouring floats: a tolerance finer than a `f64` resolves).
    while hi / lo - 1.0 > tol {
        let mid = (lo * hi).sqrt();
        if mid <= lo || mid >= hi {
            break;
        }
        if passes(mid)? {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(Some(lo))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linear::config::ParamRange;

    fn small() -> RobustConfig {
        let mut c = RobustConfig::paper();
        c.uncertainty = c.uncertainty.corners_of();
        c.uncertainty.delay.points = 4;
        c.frequency.points = 300;
        c
    }

    #[test]
    fn envelope_of_one_point_grid_is_that_point() {
        let mut c = RobustConfig::paper();
        c.uncertainty.mass = ParamRange::single(400.0);
        c.uncertainty.tau_a = ParamRange::single(2e-3);
        c.uncertainty.tau_b = ParamRange::single(5e-3);
        c.uncertainty.delay = ParamRange::single(6e-3);
        c.frequency.points = 50;
        let p = RobustProblem::new(&c).unwrap();
        assert_eq!(p.plants().len(), 1);
        let plant = p.plants()[0];
        for (i, &w) in p.omega().iter().enumerate() {
            let d = delta(w, &plant, &c.nominal, c.area_a, c.area_b).norm();
            assert_eq!(p.delta_envelope()[i], d);
            let dp = delta_pos(w, &plant, &c.nominal, c.velocity_gain, c.area_a, c.area_b);
            assert_eq!(p.delta_pos_envelope()[i], dp.norm());
        }
    }

    #[test]
    fn envelope_is_at_least_every_plant() {
        let c = small();
        let p = RobustProblem::new(&c).unwrap();
        for plant in p.plants() {
            for (i, &w) in p.omega().iter().enumerate().step_by(7) {
                let d = delta(w, plant, &c.nominal, c.area_a, c.area_b).norm();
                assert!(d <= p.delta_envelope()[i]);
            }
        }
    }

    #[test]
    fn refinement_never_worsens_the_grid_extremum() {
        let c = small();
        let p = RobustProblem::new(&c).unwrap();
        let m = p.velocity_margin(19000.0, VelocityBound::DeltaM).unwrap();
        let grid_min = p
            .omega()
            .iter()
            .map(|&w| p.velocity_inverse_complementary(19000.0, w) / c.delta_bound.at(w))
            .fold(f64::INFINITY, f64::min);
        assert!(m.value <= grid_min);
        assert!(m.value > grid_min * 0.99);
        assert!(m.interior);
    }

    #[test]
    fn bisection_brackets_the_threshold() {
        let g = largest_passing(1.0, 1e-9, |x| Ok(x <= 37.5))
            .unwrap()
            .unwrap();
        assert!(g <= 37.5 && g > 37.5 * (1.0 - 1e-8));
        let g = largest_passing(100.0, 1e-9, |x| Ok(x <= 0.25))
            .unwrap()
            .unwrap();
        assert!(g <= 0.25 && g > 0.25 * (1.0 - 1e-8));
        assert_eq!(largest_passing(1.0, 1e-6, |_| Ok(false)).unwrap(), None);
        assert_eq!(largest_passing(1.0, 1e-6, |_| Ok(true)).unwrap(), None);
        assert!(largest_passing(-1.0, 1e-6, |_| Ok(true)).is_err());
    }

    #[test]
    fn bad_gains_are_errors() {
        let p = RobustProblem::new(&small()).unwrap();
        assert!(p.velocity_margin(0.0, VelocityBound::DeltaM).is_err());
        assert!(p.velocity_margin(f64::NAN, VelocityBound::DeltaM).is_err());
        assert!(p.position_margin(-2.0).is_err());
    }
}
