//! The orifice flow law of the on/off valves (eq 2): a generalised turbulent orifice with
//! cavitation choking.
//!
//! For a valve of coefficient `K`, exponent `x` and choking ratio `b` between ports X and Y:
//!
//! ```text
//! pX >= pY:  Q =  K (pX - pY)^x        if pY >  b pX,   else  K ((1 - b) pX)^x   (choked)
//! pY >  pX:  Q = -K (pY - pX)^x        if pX >  b pY,   else -K ((1 - b) pY)^x   (choked)
//! ```
//!
//! The law is zero at equal pressures, antisymmetric in (pX, pY), non-decreasing in pX and
//! continuous at the choking boundary. Pressures below zero are treated as zero (a chamber
//! cannot pull oil below cavitation), so the law never takes a fractional power of a
//! negative number.
//!
//! ## Reference
//! Linjama, Huova, Huhtala (2016), eq 2.

use serde::{Deserialize, Serialize};

use crate::error::{check_range, Result};

/// The exponent and choking ratio shared by a class of valves. Flows of valves of one class
/// differ only by their coefficient `K`, so a search evaluates the law once per class.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlowClass {
    /// Flow exponent `x` in (0, 1]. Paper: 0.53.
    pub exponent: f64,
    /// Choking ratio `b` in [0, 1). Paper: 0.3.
    pub choke_ratio: f64,
}

impl FlowClass {
    /// The paper's miniature valves: x = 0.53, b = 0.3.
    pub const PAPER: FlowClass = FlowClass {
        exponent: 0.53,
        choke_ratio: 0.3,
    };

    /// Checks `exponent` in (0, 1] and `choke_ratio` in [0, 1).
    pub fn validate(&self) -> Result<()> {
        if self.exponent.is_nan() || self.exponent <= 0.0 || self.exponent > 1.0 {
            return Err(crate::DhError::InvalidParameter {
                field: "exponent".to_owned(),
                value: self.exponent,
                reason: "must lie in (0, 1]".to_owned(),
            });
        }
        check_range("choke_ratio", self.choke_ratio, 0.0, 1.0, false)
    }

    /// Flow of a unit-coefficient valve (K = 1) from port X at `p_x` to port Y at `p_y`
    /// (positive from X to Y). Multiply by `K` for the valve's flow in m^3/s.
    #[inline]
    pub fn unit_flow(&self, p_x: f64, p_y: f64) -> f64 {
        self.law(p_x, p_y, |dp| pow(dp, self.exponent))
    }

    /// [`unit_flow`](Self::unit_flow) with the fractional power taken by `power` (a
    /// [`FastPower`] of this class's exponent) instead of the libm `pow`: the opt-in fast
    /// flow law ([`FlowLaw::Fast`]), within [`FastPower::MAX_RELATIVE_ERROR`] of the exact
    /// law (the choking and the signs are the same; only the power differs).
    #[inline]
    pub fn unit_flow_fast(&self, power: &FastPower, p_x: f64, p_y: f64) -> f64 {
        self.law(p_x, p_y, |dp| power.pow(dp))
    }

    /// Eq 2 for a unit coefficient with the power `dp^x` taken by `power` (for `dp >= 0`).
    #[inline(always)]
    fn law(&self, p_x: f64, p_y: f64, power: impl Fn(f64) -> f64) -> f64 {
        let piece = self.piece(p_x, p_y);
        if piece.forward {
            power(piece.base)
        } else {
            -power(piece.base)
        }
    }

    /// The smooth piece of eq 2 holding `(p_x, p_y)`: the base `dp` of the power, the
    /// direction, and the derivatives of the base in each port's (clamped) pressure.
    #[inline(always)]
    fn piece(&self, p_x: f64, p_y: f64) -> Piece {
        let px = p_x.max(0.0);
        let py = p_y.max(0.0);
        let b = self.choke_ratio;
        if px >= py {
            if py > b * px {
                Piece::new(px - py, true, 1.0, -1.0)
            } else {
                Piece::new((1.0 - b) * px, true, 1.0 - b, 0.0)
            }
        } else if px > b * py {
            Piece::new(py - px, false, -1.0, 1.0)
        } else {
            Piece::new((1.0 - b) * py, false, 0.0, 1.0 - b)
        }
    }

