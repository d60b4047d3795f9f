//! Conformance checks of one-step estimators ([`EstimatorConfig`] and the [`Estimator`] it
//! builds): their fast path, [`Estimator::predict_subset`] and
//! [`Estimator::predict_bounds`], must agree with [`Estimator::predict`].
//!
//! Each check builds the estimator against `ctx`, tabulates both chamber sides of
//! `ctx.valve` ([`SideCandidates`]) and, for each of `inputs` (e.g. from
//! [`strategy::measurements`](super::strategy::measurements)) and each side, predicts every
//! candidate over `ctx.sample_time` with the bulk modulus estimate
//! [`BULK_MODULUS_ESTIMATE`].

use crate::core::{
    build_tables, Chamber, ChamberStep, ControlContext, Estimator, EstimatorConfig, Measurements,
    SideCandidates,
};

use super::{need_inputs, Conformance, ConformanceError};

/// The controller's bulk modulus estimate the checks predict with (Pa): the paper's.
pub const BULK_MODULUS_ESTIMATE: f64 = 1.5e9;

/// The estimator and both sides' candidates.
struct Setup {
    estimator: Box<dyn Estimator>,
    sides: [SideCandidates; 2],
}

fn setup(
    check: &'static str,
    config: &dyn EstimatorConfig,
    ctx: &ControlContext<'_>,
) -> Result<Setup, ConformanceError> {
    let fail = |what: &str, e: crate::core::DhError| {
        ConformanceError::new(check, format!("{what} does not build: {e}"))
    };
    let estimator = config.build(ctx).map_err(|e| fail("the description", e))?;
    let t = build_tables(ctx.valve).map_err(|e| fail("the valve", e))?;
    let a = SideCandidates::build(Chamber::A, t.pa, t.at).map_err(|e| fail("side A", e))?;
    let b = SideCandidates::build(Chamber::B, t.pb, t.bt).map_err(|e| fail("side B", e))?;
    Ok(Setup {
        estimator,
        sides: [a, b],
    })
}

/// The one-step problem of `chamber` at `m`.
fn chamber_step(ctx: &ControlContext<'_>, chamber: Chamber, m: &Measurements) -> ChamberStep {
    let model = ctx.geometry.chamber(chamber);
    ChamberStep::from_measurements(model, chamber, m, ctx.sample_time, BULK_MODULUS_ESTIMATE)
}

/// One input and side, as [`each_prediction`] hands them to a check.
struct Predicted<'a> {
    estimator: &'a dyn Estimator,
    /// The input's index.
    k: usize,
    m: &'a Measurements,
    side: &'a SideCandidates,
    step: ChamberStep,
    /// What [`Estimator::predict`] writes for every candidate of the side.
    full: Vec<f64>,
}

