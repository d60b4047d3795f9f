//! Configuration of the linear robust analysis: the nominal model, the uncertainty grid,
//! the frequency grid, the controllers and the step-response simulations.
//!
//! Every struct is serde-(de)serialisable with `deny_unknown_fields`, and every struct with
//! a [`Default`] equals the paper's preset, so a TOML file only needs the fields it changes:
//!
//! ```
//! use dh_controllers::linear::RobustConfig;
//!
//! let config: RobustConfig = toml::from_str(
//!     "[uncertainty.mass]\nmin = 300.0\nmax = 600.0\npoints = 3\n",
//! )
//! .unwrap();
//! assert_eq!(config.uncertainty.mass.values(), vec![300.0, 450.0, 600.0]);
//! assert_eq!(config.uncertainty.delay, RobustConfig::paper().uncertainty.delay);
//! ```

use serde::{Deserialize, Serialize};

use dh_core::error::{check_finite, check_non_negative, check_positive, Number};
use dh_core::{DhError, LinearOuterLoop, Result, Within};

use super::response::PlantParams;
pub use crate::pid::ModifiedPid;

/// Largest number of plants an uncertainty grid may hold.
pub const MAX_GRID_PLANTS: u128 = 1_000_000;

/// Largest number of points of a frequency grid.
pub const MAX_FREQUENCY_POINTS: usize = 1_000_000;

/// Largest number of fixed steps of one step-response simulation.
pub const MAX_SIMULATION_STEPS: f64 = 1e8;

/// Largest number of samples of one returned step-response series.
pub const MAX_OUTPUT_SAMPLES: f64 = 1e6;

/// Largest number of plant frequency responses one analysis evaluates (plants of the grid
/// times frequency points): 1,100 times the paper's 1,500 x 600.
pub const MAX_RESPONSE_POINTS: u128 = 1_000_000_000;

/// Largest number of RK4 steps of all the step-response simulations of one analysis
/// (plants times the steps of a velocity and a position step): 67 times the paper's
/// 1,500 x 100,000, about 10 minutes on 2 cores.
pub const MAX_STEP_SIMULATION_STEPS: u128 = 10_000_000_000;

/// Largest number of step-response samples one analysis keeps with `series = "all"`
/// (plants times the samples of both series, 16 bytes each): 74 times the paper's.
pub const MAX_KEPT_SAMPLES: u128 = 100_000_000;

/// Most bisection steps of one gain search: a relative tolerance below about 6e-16 asks
/// for more, and for more than a `f64` resolves (2.2e-16).
pub const MAX_GAIN_BISECTIONS: u32 = 50;

/// A closed interval `[min, max]` sampled at `points` linearly spaced values, both ends
/// always included.
///
/// With `min == max` the range is the single value `min` whatever `points` says.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamRange {
    /// Lower end (unit of the parameter).
    pub min: f64,
    /// Upper end (unit of the parameter), `>= min`.
    pub max: f64,
    /// Number of values, ends included: at least 2 unless `min == max`.
    pub points: usize,
}

impl ParamRange {
    /// A range from `min` to `max` with `points` values.
    pub const fn new(min: f64, max: f64, points: usize) -> Self {
        Self { min, max, points }
    }

    /// The single value `value`.
    pub const fn single(value: f64) -> Self {
        Self {
            min: value,
            max: value,
            points: 1,
        }
    }

    /// Checks the range; `positive` requires `min > 0`, otherwise `min >= 0`.
    pub fn validate(&self, positive: bool) -> Result<()> {
        if positive {
            check_positive("min", self.min)?;
        } else {
            check_non_negative("min", self.min)?;
        }
        check_finite("max", self.max)?;
        if self.max < self.min {
            return Err(DhError::InvalidParameter {
                field: "max".to_owned(),
                value: self.max,
                reason: format!("must be >= min = {}", Number(self.min)),
            });
        }
        if self.points == 0 || (self.max > self.min && self.points < 2) {
            return Err(DhError::InvalidParameter {
                field: "points".to_owned(),
                value: self.points as f64,
                reason: "must be >= 2 (both ends are included), or >= 1 if min == max".into(),
            });
        }
        Ok(())
    }

