//! The valve codings: equal-size (PNM), binary-coded (PCM) and custom lists of valves.

use serde::{Deserialize, Serialize};

use dh_core::error::{
    check_at_most_of, check_non_negative, check_positive, DhError, Number, Result, Within,
};
use dh_core::units::{lpm, mpa};
use dh_core::valve::all_codes;
use dh_core::{FlowClass, Valve, ValveElement};

/// One on/off valve as a user describes it: its capacity either as a flow coefficient or as
/// a nominal flow at a nominal pressure difference, its flow law and its timing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValveSpec {
    /// Flow coefficient `K` (m^3/s per Pa^exponent). Give this or the two nominal values.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flow_coefficient: Option<f64>,
    /// Nominal flow (l/min) at `nominal_pressure_drop_mpa`. Paper: 1.3.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nominal_flow_l_per_min: Option<f64>,
    /// Pressure difference (MPa) of the nominal flow. Paper: 3.5.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nominal_pressure_drop_mpa: Option<f64>,
    /// Flow exponent in (0, 1]. Paper: 0.53.
    pub exponent: f64,
    /// Cavitation choking ratio in [0, 1). Paper: 0.3.
    pub choke_ratio: f64,
    /// Delay from a command change to the start of the motion (s). Paper: 2.5e-3.
    pub delay: f64,
    /// Duration of the linear opening/closing motion (s). Paper: 1e-3.
    pub ramp: f64,
}

impl ValveSpec {
    /// The paper's miniature valve: 1.3 l/min at 3.5 MPa, x = 0.53, b = 0.3, 2.5 ms delay,
    /// 1 ms opening and closing.
    pub fn paper() -> Self {
        Self {
            flow_coefficient: None,
            nominal_flow_l_per_min: Some(1.3),
            nominal_pressure_drop_mpa: Some(3.5),
            exponent: 0.53,
            choke_ratio: 0.3,
            delay: 2.5e-3,
            ramp: 1e-3,
        }
    }

    /// The flow class (exponent and choking ratio), validated.
    pub fn class(&self) -> Result<FlowClass> {
        let class = FlowClass {
            exponent: self.exponent,
            choke_ratio: self.choke_ratio,
        };
        class.validate()?;
        Ok(class)
    }

    /// The flow coefficient `K` (m^3/s per Pa^exponent), validated.
    pub fn coefficient(&self) -> Result<f64> {
        let class = self.class()?;
        // Each way of giving K checks it.
        Ok(
            match (
                self.flow_coefficient,
                self.nominal_flow_l_per_min,
                self.nominal_pressure_drop_mpa,
            ) {
                (Some(k), None, None) => {
                    check_positive("flow_coefficient", k)?;
                    k
                }
                (None, Some(q), Some(dp)) => {
                    check_positive("nominal_flow_l_per_min", q)?;
                    check_positive("nominal_pressure_drop_mpa", dp)?;
                    let k = class.coefficient_for(lpm(q), mpa(dp));
                    if !(k.is_finite() && k > 0.0) {
                        // Finite, positive inputs whose K under- or overflows: name them, not
                        // the derived key the file does not have.
                        return Err(DhError::InvalidParameter {
                            field: "nominal_flow_l_per_min".to_owned(),
                            value: q,
                            reason: format!(
                                "with nominal_pressure_drop_mpa = {} and exponent = {} the flow \
                             coefficient K = Q / dp^exponent is {}: it must be finite and > 0",
                                Number(dp),
                                Number(self.exponent),
                                Number(k)
                            ),
                        });
                    }
                    k
                }
                _ => {
                    return Err(DhError::InvalidConfig {
                        field: String::new(),
                        reason: "give either `flow_coefficient` or both `nominal_flow_l_per_min` \
                             and `nominal_pressure_drop_mpa`"
                            .to_owned(),
                    })
                }
            },
        )
    }

