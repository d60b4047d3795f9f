//! The physical and numerical limits a cylinder is checked against: when it is built
//! ([`CylinderConfig::build_plant`](super::CylinderConfig::build_plant)) and while it runs
//! (every RK4 step). Listed with their reasons in `docs/cli.md`, "Limits on inputs".

use dh_core::error::{round_significant, DhError, Number, Result};
use dh_core::{CylinderGeometry, DfcuTable, FrictionModel, LoadModel, Path, PerPath};

use super::CylinderConfig;

/// The largest magnitude of a configured pressure (supply, tank, cavitation floor, initial
/// chamber pressures), Pa: 1 GPa, about ten times the highest supply pressures of
/// industrial hydraulics and near the oil's own bulk modulus.
pub const MAX_PRESSURE: f64 = 1e9;

/// The largest `h |lambda|` accepted for the RK4 step `h` and the fastest eigenvalue
/// estimate `|lambda|` of the linearised plant: well inside RK4's stability region, whose
/// smallest radius in the left half-plane is about 2.6. The margin is for the estimate (a
/// linearisation, while the flow law, the cavitation floor and the end stops are not
/// linear) and for the friction held in the same step: a 0.5 g piston at 1.5 ran away to
/// 7700 m/s. The paper's plant is at 0.002.
pub const MAX_STEP_EIGENVALUE: f64 = 1.0;

/// The largest `h c / m` accepted for the RK4 step `h`, the friction law's steepest slope
/// `c = |dF/dv|` (N s/m, [`CylinderLimits::friction_slope_n_s_per_m`]) and the mass `m`:
/// the rate at which friction alone brings the piston to rest. Beyond it RK4 does not
/// resolve the friction near rest and a run's numbers go wrong without a sign: with the
/// paper's friction (7.0e6 N s/m at rest) and 25 us steps, the max tracking error of a
/// 125-kg run (1.4) equals the converged one to five digits, a 90-kg run (1.94) is 11 %
/// off, a 5-kg run (35) 33 %, and a 10-g piston against 10 kN of Coulomb friction (5e5)
/// reported 489 % efficiency. The paper's plant is at 0.70 (250 kg), 0.35 (500 kg).
pub const MAX_STEP_FRICTION: f64 = 1.5;

/// How many times the largest force the cylinder can exert a load may reach (at x = 0,
/// the initial position and the stroke, at rest): enough for a load that the end stops
/// must hold, while a larger one would only drive the model to its runtime limits.
pub const MAX_LOAD_FACTOR: f64 = 100.0;

/// While running, a chamber pressure more than this many supply spans (supply minus the
/// cavitation floor) above the supply stops the run: no valve can produce it, and a load
/// within [`MAX_LOAD_FACTOR`] holds the piston with less than 140 spans (the load over
/// the annulus area); an unstable integration, which grows without bound, crosses it
/// within a few steps.
pub const RUN_PRESSURE_SPANS: f64 = 1000.0;

/// While running, a piston position more than this many strokes outside `[0, stroke]`
/// within one step (before the end stop clamps it) stops the run: the velocity that moves
/// it so far in one step is no physical one.
pub const RUN_POSITION_STROKES: f64 = 1.0;

