//! The paper's experiments as library functions: position tracking and the force-control
//! frequency response with its -90 degree bandwidth.
//!
//! ## Frequency response
//! The outer loop is removed and the force reference is `amplitude cos(w t)` (a cosine, so
//! the piston does not drift). After a settling time the simulated hydraulic force is fitted
//! by least squares with `a sin(w t + pi/2) + b cos(w t + pi/2) + c` over whole periods;
//! gain = sqrt(a^2 + b^2) / amplitude, phase = atan2(b, a). The -90 degree bandwidth is the
//! first frequency where the unwrapped phase crosses -90 degrees: bracketed on the grid,
//! then refined by bisection in log w with further simulations.
//!
//! ## Reference
//! Linjama, Huova, Huhtala (2016), section 3.3 (Fig. 9) and 3.4 (Fig. 10, 11). The fit, the
//! cosine and the grid are our readings (`docs/model.md`, R41).

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{
    check_at_least_one, check_positive, round_significant, DhError, Number, Result,
};
use crate::metrics::Metrics;
use crate::sim::{Scenario, Trace, Unobserved, MAX_INTEGRATION_STEPS};
use crate::trace::{number, TraceRow, TraceSink};
use crate::trajectory::Sine;

/// The result of a tracking run.
#[derive(Debug, Clone)]
pub struct TrackingResult {
    /// The full trace.
    pub trace: Trace,
    /// Its metrics, computed at every sensor sample (whatever `run.trace_every` keeps).
    pub metrics: Metrics,
}

/// Runs `scenario` as it is and computes its metrics.
pub fn tracking(scenario: &Scenario) -> Result<TrackingResult> {
    let mut sim = scenario.build()?;
    let trace = sim.run()?;
    let metrics = sim.metrics();
    Ok(TrackingResult { trace, metrics })
}

/// The most bisection steps a frequency response takes ([`FrequencyResponseConfig`]):
/// halving the logarithm of the ratio of any two positive floats (at most about 1454) 64
/// times leaves less than the spacing of adjacent floats.
pub const MAX_BISECTION_STEPS: usize = 64;

/// Settings of a force-control frequency response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrequencyResponseConfig {
    /// Force reference amplitude (N). Paper: 2000.
    pub amplitude: f64,
    /// Angular frequencies (rad/s).
    pub omegas: Vec<f64>,
    /// Least settling time before the fit (s); at least two periods are skipped.
    pub settle_time: f64,
    /// Least number of whole periods in the fit.
    pub fit_periods: usize,
    /// Least fitted time (s); more whole periods are taken until it is reached.
    pub fit_time: f64,
    /// Bisection steps refining the -90 degree crossing (0: interpolate on the grid only),
    /// at most [`MAX_BISECTION_STEPS`]. The bisection stops early when no frequency lies
    /// strictly between the bracket's ends (about 52 steps from a bracket of a factor 2).
    pub bisection_steps: usize,
}

impl Default for FrequencyResponseConfig {
    fn default() -> Self {
        Self {
            amplitude: 2000.0,
            omegas: log_space(10.0, 600.0, 25),
            settle_time: 0.1,
            fit_periods: 4,
            fit_time: 0.2,
            bisection_steps: 8,
        }
    }
}

/// `n` logarithmically spaced values from `lo` to `hi` (both included).
pub fn log_space(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if n < 2 {
        return vec![lo];
    }
    let (a, b) = (lo.ln(), hi.ln());
    (0..n)
        .map(|i| (a + (b - a) * i as f64 / (n - 1) as f64).exp())
        .collect()
}

/// One point of a frequency response.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BodePoint {
    /// Angular frequency (rad/s).
    pub omega_rad_per_s: f64,
    /// |F / F_ref|.
    pub gain: f64,
    /// Phase of F relative to F_ref (degrees), unwrapped along the frequency axis; NaN
    /// (`null` in JSON) where the force did not respond at all (gain 0: a reference too
    /// small to move a valve), which has no phase and never counts as a -90 degree crossing.
    pub phase_deg: f64,
    /// The fraction of the fitted samples in which some DFCU was fully open: the flow was
    /// at its limit, so the force is not a linear response of the reference there (lower
    /// the amplitude, `bode.amplitude`). 0 when no valve saturated.
    #[serde(default)]
    pub saturated_fraction: f64,
}