/// Runs `check_one` for each of `inputs` and each side, after [`Estimator::predict`].
fn each_prediction(
    check: &'static str,
    config: &dyn EstimatorConfig,
    ctx: &ControlContext<'_>,
    inputs: &[Measurements],
    mut check_one: impl FnMut(&Predicted<'_>) -> Conformance,
) -> Conformance {
    need_inputs(check, inputs.len())?;
    let s = setup(check, config, ctx)?;
    for (k, m) in inputs.iter().enumerate() {
        for side in &s.sides {
            let step = chamber_step(ctx, side.chamber, m);
            let mut full = vec![0.0; side.len()];
            s.estimator.predict(&step, side, &mut full);
            check_one(&Predicted {
                estimator: &*s.estimator,
                k,
                m,
                side,
                step,
                full,
            })?;
        }
    }
    Ok(())
}

/// The index sets [`subset_matches_predict`] asks for: none, the first, the last, every
/// candidate, every second and third, and a pseudo-random quarter (seeded by `seed`).
fn subsets(n: usize, seed: u64) -> Vec<Vec<usize>> {
    let mut state = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let mut random = Vec::new();
    for j in 0..n {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        if state % 4 == 0 {
            random.push(j);
        }
    }
    vec![
        Vec::new(),
        vec![0],
        vec![n - 1],
        (0..n).collect(),
        (0..n).step_by(2).collect(),
        (1..n).step_by(3).collect(),
        random,
    ]
}

/// A value no estimator writes: the entries `predict_subset` must leave alone hold it.
const UNTOUCHED: f64 = -1.234_567_890_123e300;

/// Whenever [`Estimator::predict_subset`] returns true, it wrote into each chosen entry
/// exactly (bit for bit) what [`Estimator::predict`] writes there, and left every other
/// entry alone. An estimator that always returns false passes.
pub fn subset_matches_predict(
    config: &dyn EstimatorConfig,
    ctx: &ControlContext<'_>,
    inputs: &[Measurements],
) -> Conformance {
    const CHECK: &str = "estimator::subset_matches_predict";
    each_prediction(CHECK, config, ctx, inputs, |input| {
        let &Predicted {
            estimator,
            k,
            m,
            side,
            ref step,
            ref full,
        } = input;
        for indices in subsets(side.len(), k as u64) {
            let mut out = vec![UNTOUCHED; side.len()];
            if !estimator.predict_subset(step, side, &indices, &mut out) {
                continue;
            }
            let mut chosen = indices.iter().peekable();
            for (j, (&got, &want)) in out.iter().zip(full).enumerate() {
                let is_chosen = chosen.next_if_eq(&&j).is_some();
                if is_chosen && got.to_bits() != want.to_bits() {
                    return Err(ConformanceError::new(
                        CHECK,
                        format!(
                            "input {k}, chamber {:?}, candidate {j}: predict_subset wrote \
                         {got:e}, predict {want:e} (measurements {m:?})",
                            side.chamber
                        ),
                    ));
                }
                if !is_chosen && got.to_bits() != UNTOUCHED.to_bits() {
                    return Err(ConformanceError::new(
                        CHECK,
                        format!(
                            "input {k}, chamber {:?}: predict_subset wrote candidate {j}, \
                         which it was not asked for",
                            side.chamber
                        ),
                    ));
                }
            }
        }
        Ok(())
    })
}

/// Whenever [`Estimator::predict_bounds`] returns true, `lower[j] <= p[j] <= upper[j]` for
/// every candidate `j`, where `p` is what [`Estimator::predict`] writes. An estimator that
/// always returns false passes.
pub fn bounds_bracket(
    config: &dyn EstimatorConfig,
    ctx: &ControlContext<'_>,
    inputs: &[Measurements],
) -> Conformance {
    const CHECK: &str = "estimator::bounds_bracket";
    each_prediction(CHECK, config, ctx, inputs, |input| {
        let &Predicted {
            estimator,
            k,
            m,
            side,
            ref step,
            ref full,
        } = input;
        let mut lower = vec![f64::NAN; side.len()];
        let mut upper = vec![f64::NAN; side.len()];
        if !estimator.predict_bounds(step, side, &mut lower, &mut upper) {
            return Ok(());
        }
        for (j, ((&lo, &p), &hi)) in lower.iter().zip(full).zip(&upper).enumerate() {
            // Also false for NaN, which brackets nothing.
            if !(lo <= p && p <= hi) {
                return Err(ConformanceError::new(
                    CHECK,
                    format!(
                        "input {k}, chamber {:?}, candidate {j}: the bounds [{lo:e}, {hi:e}] \
                     do not bracket the prediction {p:e} (measurements {m:?})",
                        side.chamber
                    ),
                ));
            }
        }
        Ok(())
    })
}

/// [`subset_matches_predict`] and [`bounds_bracket`].
pub fn conforms(
    config: &dyn EstimatorConfig,
    ctx: &ControlContext<'_>,
    inputs: &[Measurements],
) -> Conformance {
    subset_matches_predict(config, ctx, inputs)?;
    bounds_bracket(config, ctx, inputs)
}