/// What the plant's parameters imply, computed once when it is built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CylinderLimits {
    /// The fastest the valve can drive the piston (m/s): the largest flow of any DFCU with
    /// every valve open, from the supply to the tank pressure, over the area of its
    /// chamber. An initial velocity above it is refused.
    pub speed_m_per_s: f64,
    /// The largest force magnitude the cylinder can exert (N): the supply span times the
    /// piston area.
    pub force_n: f64,
    /// Chamber pressures above this (Pa) stop a run: supply + [`RUN_PRESSURE_SPANS`] x
    /// (supply - cavitation floor).
    pub run_pressure_pa: f64,
    /// The fastest eigenvalue estimate of the linearised plant (1/s): the hydraulic
    /// natural frequency plus the fastest pressure rate, at the end of the stroke where
    /// they are largest.
    pub eigenvalue_per_s: f64,
    /// Its hydraulic natural frequency part (rad/s).
    pub natural_frequency_rad_per_s: f64,
    /// Its pressure rate part (1/s): bulk modulus x flow gain / chamber volume.
    pub pressure_rate_per_s: f64,
    /// The largest square of the hydraulic natural frequency over the stroke, also for a
    /// blocked plant (1/s^2).
    pub omega_squared_per_s2: f64,
    /// The largest pressure rate over the stroke (1/s).
    pub max_pressure_rate_per_s: f64,
    /// The speed the oil's elasticity can give the mass (m/s): twice that of both
    /// chambers, at their largest, compressed by the supply span and their energy
    /// `V span^2 / (2 B)` all turned into the mass's kinetic energy, `2 span sqrt(V / (B m))`
    /// (twice: a step of the span's force on the hydraulic spring overshoots to twice its
    /// static compression; the floor and the supply keep switching from pumping it up
    /// further).
    pub elastic_speed_m_per_s: f64,
    /// The speed the load can give the mass over the stroke (m/s): its largest force (at
    /// rest at x = 0, the initial position and the stroke) over the whole stroke,
    /// `sqrt(2 F stroke / m)`.
    pub load_speed_m_per_s: f64,
    /// The friction law's steepest slope `|dF/dv|` (N s/m) found at rest and at the speeds
    /// `+-10^k` m/s (k = -6 ..= 1) and `+-speed_m_per_s` (central differences; one of finite
    /// forces that overflows is infinite); 0 for a blocked rod, which friction does not move.
    pub friction_slope_n_s_per_m: f64,
    /// The speed (m/s) of that slope.
    pub friction_slope_speed_m_per_s: f64,
}

/// Every valve of a DFCU open (the largest code).
fn all_open(table: &DfcuTable) -> u64 {
    let n = table.elements.len();
    if n >= 64 {
        u64::MAX
    } else {
        (1u64 << n) - 1
    }
}

impl CylinderLimits {
    /// The limits of `config` on `geometry` with the valve `tables` (validated).
    pub fn of(
        config: &CylinderConfig,
        geometry: &CylinderGeometry,
        tables: &PerPath<DfcuTable>,
    ) -> Self {
        let (supply, tank) = (config.supply_pressure, config.tank_pressure);
        let floor = config.cavitation_pressure.min(tank);
        let span = supply - floor;
        let full = PerPath::from_fn(|p| {
            let t = tables.get(p);
            t.code_flow(all_open(t), supply, tank)
        });
        let (area_a, area_b) = (geometry.area_a(), geometry.area_b());
        let speed = [
            (Path::PA, area_a),
            (Path::AT, area_a),
            (Path::PB, area_b),
            (Path::BT, area_b),
        ]
        .iter()
        .map(|&(p, a)| full.get(p) / a)
        .fold(0.0, f64::max);
        // Secant flow gains (m^3/s per Pa) of each chamber's two DFCUs over the span.
        let supply_span = supply - tank;
        let gain_a = (full.pa + full.at) / supply_span;
        let gain_b = (full.pb + full.bt) / supply_span;
        let b = config.bulk_modulus;
        let m = config.mass;
        let stroke = geometry.stroke;
        let load_stiffness = secant_stiffness(config.load.as_ref(), stroke);
        let mut worst = (0.0, 0.0, 0.0);
        let mut omega_squared: f64 = 0.0;
        let mut max_rate: f64 = 0.0;
        for x in [0.0, stroke] {
            let va = geometry.volume(dh_core::Chamber::A, x);
            let vb = geometry.volume(dh_core::Chamber::B, x);
            let w2 = (b / m) * (area_a * area_a / va + area_b * area_b / vb) + load_stiffness / m;
            omega_squared = omega_squared.max(w2);
            let omega = if config.blocked { 0.0 } else { w2.sqrt() };
            let rate = b * (gain_a / va).max(gain_b / vb);
            max_rate = max_rate.max(rate);
            // A NaN (an overflowed area) is kept, and refused by `check`.
            let sum = omega + rate;
            if sum.is_nan() || sum > worst.0 {
                worst = (sum, omega, rate);
            }
        }
        let volumes =
            geometry.dead_volume_a + geometry.dead_volume_b + (area_a + area_b) * geometry.stroke;
        let load = [0.0, config.initial_position, stroke]
            .iter()
            .map(|&x| config.load.force(0.0, x, 0.0).abs())
            .fold(0.0, f64::max);
        let (friction_slope, friction_speed) = if config.blocked {
            (0.0, 0.0)
        } else {
            steepest_friction(config.friction.as_ref(), speed)
        };
        Self {
            friction_slope_n_s_per_m: friction_slope,
            friction_slope_speed_m_per_s: friction_speed,
            speed_m_per_s: speed,
            elastic_speed_m_per_s: 2.0 * span * (volumes / (b * m)).sqrt(),
            load_speed_m_per_s: (2.0 * load * stroke / m).sqrt(),
            force_n: span * area_a.max(area_b),
            run_pressure_pa: supply + RUN_PRESSURE_SPANS * span,
            eigenvalue_per_s: worst.0,
            natural_frequency_rad_per_s: worst.1,
            pressure_rate_per_s: worst.2,
            omega_squared_per_s2: omega_squared,
            max_pressure_rate_per_s: max_rate,
        }
    }

