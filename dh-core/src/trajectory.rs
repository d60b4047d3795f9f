//! References: the [`Trajectory`] plug-in trait.

use std::fmt::Debug;

use serde::{Deserialize, Serialize};

use crate::error::{check_finite, check_non_negative, check_positive, Result};

/// A reference value and its first two time derivatives.
///
/// For a motion reference: position (m), velocity (m/s), acceleration (m/s^2). When a
/// scenario has no outer loop the value is the force reference (N).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    /// The value.
    pub value: f64,
    /// Its first derivative.
    pub rate: f64,
    /// Its second derivative.
    pub acceleration: f64,
}

/// A reference signal as a function of time.
#[typetag::serde(tag = "type")]
pub trait Trajectory: dyn_clone::DynClone + Send + Sync + Debug {
    /// Validates the parameters; errors name the trajectory's own fields.
    fn validate(&self) -> Result<()>;

    /// The reference at time `t` (s).
    fn sample(&self, t: f64) -> Reference;

    /// The natural duration (s) of the signal (the end of its last segment).
    fn duration(&self) -> f64;
}

dyn_clone::clone_trait_object!(Trajectory);

/// Quintic point-to-point profile from 0 to 1 over normalised time `tau` in [0, 1]:
/// returns (s, ds/dtau, d2s/dtau2). Zero velocity and acceleration at both ends.
fn quintic(tau: f64) -> (f64, f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let (t2, t3) = (t * t, t * t * t);
    (
        t3 * (10.0 - 15.0 * t + 6.0 * t2),
        30.0 * t2 * (1.0 - 2.0 * t + t2),
        60.0 * t * (1.0 - 3.0 * t + 2.0 * t2),
    )
}

/// The tracking trajectory: hold at `start`, quintic move by `amplitude` in `move_time`,
/// hold, quintic move back, hold.
///
/// The paper (section 3.4) gives the fifth-order polynomial's amplitude, 0.12 m, and its
/// movement time, 1 s; the other defaults are our reading (`docs/model.md`, R30): start
/// 0.2 m, holds of 0.5 s, 1 s and 0.5 s, a return move: 4 s in all. Peak velocity
/// 1.875 amplitude / move_time = 0.225 m/s, the paper's 225 mm/s.
///
/// ```toml
/// type = "quintic_sequence"
/// start = 0.2
/// amplitude = 0.12
/// move_time = 1.0
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QuinticSequence {
    /// Start (and end) position (m). Default 0.2, the initial position of the paper's force
    /// experiment.
    pub start: f64,
    /// Move distance (m), may be negative. Paper: 0.12.
    pub amplitude: f64,
    /// Duration of each move (s). Paper: 1.0.
    pub move_time: f64,
    /// Hold before the first move (s). 0.5.
    pub hold_start: f64,
    /// Hold between the moves (s). 1.0.
    pub hold_between: f64,
    /// Hold after the return move (s). 0.5.
    pub hold_end: f64,
    /// Whether to move back to `start` after `hold_between`. true.
    pub return_move: bool,
}

impl Default for QuinticSequence {
    fn default() -> Self {
        Self {
            start: 0.2,
            amplitude: 0.12,
            move_time: 1.0,
            hold_start: 0.5,
            hold_between: 1.0,
            hold_end: 0.5,
            return_move: true,
        }
    }
}

impl QuinticSequence {
    /// Peak velocity of a move (m/s): 1.875 |amplitude| / move_time.
    pub fn peak_velocity(&self) -> f64 {
        1.875 * self.amplitude.abs() / self.move_time
    }
}

#[typetag::serde(name = "quintic_sequence")]
impl Trajectory for QuinticSequence {
    fn validate(&self) -> Result<()> {
        check_finite("start", self.start)?;
        check_finite("amplitude", self.amplitude)?;
        check_positive("move_time", self.move_time)?;
        check_non_negative("hold_start", self.hold_start)?;
        check_non_negative("hold_between", self.hold_between)?;
        check_non_negative("hold_end", self.hold_end)
    }

    fn sample(&self, t: f64) -> Reference {
        let (a, tm) = (self.amplitude, self.move_time);
        let t1 = self.hold_start;
        let t2 = t1 + tm + self.hold_between;
        let (base, sign, tau) = if t < t2 || !self.return_move {
            (self.start, 1.0, (t - t1) / tm)
        } else {
            (self.start + a, -1.0, (t - t2) / tm)
        };
        let (s, ds, dds) = quintic(tau);
        let moving = (0.0..=1.0).contains(&tau);
        Reference {
            value: base + sign * a * s,
            rate: if moving { sign * a * ds / tm } else { 0.0 },
            acceleration: if moving {
                sign * a * dds / (tm * tm)
            } else {
                0.0
            },
        }
    }

    fn duration(&self) -> f64 {
        let back = if self.return_move {
            self.move_time
        } else {
            0.0
        };
        self.hold_start + self.move_time + self.hold_between + back + self.hold_end
    }
}