    /// [`unit_flow`](Self::unit_flow) (bit for bit) and its partial derivatives
    /// `(u, du/dp_x, du/dp_y)`, each port's derivative that of the smooth piece of the law
    /// holding the point: `d/dp dp^x = x dp^x / dp`, zero for a port whose pressure does
    /// not enter (choked, or below zero). The law is smooth, with one sign of curvature,
    /// between its [`kinks`](Self::kinks); at a kink the derivative given is that of one
    /// of the two pieces meeting there (infinite for `x < 1` at equal pressures).
    #[inline]
    pub fn unit_flow_with_slopes(&self, p_x: f64, p_y: f64) -> (f64, f64, f64) {
        let piece = self.piece(p_x, p_y);
        let u = pow(piece.base, self.exponent);
        // d/d(base) of base^x, from the value.
        let slope = if piece.base > 0.0 {
            self.exponent * u / piece.base
        } else if self.exponent == 1.0 {
            1.0
        } else {
            f64::INFINITY
        };
        let (u, slope) = if piece.forward {
            (u, slope)
        } else {
            (-u, -slope)
        };
        // A port whose pressure does not enter (choked, or below zero) has no slope, even
        // where the slope of the power is infinite.
        let d = |d_base: f64, p: f64| {
            if d_base == 0.0 || p < 0.0 {
                0.0
            } else {
                slope * d_base
            }
        };
        (u, d(piece.d_x, p_x), d(piece.d_y, p_y))
    }

    /// The pressures of one port at which the law, with the other port held at `fixed`,
    /// is not smooth: `[0, b q, q, q / b]` with `q = max(fixed, 0)` (the floor at zero,
    /// the choking boundary of reverse flow, equal pressures, the choking boundary of
    /// forward flow; the same for either port, the law being antisymmetric). `q / b` is
    /// infinite for `b = 0`. Between consecutive kinks the law is smooth in the varying
    /// port's pressure with one sign of curvature, whichever port varies: concave where the
    /// flow is positive (X to Y), convex where it is negative; constant where the varying
    /// port is below zero, or downstream of a choked flow.
    pub fn kinks(&self, fixed: f64) -> [f64; 4] {
        let q = fixed.max(0.0);
        let b = self.choke_ratio;
        let forward_choke = if b > 0.0 { q / b } else { f64::INFINITY };
        [0.0, b * q, q, forward_choke]
    }

    /// Coefficient `K` of a valve of this class that passes `flow` (m^3/s) at the unchoked
    /// pressure difference `pressure_drop` (Pa): `K = Q / dp^x`.
    pub fn coefficient_for(&self, flow: f64, pressure_drop: f64) -> f64 {
        flow / pressure_drop.powf(self.exponent)
    }
}

#[inline]
fn pow(base: f64, exponent: f64) -> f64 {
    if base <= 0.0 {
        0.0
    } else if exponent == 0.5 {
        base.sqrt()
    } else if exponent == 1.0 {
        base
    } else {
        base.powf(exponent)
    }
}

/// Flow (m^3/s) of one valve of coefficient `k` and class `class` from X to Y.
#[inline]
pub fn orifice_flow(k: f64, class: &FlowClass, p_x: f64, p_y: f64) -> f64 {
    k * class.unit_flow(p_x, p_y)
}

/// One smooth piece of eq 2 ([`FlowClass::piece`]): the flow is `base^x`, from X to Y if
/// `forward` (else its negative), and `d_x`, `d_y` are `d base / d p_x` and `d base / d p_y`.
#[derive(Debug, Clone, Copy)]
struct Piece {
    base: f64,
    forward: bool,
    d_x: f64,
    d_y: f64,
}

impl Piece {
    #[inline(always)]
    fn new(base: f64, forward: bool, d_x: f64, d_y: f64) -> Self {
        Self {
            base,
            forward,
            d_x,
            d_y,
        }
    }
}

/// How a plant evaluates the fractional power of the flow law (eq 2): a scenario choice
/// (`plant.flow_law`), exact by default.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", try_from = "String")]
pub enum FlowLaw {
    /// The libm `pow` ([`FlowClass::unit_flow`]): the reference results, bit for bit.
    #[default]
    Exact,
    /// A table-and-polynomial power ([`FastPower`], [`FlowClass::unit_flow_fast`]) within a
    /// relative error of [`FastPower::MAX_RELATIVE_ERROR`] of the exact law, several times
    /// cheaper than `pow`. Results differ from the exact run's in the last bits of each flow,
    /// and so slightly over a run (measured in `docs/PERFORMANCE.md`).
    Fast,
}