    /// A bound on the piston speed (m/s) for a plant that stays within these limits: what
    /// the valve, the oil's elasticity and the load can each give the mass, summed. Not a
    /// check of the plant's; the bound the mutation property test holds runs to
    /// (docs/testing.md).
    pub fn speed_bound_m_per_s(&self) -> f64 {
        self.speed_m_per_s + self.elastic_speed_m_per_s + self.load_speed_m_per_s
    }

    /// Checks `config` against the limits: the initial velocity, the load and the RK4
    /// step. Errors name the field (`initial_velocity`, `load`, `integration_step`) and, in
    /// the reason, the parameters behind the limit.
    pub fn check(&self, config: &CylinderConfig, geometry: &CylinderGeometry) -> Result<()> {
        let v0 = config.initial_velocity;
        if v0.abs() > self.speed_m_per_s {
            return Err(DhError::InvalidParameter {
                field: "initial_velocity".to_owned(),
                value: v0,
                reason: format!(
                    "its magnitude must not exceed {} m/s, the fastest the valve can drive the \
                     piston (every valve of a DFCU open from supply_pressure to tank_pressure, \
                     over its chamber's area)",
                    Number(self.speed_m_per_s)
                ),
            });
        }
        let cap = MAX_LOAD_FACTOR * self.force_n;
        for x in [0.0, config.initial_position, geometry.stroke] {
            let f = config.load.force(0.0, x, 0.0);
            if !(f.is_finite() && f.abs() <= cap) {
                return Err(DhError::InvalidParameter {
                    field: "load".to_owned(),
                    value: f,
                    reason: format!(
                        "the load force at x = {} m must be finite and at most {} N in \
                         magnitude, {MAX_LOAD_FACTOR} x the largest force the cylinder can \
                         exert ({} N: (supply_pressure - cavitation_pressure) x the piston \
                         area)",
                        Number(x),
                        Number(cap),
                        Number(self.force_n)
                    ),
                });
            }
        }
        if !config.blocked {
            if let Some((v, f)) = non_finite_friction(config.friction.as_ref(), self.speed_m_per_s)
            {
                return Err(DhError::InvalidParameter {
                    field: "friction".to_owned(),
                    value: f,
                    reason: format!(
                        "the friction force at {} m/s must be finite (a friction law's force \
                         is finite at every finite speed; checked at rest, at +-1 um/s ... \
                         +-10 m/s by decades and at the valve's top speed){}",
                        Number(v),
                        if v.abs() > 10.5 && self.speed_m_per_s > 10.5 {
                            format!(
                                "; {} m/s is the valve's top speed (every valve of a DFCU \
                                 open from supply_pressure to tank_pressure, over its \
                                 chamber's area): if the valve should not be that fast, \
                                 check its flows (`valve.*.unit.nominal_flow_l_per_min`, \
                                 ...)",
                                Number(self.speed_m_per_s)
                            )
                        } else {
                            String::new()
                        }
                    ),
                });
            }
        }
        let h = config.integration_step;
        let longest = self.longest_step(config.mass);
        let advice = if longest > 0.0 {
            format!("use integration_step <= {} s", Number(longest))
        } else {
            "no integration step is short enough".to_owned()
        };
        let z = h * self.eigenvalue_per_s;
        if z.is_nan() || z > MAX_STEP_EIGENVALUE {
            return Err(DhError::InvalidParameter {
                field: "integration_step".to_owned(),
                value: h,
                reason: format!(
                    "too long for the plant's fastest dynamics, so RK4 would be unstable: the \
                     hydraulic natural frequency {} rad/s plus the pressure rate {} 1/s (from \
                     the cylinder's areas and dead volumes, bulk_modulus, mass, the load and \
                     the valve's flow at supply_pressure) times the step is {}, above \
                     {MAX_STEP_EIGENVALUE}; {advice}{} check those parameters",
                    Number(sig3(self.natural_frequency_rad_per_s)),
                    Number(sig3(self.pressure_rate_per_s)),
                    Number(sig3(z)),
                    if longest > 0.0 { ", or" } else { ":" },
                ),
            });
        }
        let z = h * self.friction_slope_n_s_per_m / config.mass;
        if z.is_nan() || z > MAX_STEP_FRICTION {
            return Err(DhError::InvalidParameter {
                field: "integration_step".to_owned(),
                value: h,
                reason: format!(
                    "too long for the friction law, so RK4 would not resolve it near rest and \
                     the run's numbers would be wrong: its steepest slope {} N s/m (at {} m/s) \
                     over the mass {} kg, times the step, is {}, above {MAX_STEP_FRICTION}; \
                     {advice}{} a larger mass, or a friction law with a gentler slope (e.g. a \
                     smaller tanh gain; `blocked = true` holds the rod)",
                    Number(sig3(self.friction_slope_n_s_per_m)),
                    Number(self.friction_slope_speed_m_per_s),
                    Number(config.mass),
                    Number(sig3(z)),
                    if longest > 0.0 { "," } else { ": use" },
                ),
            });
        }
        Ok(())
    }