    /// Number of distinct values [`values`](Self::values) returns.
    pub fn len(&self) -> usize {
        if self.max > self.min {
            self.points
        } else {
            1
        }
    }

    /// Always false: a range holds at least one value.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The values, linearly spaced, `min` first and `max` (exactly) last.
    pub fn values(&self) -> Vec<f64> {
        let n = self.len();
        if n == 1 {
            return vec![self.min];
        }
        (0..n)
            .map(|i| {
                if i + 1 == n {
                    self.max
                } else {
                    self.min + (self.max - self.min) * i as f64 / (n - 1) as f64
                }
            })
            .collect()
    }
}

/// The uncertainty grid of the true plant G_T (eq 15): every combination of the four ranges.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UncertaintyGrid {
    /// Load mass `m` (kg). Paper (Example 1): 250 ... 500 kg.
    pub mass: ParamRange,
    /// Time constant `tau_A` of chamber A's pressure (s), eq 12. Paper: 1 ... 6.4 ms.
    pub tau_a: ParamRange,
    /// Time constant `tau_B` of chamber B's pressure (s), eq 12. Paper: 1 ... 6.4 ms.
    pub tau_b: ParamRange,
    /// Total delay `d` of the force loop (s). Paper: 1.5 ... 7 ms.
    pub delay: ParamRange,
}

impl UncertaintyGrid {
    /// Example 1 of the paper: m = 250 ... 500 kg (5 values), tau_A, tau_B = 1 ... 6.4 ms
    /// (5 values each), d = 1.5 ... 7 ms (12 values, every 0.5 ms): 1500 plants.
    ///
    /// The delay gets the most points because |Delta| is not monotone in `d` (the phase
    /// `w (d - d_min)` sweeps through pi inside the range).
    pub fn paper() -> Self {
        Self {
            mass: ParamRange::new(250.0, 500.0, 5),
            tau_a: ParamRange::new(1e-3, 6.4e-3, 5),
            tau_b: ParamRange::new(1e-3, 6.4e-3, 5),
            delay: ParamRange::new(1.5e-3, 7e-3, 12),
        }
    }

    /// A grid with the four given ranges' corners only (2 points each, 16 plants).
    pub fn corners_of(&self) -> Self {
        let c = |r: &ParamRange| ParamRange::new(r.min, r.max, 2);
        Self {
            mass: c(&self.mass),
            tau_a: c(&self.tau_a),
            tau_b: c(&self.tau_b),
            delay: c(&self.delay),
        }
    }

    /// Checks the four ranges and the grid's size.
    pub fn validate(&self) -> Result<()> {
        self.mass.validate(true).within("mass")?;
        self.tau_a.validate(false).within("tau_a")?;
        self.tau_b.validate(false).within("tau_b")?;
        self.delay.validate(false).within("delay")?;
        let count = self.len_u128();
        if count > MAX_GRID_PLANTS {
            return Err(DhError::TooLarge {
                field: String::new(),
                what: "plants in the uncertainty grid".to_owned(),
                advice: String::new(),
                count,
                limit: MAX_GRID_PLANTS,
            });
        }
        Ok(())
    }

    fn len_u128(&self) -> u128 {
        [&self.mass, &self.tau_a, &self.tau_b, &self.delay]
            .iter()
            .fold(1u128, |acc, r| acc.saturating_mul(r.len() as u128))
    }

    /// Number of plants of the grid.
    pub fn len(&self) -> usize {
        usize::try_from(self.len_u128()).unwrap_or(usize::MAX)
    }