    /// The valve element with coefficient `scale * K` and relative size `size`, validated.
    pub fn element(&self, scale: f64, size: f64) -> Result<ValveElement> {
        check_non_negative("delay", self.delay)?;
        check_non_negative("ramp", self.ramp)?;
        let e = ValveElement {
            flow_coefficient: scale * self.coefficient()?,
            class: self.class()?,
            size,
            delay: self.delay,
            ramp: self.ramp,
        };
        e.validate()?;
        Ok(e)
    }
}

impl Default for ValveSpec {
    fn default() -> Self {
        Self::paper()
    }
}

fn check_count(field: &str, count: usize) -> Result<()> {
    if count == 0 {
        return Err(DhError::InvalidParameter {
            field: field.to_owned(),
            value: 0.0,
            reason: "a DFCU needs at least one valve".to_owned(),
        });
    }
    check_at_most_of(field, "valves", count, dh_core::valve::MAX_VALVES)
}

/// Equal-size coding (PNM): `count` identical valves; the opening is the number of open
/// valves, so there are `count + 1` distinct openings (the first `k` valves open).
///
/// ```toml
/// type = "equal_size"
/// count = 16
/// [unit]
/// nominal_flow_l_per_min = 1.3
/// nominal_pressure_drop_mpa = 3.5
/// exponent = 0.53
/// choke_ratio = 0.3
/// delay = 0.0025
/// ramp = 0.001
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EqualSize {
    /// Number of valves. Paper: 16.
    pub count: usize,
    /// The valve, repeated.
    pub unit: ValveSpec,
}

impl EqualSize {
    /// The paper's DFCU: 16 equal miniature valves.
    pub fn paper() -> Self {
        Self {
            count: 16,
            unit: ValveSpec::paper(),
        }
    }
}

#[typetag::serde(name = "equal_size")]
impl Valve for EqualSize {
    fn elements(&self) -> Result<Vec<ValveElement>> {
        check_count("count", self.count)?;
        let e = self.unit.element(1.0, 1.0).within("unit")?;
        Ok(vec![e; self.count])
    }

    fn openings(&self) -> Result<Vec<u64>> {
        check_count("count", self.count)?;
        Ok((0..=self.count)
            .map(|k| if k == 64 { u64::MAX } else { (1u64 << k) - 1 })
            .collect())
    }
}

/// Binary coding (PCM): `bits` valves of sizes 1, 2, 4, ..., 2^(bits-1) times the unit
/// valve, so code `c` passes `c` times the unit valve's flow; 2^bits openings.
///
/// ```toml
/// type = "binary"
/// bits = 4
/// [unit]
/// nominal_flow_l_per_min = 1.3
/// nominal_pressure_drop_mpa = 3.5
/// exponent = 0.53
/// choke_ratio = 0.3
/// delay = 0.0025
/// ramp = 0.001
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Binary {
    /// Number of valves (bits). At most 20 can be tabulated.
    pub bits: usize,
    /// The smallest valve; valve `i` is `2^i` times it.
    pub unit: ValveSpec,
}

impl Binary {
    /// Our benchmark DFCU (not the paper's; `docs/model.md`, R13): 4 binary valves
    /// [1, 2, 4, 8] x the paper valve.
    pub fn paper_4bit() -> Self {
        Self {
            bits: 4,
            unit: ValveSpec::paper(),
        }
    }
}

#[typetag::serde(name = "binary")]
impl Valve for Binary {
    fn elements(&self) -> Result<Vec<ValveElement>> {
        check_count("bits", self.bits)?;
        (0..self.bits)
            .map(|i| {
                let w = (1u64 << i) as f64;
                self.unit.element(w, w).within("unit")
            })
            .collect()
    }

    /// Every code of `bits` bits; too many are refused naming `bits`, the key that sets
    /// them (a binary DFCU has no `openings`).
    fn openings(&self) -> Result<Vec<u64>> {
        check_count("bits", self.bits)?;
        all_codes(self.bits).map_err(|e| match e {
            DhError::TooLarge {
                count,
                limit,
                what,
                advice,
                ..
            } => DhError::TooLarge {
                field: "bits".to_owned(),
                what,
                advice,
                count,
                limit,
            },
            other => other,
        })
    }
}