/// A flow law is written as its name alone (`"exact"`, `"fast"`): any other value, a number
/// or a table, is refused with the names it may take.
impl TryFrom<String> for FlowLaw {
    type Error = String;

    fn try_from(name: String) -> Result<Self, String> {
        match name.as_str() {
            "exact" => Ok(FlowLaw::Exact),
            "fast" => Ok(FlowLaw::Fast),
            _ => Err(format!(
                "unknown variant `{name}`, expected `exact` or `fast`"
            )),
        }
    }
}

/// Bits of the mantissa that index [`FastPower`]'s table of `m_j^x`.
const FAST_BITS: u32 = 8;
/// Entries of that table.
const FAST_ENTRIES: usize = 1 << FAST_BITS;
/// Degree of the binomial polynomial of `(1 + r)^x`.
const FAST_DEGREE: usize = 5;

/// A fast `base^x` for one exponent `x` in (0, 1], for the opt-in fast flow law
/// ([`FlowLaw::Fast`]).
///
/// A finite normal `base = 2^e m` (`m` in [1, 2)) is split by its exponent and the top
/// 8 bits `j` of its mantissa: `m = m_j (1 + r)` with `m_j` the midpoint of the j-th of 256
/// equal parts of [1, 2), so `|r| <= 2^-9`, and
///
/// ```text
/// base^x = (2^e)^x  m_j^x  (1 + r)^x,   (1 + r)^x ~ sum_{k=0..5} C(x, k) r^k
/// ```
///
/// with `(2^e)^x` and `m_j^x` from tables made once by the libm `pow`. The error bound
/// ([`MAX_RELATIVE_ERROR`](Self::MAX_RELATIVE_ERROR)): the binomial series' terms are at
/// most `x/k |r|^k` (`|C(x, k)| <= x/k` for x in (0, 1]), so the truncation after k = 5 is
/// below `x/6 2^-54 / (1 - 2^-9) < 5e-18`; the two table entries (libm `pow`, within
/// 1 ulp each) add at most `2 * 2^-52`, the two products `2 * 2^-53`, the polynomial's
/// roundings (the last addition `2^-53`, the rest scaled by `|r| <= 2^-9`) under
/// `1.1 * 2^-53`, and `r` itself (the exact difference `m - m_j` times a rounded
/// `1 / m_j`, relative error below `2^-52`) changes the result by under
/// `x |r| 2^-52 < 2^-61`. In all under `5.2 * 2^-53 < 6e-16` of `base^x`, within 1 ulp of
/// the libm `pow` itself: `MAX_RELATIVE_ERROR` (1e-15) against libm holds with a margin.
/// Zero, negative, subnormal and non-finite bases, and the exponents 0.5 and 1 (a square
/// root, the identity), are taken as the exact law takes them.
///
/// ```
/// use dh_core::flow::FastPower;
///
/// let p = FastPower::new(0.53);
/// let (fast, exact) = (p.pow(3.5e6), 3.5e6f64.powf(0.53));
/// assert!(((fast - exact) / exact).abs() <= FastPower::MAX_RELATIVE_ERROR);
/// assert_eq!(p.pow(0.0), 0.0);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct FastPower {
    exponent: f64,
    /// The exponent is one the exact law takes without `pow` (0.5, 1): take it so.
    exact: bool,
    /// `(2^e)^x` by biased exponent (index 1 ..= 2046; 0 and 2047 unused).
    scale: Box<[f64; 2048]>,
    /// By mantissa part `j`: `m_j^x`, `m_j` and `1 / m_j`.
    parts: Box<[[f64; 3]; FAST_ENTRIES]>,
    /// `C(x, k)` for k = 1 ..= 5.
    binomial: [f64; FAST_DEGREE],
}

impl FastPower {
    /// The bound on `|fast - pow| / pow` against the libm `pow` for any positive finite
    /// base (derived in the type's doc, checked by its tests).
    pub const MAX_RELATIVE_ERROR: f64 = 1e-15;