/// A force-control frequency response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrequencyResponse {
    /// The grid points, by increasing frequency.
    pub points: Vec<BodePoint>,
    /// The -90 degree bandwidth (rad/s), if the phase crosses -90 degrees in the grid.
    pub bandwidth_minus90_rad_per_s: Option<f64>,
}

impl FrequencyResponseConfig {
    /// Checks the settings.
    pub fn validate(&self) -> Result<()> {
        check_positive("bode.amplitude", self.amplitude)?;
        check_positive("bode.settle_time", self.settle_time)?;
        check_positive("bode.fit_time", self.fit_time)?;
        check_at_least_one("bode.fit_periods", self.fit_periods)?;
        if self.omegas.is_empty() {
            return Err(DhError::InvalidConfig {
                field: "bode.omegas".to_owned(),
                reason: "no frequencies".to_owned(),
            });
        }
        for &w in &self.omegas {
            check_positive("bode.omegas", w)?;
        }
        if self.bisection_steps > MAX_BISECTION_STEPS {
            return Err(DhError::InvalidParameter {
                field: "bode.bisection_steps".to_owned(),
                value: self.bisection_steps as f64,
                reason: format!(
                    "must be at most {MAX_BISECTION_STEPS}: within that many halvings in log \
                     frequency any bracket of two frequencies shrinks to two adjacent floats, \
                     with nothing left between them; a bracket of a factor 2 gets there in \
                     about 52"
                ),
            });
        }
        Ok(())
    }

    /// [`validate`](Self::validate), and checks every frequency against `scenario`: below
    /// the Nyquist frequency `pi / run.sample_time` of its controller (785 rad/s for the
    /// paper's 4 ms), above which the sampled controller cannot follow the reference at all
    /// and the fit reports an aliased, meaningless response.
    pub fn validate_for(&self, scenario: &Scenario) -> Result<()> {
        self.validate()?;
        let nyquist = nyquist_rad_per_s(scenario);
        if let Some(&w) = self.omegas.iter().find(|&&w| w >= nyquist) {
            return Err(DhError::InvalidParameter {
                field: "bode.omegas".to_owned(),
                value: w,
                reason: format!(
                    "must be below the Nyquist frequency pi / run.sample_time = {} rad/s of \
                     the controller's sample (run.sample_time = {} s)",
                    Number(nyquist),
                    Number(scenario.run.sample_time)
                ),
            });
        }
        Ok(())
    }
}

/// The Nyquist frequency of `scenario`'s controller, `pi / run.sample_time` (rad/s).
pub fn nyquist_rad_per_s(scenario: &Scenario) -> f64 {
    std::f64::consts::PI / scenario.run.sample_time
}

/// The scenario simulated at `omega`: `base` without its outer loop, driven by the force
/// reference `amplitude cos(omega t)` for the settling time (at least two periods) and then
/// the fitted whole periods; and its settling and fitted times (s).
fn point_scenario(
    base: &Scenario,
    cfg: &FrequencyResponseConfig,
    omega: f64,
) -> (Scenario, f64, f64) {
    let period = std::f64::consts::TAU / omega;
    let settle = cfg.settle_time.max(2.0 * period);
    let n_fit = (cfg.fit_periods as f64).max((cfg.fit_time / period).ceil());
    let fit_len = n_fit * period;
    let mut s = base.clone();
    s.outer_loop = None;
    s.trajectory = Box::new(Sine {
        amplitude: cfg.amplitude,
        angular_frequency: omega,
        offset: 0.0,
        phase: std::f64::consts::FRAC_PI_2,
        start_time: 0.0,
        length: settle + fit_len,
    });
    s.run.duration = Some(settle + fit_len);
    s.run.trace_every = 1;
    (s, settle, fit_len)
}

/// The least-squares fit of `a sin(w t + pi/2) + b cos(w t + pi/2) + c` to the force of
/// the rows inside the fitted window, accumulated row by row as the run makes them.
struct SineFit {
    omega: f64,
    from: f64,
    to: f64,
    ata: Matrix3<f64>,
    atb: Vector3<f64>,
    /// Rows in the window, and those with some DFCU fully open.
    rows: usize,
    saturated: usize,
}

