//! Linear robust analysis of the outer loops with exact delays (paper section 2.5-2.6,
//! Fig. 3, 4, 5, 7, 8).
//!
//! The model-based force controller makes the cylinder force follow its reference through
//! G_F(s) (eq 13) with unknown pressure time constants tau_A, tau_B; with the unknown mass
//! `m` and delay `d` the velocity plant is G_T(s) = G_F(s) e^{-ds}/(m s) (eq 15). The
//! controllers are tuned against the nominal model G_N(s) = e^{-d_min s}/(m_min s) (eq 14)
//! so that the multiplicative error Delta = (G_T - G_N)/G_N (eq 16) cannot destabilise the
//! loop: |Delta(jw)| < |(1 + G_N C)/(G_N C)| for all w (eq 17). The paper bounds the
//! error by Delta_M = K |tau j w + 1| (eq 18) and tunes against it (eq 19). The position
//! loop repeats the argument with the velocity-loop-closed models (eq 21-23) and the
//! modified PID (eq 24).
//!
//! What this module computes ([`analyse`] does it all and returns a [`RobustReport`]):
//!
//! - frequency responses, delays as the exact `e^{-jwd}` ([`response`]);
//! - the uncertainty grid (every combination of the m, tau_A, tau_B and d values, each
//!   range linearly spaced with its ends included) over a log-spaced frequency grid, the
//!   envelopes max |Delta| and max |Delta_pos| per frequency, and whether Delta_M covers
//!   the envelope ([`RobustProblem::bound_check`]);
//! - the margins min_w |(1 + G C)/(G C)| / bound of eq 19 (bound Delta_M), eq 17 (bound
//!   = the grid's envelope) and the position loop (bound = the envelope of |Delta_pos|),
//!   each refined by a golden-section search between the neighbours of the best grid
//!   frequency, and the largest gains passing them by bisection ([`RobustProblem`]);
//! - unit step responses of both loops for every plant of the grid, simulated with RK4
//!   and a delay line ([`step`]), with overshoot and 2 % / 5 % settling times.
//!
//! ```
//! use dh_controllers::linear::{RobustConfig, RobustProblem, VelocityBound};
//!
//! let mut config = RobustConfig::paper();
//! config.uncertainty = config.uncertainty.corners_of(); // 16 plants, for speed
//! let problem = RobustProblem::new(&config).unwrap();
//! let m = problem.velocity_margin(19000.0, VelocityBound::DeltaM).unwrap();
//! assert!(m.value > 1.0 && m.value < 1.1); // "almost an exact fit"
//! ```
//!
//! ## Choices where the paper is silent
//!
//! - `d_min` of eq 14 is the low end of the delay range, 1.5 ms (configurable:
//!   [`NominalModel::delay`]).
//! - Grid: 5 masses, 5 tau_A, 5 tau_B and 12 delays (every 0.5 ms), 1500 plants. Every
//!   extremum reported comes from a corner plant and equals that of a 9 x 9 x 9 x 45 grid
//!   (and of the 16 corners alone) to all printed digits; the envelope curves differ from
//!   the finer grid's by < 2 % below 2000 rad/s (up to 10 % near 6000 rad/s, where
//!   |Delta| peaks at delays between grid values, far below Delta_M). The frequency grid
//!   is 0.1 ... 1e4 rad/s with 600 points; every extremum carries an `interior` flag,
//!   false if it sits at an end of the grid.
//! - A criterion "holds" when its margin is > 1 (strict inequality of eq 17, 19).
//! - Largest passing gains: the velocity loop scans K_Pvel; the position loop scales Kp,
//!   KI and KD by one common factor (time constants fixed) and reports the largest passing
//!   Kp (the factor is in [`PositionAnalysis::max_scale_passing`]). The bisection
//!   assumes the passing gains form an interval (0, g_max]. At one frequency,
//!   |1 + 1/(g L)|^2 is a quadratic in 1/g: |1 + 1/(g L)| tends to 1 as g grows and
//!   never dips below |sin(arg L)|, so the gains passing there form such an interval
//!   unless the bound lies between |sin(arg L)| and 1; for the paper's loops it never
//!   does (the
//!   property test of `tests/robust.rs` checks gains on both sides of g_max).
//! - The position-loop plant of the criterion is G_N,pos of eq 21 at the configured
//!   K_Pvel, the bound the grid's envelope of |Delta_pos| (eq 23) at the same K_Pvel, as
//!   in the paper's Fig. 7.
//! - Step responses: the delay acts on the velocity controller's force reference (Fig. 2);
//!   G_F is realised as two area-weighted first-order pressure lags (exact); the PID acts
//!   on the position error as written in eq 24 (so the derivative term kicks at the step);
//!   RK4 with a 25 us step (halving it moves the overshoot by < 1e-4 percentage points),
//!   the delayed input linearly interpolated between stored samples. Overshoot is
//!   (max output - 1) x 100 %. The settling time is the time after which the output stays
//!   inside the band until the end of the horizon (the band crossing interpolated between
//!   steps); it only counts if that happens within the first 80 % of the horizon (else
//!   "not settled"). The paper's "worst case settling time" is read as the 2 % band; the
//!   5 % band is reported too.
//! - The PID's derivative filter uses tau_D (the extracted paper text shows tau_p there).
//!
//! ## Results with the paper's values (see `docs/robust.md`)
//!
//! Delta_M covers the envelope (max ratio 0.670 at 105 rad/s); eq 19 margin 1.0003 at
//! 339 rad/s ("almost an exact fit"; largest passing K_Pvel 19006 N s/m); eq 17 margin
//! 1.54 at 111 rad/s (largest K_Pvel 37365 N s/m); velocity steps: max overshoot 35.1 %,
//! worst 2 % settling 0.124 s (paper: 35 %, about 0.13 s); position loop margin 2.33 at
//! 35 rad/s (largest Kp 79.3 1/s with KI, KD scaled alike), max overshoot 39.8 %, worst
//! 2 % settling 0.50 s. With d_min = 0 the eq 19 margin would be 1.11 (at w -> 0), with
//! d_min = 2.5 ms 0.92 (fails): only d_min = 1.5 ms gives the paper's exact fit.
//!
//! ## Reference
//! M. Linjama, M. Huova, K. Huhtala (2016), Model-based force and position tracking control
//! of an asymmetric cylinder with a digital hydraulic valve, Int. J. Fluid Power 17(3),
//! 163-172, section 2.5-2.6.

pub mod config;
pub mod criteria;
pub mod report;
pub mod response;
pub mod step;

pub use config::{
    DeltaBound, FrequencyGrid, ModifiedPid, NominalModel, ParamRange, RobustConfig,
    SeriesSelection, StepConfig, UncertaintyGrid,
};
pub use criteria::{
    largest_passing, BoundCheck, CriterionResult, Extremum, RobustProblem, VelocityBound,
};
pub use report::{
    analyse, step_analysis, FrequencyCurves, LoopSummary, PlantCurves, PositionAnalysis,
    RobustReport, StepAnalysis, StepSeries, VelocityAnalysis,
};
pub use response::{
    delay_response, delta, delta_pos, inverse_complementary_magnitude, multiplicative_error,
    position_plant_response, velocity_controller_response, ForceDynamics, PlantParams,
};
pub use step::{
    simulate_step, simulate_step_with, LoopKind, LoopSpec, StepMetrics, StepResponse,
    SETTLE_HORIZON_FRACTION,
};