    /// The tables for `base^exponent`, `exponent` in (0, 1] (as [`FlowClass::validate`]
    /// checks); made once (about 22 kB), never in a step.
    pub fn new(exponent: f64) -> Self {
        let mut scale = Box::new([0.0; 2048]);
        for (b, s) in scale.iter_mut().enumerate().take(2047).skip(1) {
            *s = f64::from_bits((b as u64) << 52).powf(exponent);
        }
        let mut parts = Box::new([[0.0; 3]; FAST_ENTRIES]);
        for (j, part) in parts.iter_mut().enumerate() {
            let m = 1.0 + (j as f64 + 0.5) / FAST_ENTRIES as f64;
            *part = [m.powf(exponent), m, 1.0 / m];
        }
        let mut binomial = [0.0; FAST_DEGREE];
        let mut c = 1.0;
        for (k, b) in binomial.iter_mut().enumerate() {
            c *= (exponent - k as f64) / (k as f64 + 1.0);
            *b = c;
        }
        Self {
            exponent,
            exact: exponent == 0.5 || exponent == 1.0,
            scale,
            parts,
            binomial,
        }
    }

    /// The exponent `x`.
    pub fn exponent(&self) -> f64 {
        self.exponent
    }

    /// `base^x` within [`MAX_RELATIVE_ERROR`](Self::MAX_RELATIVE_ERROR) of the libm `pow`;
    /// 0 for `base <= 0`, as the exact law.
    #[inline(always)]
    pub fn pow(&self, base: f64) -> f64 {
        let bits = base.to_bits();
        let biased = (bits >> 52) as usize;
        // Positive normal bases only (the sign bit makes `biased` exceed 2047): the rest,
        // and the exponents the exact law takes without `pow`, as the exact law.
        if biased.wrapping_sub(1) >= 2046 || self.exact {
            return pow(base, self.exponent);
        }
        let [part, midpoint, inverse] =
            self.parts[((bits >> (52 - FAST_BITS)) as usize) & (FAST_ENTRIES - 1)];
        let m = f64::from_bits((bits & ((1 << 52) - 1)) | (1023 << 52));
        let r = (m - midpoint) * inverse;
        let c = &self.binomial;
        let series = 1.0 + r * (c[0] + r * (c[1] + r * (c[2] + r * (c[3] + r * c[4]))));
        self.scale[biased & 2047] * part * series
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Within;
    use crate::units::{lpm, mpa};

    #[test]
    fn paper_valve_passes_nominal_flow() {
        let c = FlowClass::PAPER;
        let k = c.coefficient_for(lpm(1.3), mpa(3.5));
        // Unchoked at 10 -> 6.5 MPa (6.5 > 0.3 * 10).
        let q = orifice_flow(k, &c, mpa(10.0), mpa(6.5));
        assert!((q - lpm(1.3)).abs() < 1e-12, "{q}");
    }

    #[test]
    fn choking_is_continuous_and_tank_flow_is_choked() {
        let c = FlowClass::PAPER;
        let px = mpa(5.0);
        let at = c.choke_ratio * px;
        let below = c.unit_flow(px, at * (1.0 - 1e-12));
        let above = c.unit_flow(px, at * (1.0 + 1e-12));
        assert!((below - above).abs() / below < 1e-9);
        let to_tank = c.unit_flow(px, 0.0);
        assert!((to_tank - (0.7 * px).powf(0.53)).abs() < 1e-9);
    }

    #[test]
    fn slopes_are_those_of_the_law_between_its_kinks() {
        let classes = [
            FlowClass::PAPER,
            FlowClass {
                exponent: 0.5,
                choke_ratio: 0.0,
            },
            FlowClass {
                exponent: 1.0,
                choke_ratio: 0.5,
            },
        ];
        let mut p = 1.234e5;
        for c in classes {
            for fixed in [0.0, mpa(3.0), mpa(10.0)] {
                let kinks = c.kinks(fixed);
                for _ in 0..200 {
                    // A pseudo-random pressure in (-2, 40) MPa, away from the kinks.
                    p = (p * 7.77 + 3.3e6) % mpa(42.0);
                    let at = p - mpa(2.0);
                    if kinks.iter().any(|&z| (at - z).abs() < 1e3) {
                        continue;
                    }
                    let h = 1.0;
                    for varying_x in [true, false] {
                        let f = |q: f64| {
                            if varying_x {
                                c.unit_flow(q, fixed)
                            } else {
                                c.unit_flow(fixed, q)
                            }
                        };
                        let (u, d_x, d_y) = if varying_x {
                            c.unit_flow_with_slopes(at, fixed)
                        } else {
                            c.unit_flow_with_slopes(fixed, at)
                        };
                        assert_eq!(u.to_bits(), f(at).to_bits());
                        let d = if varying_x { d_x } else { d_y };
                        let fd = (f(at + h) - f(at - h)) / (2.0 * h);
                        assert!(
                            (fd - d).abs() <= 1e-6 * d.abs().max(1e-6),
                            "{c:?} fixed {fixed} at {at}: {d} vs {fd}"
                        );
                        // Concave where the flow is positive, convex where negative.
                        let second = f(at + 1e2) + f(at - 1e2) - 2.0 * u;
                        let tol = 1e-9 * u.abs().max(1.0);
                        assert!(
                            if u > 0.0 {
                                second <= tol
                            } else {
                                second >= -tol
                            },
                            "{c:?} fixed {fixed} at {at}: u {u}, second difference {second}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn negative_pressures_are_safe() {
        let c = FlowClass::PAPER;
        assert!(c.unit_flow(-1e5, -2e5).is_finite());
        assert_eq!(c.unit_flow(-1e5, -2e5), 0.0);
        assert!(c.unit_flow(mpa(10.0), -1e6) > 0.0);
    }

    #[test]
    fn fast_power_is_within_its_bound() {
        // Dense over the pressures of a run (1 Pa to 1 GPa) and sparse over the whole
        // normal range, for the paper's exponent and others.
        for x in [0.53, 0.5, 0.6, 0.9, 1.0, 0.1] {
            let p = FastPower::new(x);
            let mut worst = 0.0f64;
            let mut check = |b: f64| {
                let exact = b.powf(x);
                let e = ((p.pow(b) - exact) / exact).abs();
                worst = worst.max(e);
            };
            let mut b = 1.0f64;
            while b < 1e9 {
                check(b);
                b *= 1.0 + 1.0 / 4096.0 + 1e-7;
            }
            for e in -1020..1020 {
                for k in 0..64 {
                    check(2f64.powi(e) * (1.0 + k as f64 / 64.0 + 1e-9));
                }
            }
            eprintln!("x = {x}: largest relative error {worst:e}");
            assert!(worst <= FastPower::MAX_RELATIVE_ERROR, "x = {x}: {worst:e}");
        }
        let p = FastPower::new(0.53);
        for b in [0.0, -0.0, -1.0, f64::MIN_POSITIVE / 4.0] {
            assert_eq!(p.pow(b).to_bits(), pow(b, 0.53).to_bits(), "{b}");
        }
        assert!(p.pow(f64::NAN).is_nan());
        assert_eq!(p.pow(f64::INFINITY), f64::INFINITY);
    }

    #[test]
    fn fast_flow_law_chokes_as_the_exact_one() {
        let c = FlowClass::PAPER;
        let p = FastPower::new(c.exponent);
        for (px, py) in [
            (1e7, 6.5e6),
            (1e7, 1e6),
            (2e6, 9e6),
            (4e6, 0.0),
            (-1.0, 3e6),
            (5e6, 5e6),
        ] {
            let (fast, exact) = (c.unit_flow_fast(&p, px, py), c.unit_flow(px, py));
            assert!((fast - exact).abs() <= FastPower::MAX_RELATIVE_ERROR * exact.abs());
            assert_eq!(fast.signum(), exact.signum());
        }
    }

    #[test]
    fn validates_class() {
        assert!(FlowClass {
            exponent: 0.0,
            choke_ratio: 0.3
        }
        .validate()
        .within("v")
        .is_err());
        assert!(FlowClass {
            exponent: 1.2,
            choke_ratio: 0.3
        }
        .validate()
        .within("v")
        .is_err());
        assert!(FlowClass {
            exponent: 0.5,
            choke_ratio: 1.0
        }
        .validate()
        .within("v")
        .is_err());
        assert!(FlowClass {
            exponent: 1.0,
            choke_ratio: 0.0
        }
        .validate()
        .within("v")
        .is_ok());
    }
}