    /// Always false: a grid holds at least one plant.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Every plant of the grid (validated first). Order: mass slowest, then tau_A, tau_B,
    /// delay fastest.
    pub fn plants(&self) -> Result<Vec<PlantParams>> {
        self.validate().within("uncertainty")?;
        let (ms, tas, tbs, ds) = (
            self.mass.values(),
            self.tau_a.values(),
            self.tau_b.values(),
            self.delay.values(),
        );
        let mut out = Vec::with_capacity(self.len());
        for &mass in &ms {
            for &tau_a in &tas {
                for &tau_b in &tbs {
                    for &delay in &ds {
                        out.push(PlantParams {
                            mass,
                            tau_a,
                            tau_b,
                            delay,
                        });
                    }
                }
            }
        }
        Ok(out)
    }

    /// Whether `plant` sits on a corner of the grid (every parameter at an end of its range).
    pub fn is_corner(&self, plant: &PlantParams) -> bool {
        let end = |r: &ParamRange, v: f64| v == r.min || v == r.max;
        end(&self.mass, plant.mass)
            && end(&self.tau_a, plant.tau_a)
            && end(&self.tau_b, plant.tau_b)
            && end(&self.delay, plant.delay)
    }
}

impl Default for UncertaintyGrid {
    fn default() -> Self {
        Self::paper()
    }
}

/// A logarithmically spaced frequency grid (rad/s), both ends included.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FrequencyGrid {
    /// Lowest angular frequency (rad/s), > 0. Default 0.1.
    pub min_rad_per_s: f64,
    /// Highest angular frequency (rad/s), > min. Default 1e4.
    pub max_rad_per_s: f64,
    /// Number of points, >= 2. Default 600 (120 per decade).
    pub points: usize,
}

impl FrequencyGrid {
    /// 0.1 ... 1e4 rad/s, 600 points. With the paper's values every minimum of the criteria
    /// lies well inside (between 10 and 1100 rad/s).
    pub fn paper() -> Self {
        Self {
            min_rad_per_s: 0.1,
            max_rad_per_s: 1e4,
            points: 600,
        }
    }

    /// Checks the limits and the number of points.
    pub fn validate(&self) -> Result<()> {
        check_positive("min_rad_per_s", self.min_rad_per_s)?;
        check_positive("max_rad_per_s", self.max_rad_per_s)?;
        if self.max_rad_per_s <= self.min_rad_per_s {
            return Err(DhError::InvalidParameter {
                field: "max_rad_per_s".to_owned(),
                value: self.max_rad_per_s,
                reason: format!("must be > min_rad_per_s = {}", Number(self.min_rad_per_s)),
            });
        }
        if self.points < 2 || self.points > MAX_FREQUENCY_POINTS {
            return Err(DhError::InvalidParameter {
                field: "points".to_owned(),
                value: self.points as f64,
                reason: format!("must lie in [2, {MAX_FREQUENCY_POINTS}]"),
            });
        }
        Ok(())
    }

    /// The frequencies (rad/s), validated first; the first and last are exactly the limits.
    pub fn omegas(&self) -> Result<Vec<f64>> {
        self.validate().within("frequency")?;
        let (a, b) = (self.min_rad_per_s.ln(), self.max_rad_per_s.ln());
        let n = self.points;
        Ok((0..n)
            .map(|i| match i {
                0 => self.min_rad_per_s,
                _ if i + 1 == n => self.max_rad_per_s,
                _ => (a + (b - a) * i as f64 / (n - 1) as f64).exp(),
            })
            .collect())
    }
}

impl Default for FrequencyGrid {
    fn default() -> Self {
        Self::paper()
    }
}

/// The nominal model G_N(s) = exp(-d_min s) / (m_min s) (eq 14).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NominalModel {
    /// Smallest load mass `m_min` (kg). Paper: 250 kg.
    pub mass: f64,
    /// Minimum delay `d_min` (s). Paper: "the minimum delay of the valves", read as the low
    /// end of the delay range, 1.5 ms.
    pub delay: f64,
}

impl NominalModel {
    /// m_min = 250 kg, d_min = 1.5 ms.
    pub fn paper() -> Self {
        Self {
            mass: 250.0,
            delay: 1.5e-3,
        }
    }