/// A sinusoid `offset + amplitude sin(angular_frequency (t - start_time) + phase)` after
/// `start_time`, `offset` before. Used for force-control frequency responses.
///
/// ```toml
/// type = "sine"
/// amplitude = 2000.0
/// angular_frequency = 100.0
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sine {
    /// Amplitude (unit of the reference: m, or N without an outer loop).
    pub amplitude: f64,
    /// Angular frequency (rad/s).
    pub angular_frequency: f64,
    /// Constant offset. Default 0.
    #[serde(default)]
    pub offset: f64,
    /// Phase at `start_time` (rad). Default 0; pi/2 starts at the crest, so that a force
    /// sinusoid does not make the piston drift.
    #[serde(default)]
    pub phase: f64,
    /// Start time of the sinusoid (s). Default 0.
    #[serde(default)]
    pub start_time: f64,
    /// Duration (s) reported by [`Trajectory::duration`]. Default 1.
    #[serde(default = "one")]
    pub length: f64,
}

fn one() -> f64 {
    1.0
}

#[typetag::serde(name = "sine")]
impl Trajectory for Sine {
    fn validate(&self) -> Result<()> {
        check_finite("amplitude", self.amplitude)?;
        check_positive("angular_frequency", self.angular_frequency)?;
        check_finite("offset", self.offset)?;
        check_finite("phase", self.phase)?;
        check_non_negative("start_time", self.start_time)?;
        check_positive("length", self.length)
    }

    fn sample(&self, t: f64) -> Reference {
        if t < self.start_time {
            return Reference {
                value: self.offset,
                ..Reference::default()
            };
        }
        let (w, a) = (self.angular_frequency, self.amplitude);
        let (s, c) = (w * (t - self.start_time) + self.phase).sin_cos();
        Reference {
            value: self.offset + a * s,
            rate: a * w * c,
            acceleration: -a * w * w * s,
        }
    }

    fn duration(&self) -> f64 {
        self.length
    }
}

/// A step from `initial` to `final_value` at `time`.
///
/// ```toml
/// type = "step"
/// initial = 0.2
/// final_value = 0.21
/// time = 0.1
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Step {
    /// Value before the step.
    pub initial: f64,
    /// Value from `time` on.
    pub final_value: f64,
    /// Step time (s).
    pub time: f64,
    /// Duration (s) reported by [`Trajectory::duration`]. Default 1.
    #[serde(default = "one")]
    pub length: f64,
}

#[typetag::serde(name = "step")]
impl Trajectory for Step {
    fn validate(&self) -> Result<()> {
        check_finite("initial", self.initial)?;
        check_finite("final_value", self.final_value)?;
        check_non_negative("time", self.time)?;
        check_positive("length", self.length)
    }

    fn sample(&self, t: f64) -> Reference {
        Reference {
            value: if t < self.time {
                self.initial
            } else {
                self.final_value
            },
            ..Reference::default()
        }
    }

    fn duration(&self) -> f64 {
        self.length
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Within;

    #[test]
    fn quintic_sequence_matches_the_paper() {
        let q = QuinticSequence::default();
        assert_eq!(q.duration(), 4.0);
        assert!((q.peak_velocity() - 0.225).abs() < 1e-12);
        let mid = q.sample(1.0);
        assert!((mid.value - 0.26).abs() < 1e-12);
        assert!((mid.rate - 0.225).abs() < 1e-12);
        assert!((q.sample(2.0).value - 0.32).abs() < 1e-12);
        assert!((q.sample(3.0).rate + 0.225).abs() < 1e-12);
        assert!((q.sample(4.0).value - 0.2).abs() < 1e-12);
        assert_eq!(q.sample(0.2).rate, 0.0);
        // Velocity is the derivative of position.
        for &t in &[0.7, 1.2, 2.8, 3.3] {
            let h = 1e-6;
            let d = (q.sample(t + h).value - q.sample(t - h).value) / (2.0 * h);
            assert!((d - q.sample(t).rate).abs() < 1e-6);
            let dd = (q.sample(t + h).rate - q.sample(t - h).rate) / (2.0 * h);
            assert!((dd - q.sample(t).acceleration).abs() < 1e-5);
        }
    }

    #[test]
    fn sine_and_step() {
        let s = Sine {
            amplitude: 2.0,
            angular_frequency: 10.0,
            offset: 1.0,
            phase: 0.0,
            start_time: 0.0,
            length: 1.0,
        };
        assert!((s.sample(std::f64::consts::PI / 20.0).value - 3.0).abs() < 1e-12);
        let st = Step {
            initial: 0.0,
            final_value: 1.0,
            time: 0.5,
            length: 1.0,
        };
        assert_eq!(st.sample(0.49).value, 0.0);
        assert_eq!(st.sample(0.5).value, 1.0);
        assert!(st.validate().within("trajectory").is_ok());
        let bad = QuinticSequence {
            move_time: 0.0,
            ..QuinticSequence::default()
        };
        let e = bad.validate().within("trajectory").unwrap_err().to_string();
        assert!(e.contains("trajectory.move_time"), "{e}");
    }
}