impl TraceSink for SineFit {
    fn record(&mut self, r: &TraceRow) -> Result<()> {
        if r.time >= self.from - 1e-12 && r.time <= self.to + 1e-12 {
            let (sn, cs) = (self.omega * r.time + std::f64::consts::FRAC_PI_2).sin_cos();
            let row = Vector3::new(sn, cs, 1.0);
            self.ata += row * row.transpose();
            self.atb += row * r.state.force;
            self.rows += 1;
            let o = &r.state.opening;
            // 1e-9: the opening is a sum of coefficients over their total.
            if [o.pa, o.at, o.pb, o.bt].iter().any(|&f| f >= 1.0 - 1e-9) {
                self.saturated += 1;
            }
        }
        Ok(())
    }
}

/// Simulates one frequency: the gain and (wrapped, in (-180, 180]) phase of the hydraulic
/// force relative to the reference `amplitude cos(omega t)`. The force is fitted as the run
/// goes, so no trace is kept.
pub fn frequency_point(
    base: &Scenario,
    cfg: &FrequencyResponseConfig,
    omega: f64,
) -> Result<BodePoint> {
    check_positive("bode.omega", omega)?;
    let (s, settle, fit_len) = point_scenario(base, cfg, omega);
    let mut fit = SineFit {
        omega,
        from: settle,
        to: settle + fit_len,
        ata: Matrix3::<f64>::zeros(),
        atb: Vector3::<f64>::zeros(),
        rows: 0,
        saturated: 0,
    };
    s.build()?.run_into(&mut Unobserved, &mut fit)?;
    let sol = fit
        .ata
        .lu()
        .solve(&fit.atb)
        .ok_or_else(|| DhError::InvalidConfig {
            field: "bode".to_owned(),
            reason: format!(
                "the sine fit at {} rad/s is singular (too few samples per period)",
                Number(omega)
            ),
        })?;
    let amplitude = sol[0].hypot(sol[1]);
    Ok(BodePoint {
        omega_rad_per_s: omega,
        gain: amplitude / cfg.amplitude,
        // atan2(0, 0) = 0 claimed a response in phase.
        phase_deg: if amplitude > 0.0 {
            sol[1].atan2(sol[0]).to_degrees()
        } else {
            f64::NAN
        },
        saturated_fraction: fit.saturated as f64 / fit.rows.max(1) as f64,
    })
}

impl FrequencyResponseConfig {
    /// Checks, before any simulation, that the response's work is within the limits of
    /// [`crate::sim`]: the longest point (the lowest frequency: two periods of settling and
    /// `fit_periods` fitted) is a run that [`Scenario::build`] accepts, and all the points
    /// together, with the bisection, take at most
    /// [`MAX_INTEGRATION_STEPS`] integration steps.
    /// Errors name `bode.omegas`, or `bode.bisection_steps` when the bisection makes most
    /// of the work.
    pub fn check_work(&self, base: &Scenario) -> Result<()> {
        let Some(lowest) = self.omegas.iter().copied().reduce(f64::min) else {
            return Ok(());
        };
        let duration = |w: f64| {
            let (_, settle, fit) = point_scenario(base, self, w);
            settle + fit
        };
        let longest = duration(lowest);
        let too_long = |reason: String| DhError::InvalidConfig {
            field: "bode.omegas".to_owned(),
            reason,
        };
        // A fitted window beyond any float (fit_time = 1e308 at 100 rad/s): the run's
        // check would name `trajectory.length`, a key the user never set.
        if !longest.is_finite() {
            return Err(too_long(format!(
                "at {} rad/s a point simulates {} s (the settling time {} s, then \
                 --fit-time {} s in whole periods)",
                number::format(lowest),
                Number(longest),
                Number(self.settle_time),
                Number(self.fit_time)
            )));
        }
        let sim = point_scenario(base, self, lowest).0.build().map_err(|e| {
            let why = match &e {
                DhError::InvalidConfig { reason, .. } => reason.clone(),
                other => other.to_string(),
            };
            match e.field() {
                Some(f) if f.starts_with("run.") || f.starts_with("plant.") => too_long(format!(
                    "at {} rad/s a point simulates {} s (settling, then {} fitted periods): \
                     {why}",
                    number::format(lowest),
                    number::format(longest),
                    self.fit_periods
                )),
                _ => e,
            }
        })?;
        let mut points = self.omegas.clone();
        points.sort_by(f64::total_cmp);
        points.dedup();
        // The bisection's points lie between grid points: none is longer than the longest.
        let grid_s = points.iter().map(|&w| duration(w)).sum::<f64>();
        let total_s = grid_s + self.bisection_steps as f64 * longest;
        let steps = sim.integration_steps() as f64 * total_s / longest;
        if steps > MAX_INTEGRATION_STEPS as f64 {
            // Name the setting that makes most of the work: the bisection (with the most
            // steps that fit beside the grid), or the grid.
            let (field, fit) = if self.bisection_steps as f64 * longest > total_s / 2.0 {
                let steps_per_s = sim.integration_steps() as f64 / longest;
                let room = (MAX_INTEGRATION_STEPS as f64 / steps_per_s - grid_s) / longest;
                let fit = format!("; at most {} bisection steps fit", room.max(0.0).floor());
                ("bode.bisection_steps", fit)
            } else {
                ("bode.omegas", String::new())
            };
            return Err(DhError::InvalidConfig {
                field: field.to_owned(),
                reason: format!(
                    "the {} frequencies and {} bisection steps would simulate {} s in \
                     about {steps:.3e} integration steps, more than the limit of \
                     {MAX_INTEGRATION_STEPS} per frequency response{fit}",
                    points.len(),
                    self.bisection_steps,
                    Number(round_significant(total_s, 5))
                ),
            });
        }
        Ok(())
    }
}