    /// Checks `mass > 0` and `delay >= 0`.
    pub fn validate(&self) -> Result<()> {
        check_positive("mass", self.mass)?;
        check_non_negative("delay", self.delay)
    }
}

impl Default for NominalModel {
    fn default() -> Self {
        Self::paper()
    }
}

/// The bound Delta_M(w) = K |tau j w + 1| of the multiplicative error (eq 18).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DeltaBound {
    /// Low-frequency level `K` (dimensionless), below 1. Paper (Example 2): 0.9.
    pub k: f64,
    /// Time constant `tau` (s), larger than every tau_A, tau_B. Paper: 13 ms.
    pub tau: f64,
}

impl DeltaBound {
    /// K = 0.9, tau = 13 ms (Example 2).
    pub fn paper() -> Self {
        Self { k: 0.9, tau: 13e-3 }
    }

    /// Checks `k > 0` and `tau >= 0`.
    pub fn validate(&self) -> Result<()> {
        check_positive("k", self.k)?;
        check_non_negative("tau", self.tau)
    }

    /// Delta_M at `omega` (rad/s).
    pub fn at(&self, omega: f64) -> f64 {
        self.k * (self.tau * omega).hypot(1.0)
    }
}

impl Default for DeltaBound {
    fn default() -> Self {
        Self::paper()
    }
}

/// Settings of one family of closed-loop step-response simulations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepConfig {
    /// Simulated time after the unit step (s).
    pub duration_s: f64,
    /// Fixed RK4 step (s). Every non-zero delay of the grid must be at least this long.
    pub step_s: f64,
    /// Spacing of the returned time series (s), rounded to a multiple of `step_s`.
    pub output_step_s: f64,
}

impl StepConfig {
    /// Velocity steps: 0.5 s (about four worst settling times) at 25 us, output every
    /// 1 ms. Halving the step changes the overshoot by < 1e-4 percentage points.
    pub fn velocity_paper() -> Self {
        Self {
            duration_s: 0.5,
            step_s: 25e-6,
            output_step_s: 1e-3,
        }
    }

    /// Position steps: 2 s (the integrator's slow tail settles in about 0.5 s) at 25 us,
    /// output every 5 ms.
    pub fn position_paper() -> Self {
        Self {
            duration_s: 2.0,
            step_s: 25e-6,
            output_step_s: 5e-3,
        }
    }

    /// Checks the three times and the number of steps.
    pub fn validate(&self) -> Result<()> {
        check_positive("duration_s", self.duration_s)?;
        check_positive("step_s", self.step_s)?;
        check_positive("output_step_s", self.output_step_s)?;
        if self.step_s > self.duration_s {
            return Err(DhError::InvalidParameter {
                field: "step_s".to_owned(),
                value: self.step_s,
                reason: format!("must be <= duration_s = {}", Number(self.duration_s)),
            });
        }
        let steps = self.duration_s / self.step_s;
        if steps > MAX_SIMULATION_STEPS {
            return Err(DhError::TooLarge {
                field: String::new(),
                what: "integration steps".to_owned(),
                advice: String::new(),
                count: steps as u128,
                limit: MAX_SIMULATION_STEPS as u128,
            });
        }
        let samples = self.duration_s / self.output_step_s.max(self.step_s);
        if samples > MAX_OUTPUT_SAMPLES {
            return Err(DhError::TooLarge {
                field: "output_step_s".to_owned(),
                what: "output samples".to_owned(),
                advice: String::new(),
                count: samples as u128,
                limit: MAX_OUTPUT_SAMPLES as u128,
            });
        }
        Ok(())
    }

    /// Number of RK4 steps.
    pub fn steps(&self) -> usize {
        (self.duration_s / self.step_s).round().max(1.0) as usize
    }

    /// Number of RK4 steps between two returned samples (>= 1).
    pub fn output_stride(&self) -> usize {
        (self.output_step_s / self.step_s).round().max(1.0) as usize
    }
}