/// One valve of a [`Custom`] DFCU: its spec and optionally its relative size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CustomValve {
    /// The valve.
    #[serde(flatten)]
    pub spec: ValveSpec,
    /// Relative size `b(i)` in the cost terms; default: `K / K_smallest`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub size: Option<f64>,
}

/// Any list of valves, each with its own capacity, flow law, timing and size (e.g.
/// Fibonacci sizes, or a faulty valve removed). Openings: every code, or a given list.
///
/// ```toml
/// type = "custom"
/// [[valves]]
/// flow_coefficient = 7.4e-9
/// exponent = 0.53
/// choke_ratio = 0.3
/// delay = 0.0025
/// ramp = 0.001
/// [[valves]]
/// flow_coefficient = 1.5e-8
/// exponent = 0.53
/// choke_ratio = 0.3
/// delay = 0.0025
/// ramp = 0.001
/// size = 2.0
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Custom {
    /// The valves in bit order.
    pub valves: Vec<CustomValve>,
    /// The opening codes to search; default every code (at most 2^20).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub openings: Option<Vec<u64>>,
}

impl Custom {
    /// A DFCU of `count` paper valves with the valves listed in `faulty` removed.
    pub fn paper_with_faulty(count: usize, faulty: &[usize]) -> Self {
        Self {
            valves: (0..count)
                .filter(|i| !faulty.contains(i))
                .map(|_| CustomValve {
                    spec: ValveSpec::paper(),
                    size: Some(1.0),
                })
                .collect(),
            openings: None,
        }
    }

    /// A DFCU whose valve `i` is `sizes[i]` times the paper valve.
    pub fn scaled_paper(sizes: &[f64]) -> Self {
        let k = ValveSpec::paper()
            .coefficient()
            .expect("the paper valve is valid");
        Self {
            valves: sizes
                .iter()
                .map(|&s| CustomValve {
                    spec: ValveSpec {
                        flow_coefficient: Some(k * s),
                        nominal_flow_l_per_min: None,
                        nominal_pressure_drop_mpa: None,
                        ..ValveSpec::paper()
                    },
                    size: Some(s),
                })
                .collect(),
            openings: None,
        }
    }
}

#[typetag::serde(name = "custom")]
impl Valve for Custom {
    fn elements(&self) -> Result<Vec<ValveElement>> {
        check_count("valves", self.valves.len())?;
        let ks = self
            .valves
            .iter()
            .enumerate()
            .map(|(i, v)| v.spec.coefficient().within(&format!("valves[{i}]")))
            .collect::<Result<Vec<_>>>()?;
        let k_min = ks.iter().copied().fold(f64::INFINITY, f64::min);
        self.valves
            .iter()
            .zip(&ks)
            .enumerate()
            .map(|(i, (v, &k))| {
                let size = v.size.unwrap_or(k / k_min);
                check_positive("size", size)
                    .and_then(|()| v.spec.element(1.0, size))
                    .within(&format!("valves[{i}]"))
            })
            .collect()
    }

    fn openings(&self) -> Result<Vec<u64>> {
        let n = self.elements()?.len();
        match &self.openings {
            None => all_codes(n),
            Some(list) => {
                let mut seen = std::collections::HashSet::new();
                for &c in list {
                    if n < 64 && c >> n != 0 {
                        return Err(DhError::InvalidConfig {
                            field: "openings".to_owned(),
                            reason: format!("code {c} names a valve beyond the {n} valves"),
                        });
                    }
                    if !seen.insert(c) {
                        return Err(DhError::InvalidConfig {
                            field: "openings".to_owned(),
                            reason: format!("code {c} is listed twice"),
                        });
                    }
                }
                if list.is_empty() {
                    return Err(DhError::InvalidConfig {
                        field: "openings".to_owned(),
                        reason: "the list of openings is empty".to_owned(),
                    });
                }
                Ok(list.clone())
            }
        }
    }
}