/// Unwraps the phases of `points` (sorted by frequency) so neighbours differ by < 180 deg,
/// starting from the wrapped value of the lowest frequency.
pub fn unwrap_phases(points: &mut [BodePoint]) {
    for i in 1..points.len() {
        points[i].phase_deg = unwrap_near(points[i].phase_deg, points[i - 1].phase_deg);
    }
}

/// `phase` (degrees) shifted by whole turns to lie within 180 degrees of `reference`.
fn unwrap_near(mut phase: f64, reference: f64) -> f64 {
    while phase - reference > 180.0 {
        phase -= 360.0;
    }
    while phase - reference < -180.0 {
        phase += 360.0;
    }
    phase
}

/// The first -90 degree crossing of unwrapped `points`, by linear interpolation of the
/// phase in log frequency; and the index of the bracketing pair.
pub fn minus90_crossing(points: &[BodePoint]) -> Option<(f64, usize)> {
    points.windows(2).enumerate().find_map(|(i, w)| {
        let (a, b) = (w[0], w[1]);
        if a.phase_deg > -90.0 && b.phase_deg <= -90.0 {
            let f = (a.phase_deg + 90.0) / (a.phase_deg - b.phase_deg);
            let lw = a.omega_rad_per_s.ln() + f * (b.omega_rad_per_s.ln() - a.omega_rad_per_s.ln());
            Some((lw.exp(), i))
        } else {
            None
        }
    })
}

/// Runs the frequency response over `cfg.omegas` with `map` evaluating the points (pass a
/// serial or parallel map), then refines the -90 degree crossing by bisection.
pub fn frequency_response_with<M>(
    base: &Scenario,
    cfg: &FrequencyResponseConfig,
    map: M,
) -> Result<FrequencyResponse>
where
    M: Fn(&[f64], &(dyn Fn(f64) -> Result<BodePoint> + Sync)) -> Vec<Result<BodePoint>>,
{
    cfg.validate_for(base)?;
    cfg.check_work(base)?;
    let mut omegas = cfg.omegas.clone();
    omegas.sort_by(f64::total_cmp);
    omegas.dedup();
    let eval = |w: f64| frequency_point(base, cfg, w);
    let mut points = map(&omegas, &eval)
        .into_iter()
        .collect::<Result<Vec<_>>>()?;
    unwrap_phases(&mut points);
    // Bisect the bracketing pair; with no steps this is the interpolation on the grid.
    let bandwidth = match minus90_crossing(&points) {
        Some((_, i)) => bisect(points[i], points[i + 1], cfg.bisection_steps, |w| {
            frequency_point(base, cfg, w)
        })?,
        None => None,
    };
    Ok(FrequencyResponse {
        points,
        bandwidth_minus90_rad_per_s: bandwidth,
    })
}