/// Which step-response time series the report keeps (the metrics of every plant are
/// always kept).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SeriesSelection {
    /// Every plant of the grid (large: plants x samples numbers).
    All,
    /// The grid's corners and the plants giving the worst overshoot and settling times.
    #[default]
    CornersAndWorst,
    /// Only the worst plants.
    Worst,
    /// None.
    None,
}

/// Everything the robust analysis needs. [`Default`] is [`RobustConfig::paper`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobustConfig {
    /// Piston area `A_A` (m^2). Paper: pi 0.02^2 = 1.2566e-3 m^2.
    pub area_a: f64,
    /// Annulus area `A_B` (m^2). Paper: pi (0.02^2 - 0.01^2) = 9.4248e-4 m^2.
    pub area_b: f64,
    /// The nominal model G_N (eq 14).
    pub nominal: NominalModel,
    /// The uncertainty grid of G_T (eq 15).
    pub uncertainty: UncertaintyGrid,
    /// The frequency grid.
    pub frequency: FrequencyGrid,
    /// Velocity controller gain `K_Pvel` (N s/m), G_V = K_Pvel (eq 20). Paper: 19000.
    pub velocity_gain: f64,
    /// The bound Delta_M of eq 18-19.
    pub delta_bound: DeltaBound,
    /// The position controller G_p (eq 24).
    pub position_pid: ModifiedPid,
    /// Velocity step responses (Fig. 5).
    pub velocity_step: StepConfig,
    /// Position step responses (Fig. 8).
    pub position_step: StepConfig,
    /// Which step-response time series to keep.
    pub series: SeriesSelection,
    /// Relative tolerance of the gain bisections (dimensionless). Default 1e-6.
    pub gain_tolerance: f64,
    /// Worker threads for the step simulations; 0 = all available cores. Results do not
    /// depend on it.
    pub threads: usize,
}

impl RobustConfig {
    /// The paper's Examples 1-3: cylinder 40/20 mm, m_min = 250 kg, d_min = 1.5 ms, the
    /// grid of [`UncertaintyGrid::paper`], K_Pvel = 19000 N s/m, Delta_M with K = 0.9 and
    /// tau = 13 ms, the PID of [`ModifiedPid::paper`].
    pub fn paper() -> Self {
        Self {
            area_a: std::f64::consts::PI * 0.02 * 0.02,
            area_b: std::f64::consts::PI * (0.02 * 0.02 - 0.01 * 0.01),
            nominal: NominalModel::paper(),
            uncertainty: UncertaintyGrid::paper(),
            frequency: FrequencyGrid::paper(),
            velocity_gain: 19000.0,
            delta_bound: DeltaBound::paper(),
            position_pid: ModifiedPid::paper(),
            velocity_step: StepConfig::velocity_paper(),
            position_step: StepConfig::position_paper(),
            series: SeriesSelection::default(),
            gain_tolerance: 1e-6,
            threads: 0,
        }
    }