    /// Whether the step `h` passes both step checks for the mass `m`.
    fn step_passes(&self, h: f64, m: f64) -> bool {
        let eig = h * self.eigenvalue_per_s;
        let fric = h * self.friction_slope_n_s_per_m / m;
        eig <= MAX_STEP_EIGENVALUE && fric <= MAX_STEP_FRICTION
    }

    /// The longest step of three significant digits that passes both step checks for the
    /// mass `m` (the one an error suggests); 0 if none does (an overflowed eigenvalue or
    /// slope).
    fn longest_step(&self, m: f64) -> f64 {
        let bound = (MAX_STEP_EIGENVALUE / self.eigenvalue_per_s)
            .min(MAX_STEP_FRICTION * m / self.friction_slope_n_s_per_m);
        let mut h = sig3_down(bound);
        // The rounding of `sig3_down` and of the products may put a boundary value just
        // beyond a limit: step down by a unit of the third digit until it passes.
        for _ in 0..4 {
            if !(h > 0.0 && h.is_finite()) || self.step_passes(h, m) {
                break;
            }
            h = sig3_down(h * (1.0 - 1e-3));
        }
        if h > 0.0 && h.is_finite() && self.step_passes(h, m) {
            h
        } else {
            0.0
        }
    }
}

/// The steepest slope `|dF/dv|` (N s/m) of `friction` at rest, at `+-10^k` m/s
/// (k = -6 ..= 1) and at `+-top` m/s, and the speed where it is (the first of equal ones).
/// A difference of finite forces that overflows is an infinite slope; one of a non-finite
/// force counts as 0 (refused by `check` as a non-finite force).
fn steepest_friction(friction: &dyn FrictionModel, top: f64) -> (f64, f64) {
    sampled_speeds(top).fold((0.0, 0.0), |(slope, at), v| {
        let d = super::model::slope_half_width(v);
        let (hi, lo) = (friction.force(v + d), friction.force(v - d));
        let s = if hi.is_finite() && lo.is_finite() {
            ((hi - lo) / (2.0 * d)).abs()
        } else {
            0.0
        };
        if s > slope {
            (s, v)
        } else {
            (slope, at)
        }
    })
}