/// The -90 degree crossing between `lo` and `hi` (a bracketing pair, phase above -90
/// degrees at `lo`), after at most `steps` bisections in log frequency by `eval`; fewer
/// when no frequency lies strictly between the bracket's ends (adjacent floats), where a
/// further step would only evaluate one of them again.
fn bisect(
    mut lo: BodePoint,
    mut hi: BodePoint,
    steps: usize,
    mut eval: impl FnMut(f64) -> Result<BodePoint>,
) -> Result<Option<f64>> {
    for _ in 0..steps {
        let mid = (lo.omega_rad_per_s * hi.omega_rad_per_s).sqrt();
        if !(lo.omega_rad_per_s < mid && mid < hi.omega_rad_per_s) {
            break;
        }
        let mut p = eval(mid)?;
        p.phase_deg = unwrap_near(p.phase_deg, lo.phase_deg);
        if p.phase_deg > -90.0 {
            lo = p;
        } else {
            hi = p;
        }
    }
    Ok(minus90_crossing(&[lo, hi]).map(|(w, _)| w))
}

/// [`frequency_response_with`] evaluating the grid serially.
pub fn frequency_response(
    base: &Scenario,
    cfg: &FrequencyResponseConfig,
) -> Result<FrequencyResponse> {
    frequency_response_with(base, cfg, |ws, f| ws.iter().map(|&w| f(w)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A phase falling through -90 degrees at 200 rad/s, linear in log frequency.
    fn point_at(omega: f64) -> BodePoint {
        BodePoint {
            omega_rad_per_s: omega,
            gain: 1.0,
            phase_deg: -90.0 - 30.0 * (omega / 200.0).ln(),
            saturated_fraction: 0.0,
        }
    }

    #[test]
    fn bisection_stops_where_the_bracket_cannot_split() {
        let mut calls = 0;
        let w = bisect(point_at(150.0), point_at(300.0), MAX_BISECTION_STEPS, |w| {
            calls += 1;
            Ok(point_at(w))
        })
        .unwrap()
        .unwrap();
        // A factor of 2 halves in log frequency to adjacent floats in about 52 steps.
        assert!((50..=60).contains(&calls), "{calls} evaluations");
        assert!((w - 200.0).abs() <= 1e-9, "{w}");
        // Eight steps, as by default, evaluate eight times.
        calls = 0;
        bisect(point_at(150.0), point_at(300.0), 8, |w| {
            calls += 1;
            Ok(point_at(w))
        })
        .unwrap();
        assert_eq!(calls, 8);
        // The widest bracket of positive floats stops within the limit too.
        calls = 0;
        bisect(
            point_at(f64::MIN_POSITIVE),
            point_at(f64::MAX),
            MAX_BISECTION_STEPS + 1,
            |w| {
                calls += 1;
                Ok(point_at(w))
            },
        )
        .unwrap();
        assert!(calls <= MAX_BISECTION_STEPS, "{calls} evaluations");
        // More steps than can ever run are refused, naming the field.
        let cfg = FrequencyResponseConfig {
            bisection_steps: MAX_BISECTION_STEPS + 1,
            ..Default::default()
        };
        let e = cfg.validate().unwrap_err();
        assert_eq!(e.field(), Some("bode.bisection_steps"), "{e}");
    }

    #[test]
    fn crossing_interpolates_in_log_frequency() {
        let pts = [
            BodePoint {
                omega_rad_per_s: 100.0,
                gain: 1.0,
                phase_deg: -80.0,
                saturated_fraction: 0.0,
            },
            BodePoint {
                omega_rad_per_s: 400.0,
                gain: 1.0,
                phase_deg: -100.0,
                saturated_fraction: 0.0,
            },
        ];
        let (w, i) = minus90_crossing(&pts).unwrap();
        assert_eq!(i, 0);
        assert!((w - 200.0).abs() < 1e-9);
        let mut wrapped = [
            pts[0],
            BodePoint {
                phase_deg: 170.0,
                ..pts[1]
            },
        ];
        unwrap_phases(&mut wrapped);
        assert!((wrapped[1].phase_deg + 190.0).abs() < 1e-12);
        assert_eq!(
            log_space(1.0, 100.0, 3),
            vec![1.0, 10.000000000000002, 100.00000000000004]
        );
    }
}