    /// Puts the controller of an outer loop's linear model
    /// ([`OuterLoopConfig::linear_model`](dh_core::OuterLoopConfig::linear_model)) in
    /// place of this configuration's: its K_Pvel as `velocity_gain` and, if it has a
    /// position loop, its PID as `position_pid` (else `position_pid` stays).
    ///
    /// ```
    /// use dh_controllers::linear::RobustConfig;
    /// use dh_controllers::{ModifiedPid, OuterLoopConfig, VelocityLoopConfig};
    ///
    /// let mut config = RobustConfig::paper();
    /// let velocity = VelocityLoopConfig { gain: 15000.0, ..VelocityLoopConfig::paper() };
    /// config.set_outer_loop(&velocity.linear_model().unwrap());
    /// assert_eq!(config.velocity_gain, 15000.0);
    /// assert_eq!(config.position_pid, ModifiedPid::paper());
    /// ```
    pub fn set_outer_loop(&mut self, model: &LinearOuterLoop) {
        self.velocity_gain = model.velocity_gain;
        if let Some(pid) = model.position_pid {
            self.position_pid = pid;
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        check_positive("area_a", self.area_a)?;
        check_positive("area_b", self.area_b)?;
        self.nominal.validate().within("nominal")?;
        self.uncertainty.validate().within("uncertainty")?;
        self.frequency.validate().within("frequency")?;
        check_positive("velocity_gain", self.velocity_gain)?;
        self.delta_bound.validate().within("delta_bound")?;
        self.position_pid.validate().within("position_pid")?;
        self.velocity_step.validate().within("velocity_step")?;
        self.position_step.validate().within("position_step")?;
        for (name, step) in [
            ("velocity_step", &self.velocity_step),
            ("position_step", &self.position_step),
        ] {
            let short = self
                .uncertainty
                .delay
                .values()
                .into_iter()
                .find(|&d| d > 0.0 && d < step.step_s);
            if let Some(d) = short {
                return Err(DhError::InvalidParameter {
                    field: format!("{name}.step_s"),
                    value: step.step_s,
                    reason: format!(
                        "must not exceed the smallest non-zero delay {} s of the grid",
                        Number(d)
                    ),
                });
            }
        }
        if !(self.gain_tolerance.is_finite()
            && self.gain_tolerance > 0.0
            && self.gain_tolerance < 0.5)
        {
            return Err(DhError::InvalidParameter {
                field: "gain_tolerance".into(),
                value: self.gain_tolerance,
                reason: "must lie in (0, 0.5)".into(),
            });
        }
        self.check_work()
    }

    /// The bisection steps of one gain search at `gain_tolerance`: from a bracket [g, 2 g]
    /// to one whose ends differ by at most the tolerance.
    pub fn gain_bisections(&self) -> u32 {
        let steps = (std::f64::consts::LN_2 / self.gain_tolerance.ln_1p())
            .log2()
            .ceil()
            .max(0.0);
        if steps.is_finite() {
            steps.min(f64::from(u32::MAX)) as u32
        } else {
            u32::MAX
        }
    }

    /// Checks the analysis's work against the limits: responses evaluated
    /// ([`MAX_RESPONSE_POINTS`]), RK4 steps of the step responses
    /// ([`MAX_STEP_SIMULATION_STEPS`]), samples kept ([`MAX_KEPT_SAMPLES`]) and bisection
    /// steps per gain search ([`MAX_GAIN_BISECTIONS`]).
    pub fn check_work(&self) -> Result<()> {
        let plants = self.uncertainty.len() as u128;
        let responses = plants.saturating_mul(self.frequency.points as u128);
        if responses > MAX_RESPONSE_POINTS {
            return Err(DhError::InvalidConfig {
                field: "frequency.points".into(),
                reason: format!(
                    "{plants} plants x {} frequencies = {responses} responses to evaluate, \
                     more than the limit of {MAX_RESPONSE_POINTS}",
                    self.frequency.points
                ),
            });
        }
        let per_plant =
            (self.velocity_step.steps() as u128).saturating_add(self.position_step.steps() as u128);
        let steps = plants.saturating_mul(per_plant);
        if steps > MAX_STEP_SIMULATION_STEPS {
            return Err(DhError::InvalidConfig {
                field: "uncertainty".into(),
                reason: format!(
                    "{plants} plants x {per_plant} RK4 steps of their velocity and position \
                     steps = {steps}, more than the limit of {MAX_STEP_SIMULATION_STEPS}"
                ),
            });
        }
        if self.series == SeriesSelection::All {
            let samples = |c: &StepConfig| (c.steps() / c.output_stride()) as u128 + 1;
            let kept = plants.saturating_mul(
                samples(&self.velocity_step).saturating_add(samples(&self.position_step)),
            );
            if kept > MAX_KEPT_SAMPLES {
                return Err(DhError::InvalidConfig {
                    field: "series".into(),
                    reason: format!(
                        "`all` would keep {kept} step-response samples of {plants} plants, \
                         more than the limit of {MAX_KEPT_SAMPLES}; keep \
                         `corners_and_worst`"
                    ),
                });
            }
        }
        let bisections = self.gain_bisections();
        if bisections > MAX_GAIN_BISECTIONS {
            return Err(DhError::InvalidParameter {
                field: "gain_tolerance".into(),
                value: self.gain_tolerance,
                reason: format!(
                    "needs {bisections} bisection steps per gain search, more than the limit \
                     of {MAX_GAIN_BISECTIONS}: at least 6.2e-16, what a 64-bit float resolves"
                ),
            });
        }
        Ok(())
    }
}

impl Default for RobustConfig {
    fn default() -> Self {
        Self::paper()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_include_corners() {
        let r = ParamRange::new(1e-3, 6.4e-3, 4);
        let v = r.values();
        assert_eq!(v.len(), 4);
        assert_eq!(v[0], 1e-3);
        assert_eq!(v[3], 6.4e-3);
        assert_eq!(ParamRange::new(2.0, 2.0, 7).values(), vec![2.0]);
    }

    #[test]
    fn bad_ranges_are_errors() {
        assert!(ParamRange::new(2.0, 1.0, 2).validate(true).is_err());
        assert!(ParamRange::new(1.0, 2.0, 1).validate(true).is_err());
        assert!(ParamRange::new(0.0, 2.0, 2).validate(true).is_err());
        assert!(ParamRange::new(0.0, 2.0, 2).validate(false).is_ok());
        assert!(ParamRange::new(1.0, f64::NAN, 2).validate(true).is_err());
        let mut c = RobustConfig::paper();
        c.uncertainty.mass.min = -1.0;
        let e = c.validate().unwrap_err();
        assert!(e.to_string().contains("uncertainty.mass.min"), "{e}");
        let mut c = RobustConfig::paper();
        c.frequency.points = 1;
        assert!(c.validate().is_err());
        let mut c = RobustConfig::paper();
        c.frequency.max_rad_per_s = 0.01;
        assert!(c.validate().is_err());
        let mut c = RobustConfig::paper();
        c.velocity_gain = f64::INFINITY;
        assert!(c.validate().is_err());
        let mut c = RobustConfig::paper();
        c.velocity_step.step_s = 2e-3;
        assert!(c.validate().is_err());
    }

    #[test]
    fn frequency_grid_is_log_spaced() {
        let w = FrequencyGrid::paper().omegas().unwrap();
        assert_eq!(w.len(), 600);
        assert_eq!(w[0], 0.1);
        assert_eq!(w[599], 1e4);
        let r1 = w[1] / w[0];
        let r2 = w[400] / w[399];
        assert!((r1 - r2).abs() < 1e-9);
    }

    #[test]
    fn config_round_trips_and_rejects_unknown_fields() {
        let c = RobustConfig::paper();
        assert_eq!(c, RobustConfig::default());
        // The toml and serde_json (without `float_roundtrip`) parsers may round long
        // decimals (the areas) differently by one ulp; everything else is exact.
        let same = |mut back: RobustConfig| {
            assert!((back.area_a - c.area_a).abs() <= 1e-15 * c.area_a);
            assert!((back.area_b - c.area_b).abs() <= 1e-15 * c.area_b);
            (back.area_a, back.area_b) = (c.area_a, c.area_b);
            assert_eq!(back, c);
        };
        same(toml::from_str(&toml::to_string(&c).unwrap()).unwrap());
        same(serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap());
        assert!(toml::from_str::<RobustConfig>("velocity_gian = 1.0").is_err());
        let c: RobustConfig = toml::from_str("velocity_gain = 15000.0").unwrap();
        assert_eq!(c.velocity_gain, 15000.0);
        assert_eq!(c.position_pid, ModifiedPid::paper());
    }

    #[test]
    fn paper_grid_has_1500_plants() {
        let g = UncertaintyGrid::paper();
        assert_eq!(g.len(), 1500);
        let p = g.plants().unwrap();
        assert_eq!(p.len(), 1500);
        assert_eq!(p.iter().filter(|p| g.is_corner(p)).count(), 16);
    }
}