/// The speeds (m/s) the friction law is checked at: rest, `+-10^k` (k = -6 ..= 1), `+-top`.
fn sampled_speeds(top: f64) -> impl Iterator<Item = f64> {
    std::iter::once(0.0)
        .chain((-6..=1).map(|k| 10f64.powi(k)))
        .chain(std::iter::once(top))
        .flat_map(|v| [v, -v])
}

/// The first speed of [`sampled_speeds`], or of the central differences around them,
/// where `friction`'s force is not finite, with that force.
fn non_finite_friction(friction: &dyn FrictionModel, top: f64) -> Option<(f64, f64)> {
    sampled_speeds(top).find_map(|v| {
        let d = super::model::slope_half_width(v);
        [v, v - d, v + d]
            .into_iter()
            .map(|u| (u, friction.force(u)))
            .find(|(_, f)| !f.is_finite())
    })
}

/// The secant stiffness (N/m) of `load` over the stroke at rest, t = 0.
fn secant_stiffness(load: &dyn LoadModel, stroke: f64) -> f64 {
    let k = (load.force(0.0, stroke, 0.0) - load.force(0.0, 0.0, 0.0)).abs() / stroke;
    if k.is_finite() {
        k
    } else {
        0.0
    }
}

/// `x` rounded to 3 significant digits (for messages).
fn sig3(x: f64) -> f64 {
    round_significant(x, 3)
}

/// `x` rounded down to 3 significant digits (a step that passes), through the decimal
/// text so that it prints as such (`1.86e-302`, not `1.869999999999999e-302`). Zero,
/// negative and non-finite values are returned as they are.
fn sig3_down(x: f64) -> f64 {
    if !(x > 0.0 && x.is_finite()) {
        return x;
    }
    let text = format!("{x:.2e}");
    let nearest: f64 = text.parse().unwrap_or(x);
    if nearest <= x {
        return nearest;
    }
    // One unit of the third digit down: 1.87e-302 to 1.86e-302, 1.00e5 to 9.99e4.
    let Some((mantissa, exponent)) = text.split_once('e') else {
        return x;
    };
    let (Ok(mantissa), Ok(exponent)) = (mantissa.parse::<f64>(), exponent.parse::<i32>()) else {
        return x;
    };
    let digits = (mantissa * 100.0).round() as i64;
    let (digits, exponent) = if digits > 100 {
        (digits - 1, exponent)
    } else {
        (999, exponent - 1)
    };
    format!("{}.{:02}e{exponent}", digits / 100, digits % 100)
        .parse()
        .unwrap_or(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_digits_print_tidily() {
        assert_eq!(sig3(2.000_000_000_000_000_9e304), 2e304);
        assert_eq!(
            format!("{}", Number(sig3(2.000_000_000_000_000_9e304))),
            "2e304"
        );
        assert_eq!(sig3(7.000_1e6), 7e6);
        assert_eq!(sig3(0.001_234_56), 0.001_23);
        assert_eq!(sig3(-1.2345), -1.23);
        assert_eq!(sig3(0.0), 0.0);
        assert!(sig3(f64::NAN).is_nan());
        assert_eq!(sig3(f64::INFINITY), f64::INFINITY);
    }

    #[test]
    fn three_digits_down_never_exceed_the_value() {
        assert_eq!(sig3_down(1.869_999_999_999_999e-302), 1.86e-302);
        assert_eq!(sig3_down(1.87e-302), 1.87e-302);
        assert_eq!(sig3_down(2.1428e-5), 2.14e-5);
        assert_eq!(sig3_down(1.0e5 - 1e-9), 9.99e4);
        assert_eq!(sig3_down(0.0), 0.0);
        assert_eq!(sig3_down(f64::INFINITY), f64::INFINITY);
        for k in 0..2000 {
            let x = 1.234_567e-7 * 1.013_f64.powi(k);
            let d = sig3_down(x);
            assert!(d <= x && d > x * 0.99, "{x} -> {d}");
            assert_eq!(
                format!("{:.2e}", d).parse::<f64>().unwrap(),
                d,
                "{x} -> {d}"
            );
        }
    }
}
