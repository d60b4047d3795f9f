//! Conformance checks of one-step estimators ([`EstimatorConfig`] and the [`Estimator`] it
//! builds): their fast path, [`Estimator::predict_subset`],
//! [`Estimator::predict_bounds`], [`Estimator::predict_bounds_subset`] and
//! [`Estimator::predict_bounds_boxes`], must agree with [`Estimator::predict`].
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

use super::{Conformance, ConformanceError, Run};

/// The controller's bulk modulus estimate the checks predict with (Pa): the paper's.
pub const BULK_MODULUS_ESTIMATE: f64 = 1.5e9;

super::checks! {
    "estimator": EstimatorConfig, ControlContext<'_>, Measurements;
    /// [`predict_writes_every_candidate`], [`near_true_solution`],
    /// [`subset_matches_predict`] and [`bounds_bracket`].
    fn conforms = [
        predict_writes_every_candidate,
        near_true_solution,
        subset_matches_predict,
        bounds_bracket,
    ];
    /// [`Estimator::predict`] writes a finite prediction into every entry of `out`
    /// (whatever `out` held before: none is left as it was), and writes the same, bit for
    /// bit, when called again and from a second build of the description. The searches
    /// rely on all three: an entry left alone would be a stale or made-up pressure, and
    /// the fast paths must equal `predict` bit for bit.
    fn predict_writes_every_candidate;
    /// [`Estimator::predict`] is near the chamber's true pressure after the sample: the
    /// solution of `dp/dt = ChamberStep::rate(candidates, j, p, x0 + v t)` over
    /// `sample_time`, from the measured pressure, which the check integrates with RK4 in
    /// [`REFERENCE_STEPS`] steps. It judges up to 65 candidates of each side (every
    /// `n / 64`-th, and the last), each where the sample is resolved: where one forward
    /// Euler step of the same rate is within 10 % of the pressure's true change. There the
    /// prediction must be within 25 % of that change (plus `1e-9` of the largest of the
    /// pressures' magnitudes, for rounding): any consistent estimator passes (forward
    /// Euler with room), and one that predicts another model, a stale rate, the wrong
    /// sign, a half step or no change fails. Where the sample is not resolved (a stiff
    /// chamber, a pressure at rest or settling within the sample) no explicit method is
    /// accurate, and the check says nothing; nor where the true solution is not finite.
    fn near_true_solution;
    /// Whenever [`Estimator::predict_subset`] returns true, it wrote into each chosen
    /// entry exactly (bit for bit) what [`Estimator::predict`] writes there, and left every
    /// other entry alone. An estimator that always returns false passes.
    fn subset_matches_predict;
    /// Whenever [`Estimator::predict_bounds`] returns true, `lower[j] <= p[j] <= upper[j]`
    /// for every candidate `j`, where `p` is what [`Estimator::predict`] writes; and
    /// whenever [`Estimator::predict_bounds_subset`] returns true for one of the index
    /// sets of [`subset_matches_predict`], the same for every chosen `j`, every other entry
    /// left alone, and every prediction finite; and whenever
    /// [`Estimator::predict_bounds_boxes`] returns true for boxes of coefficients (on a
    /// side whose DFCUs each have one flow class), the bounds of each box bracket the
    /// prediction of every candidate inside it. An estimator that always returns false
    /// passes.
    fn bounds_bracket;
    /// No call of `predict`, `predict_subset`, `predict_bounds`, `predict_bounds_subset`
    /// or `predict_bounds_boxes` allocates: the allocations of the current thread during
    /// the calls for each input and side, counted by the
    /// [`CountingAllocator`](crate::testkit::CountingAllocator), are zero. Needs the
    /// counting allocator ([`counting_allocator!`](crate::testkit::counting_allocator)).
    fn no_allocation;
}

/// The RK4 steps of the sample in which [`near_true_solution`] integrates the chamber's
/// true pressure.
pub const REFERENCE_STEPS: usize = 256;

/// The candidates [`near_true_solution`] judges: every `n / 64`-th and the last.
fn judged_candidates(n: usize) -> impl Iterator<Item = usize> {
    let stride = (n / 64).max(1);
    (0..n)
        .step_by(stride)
        .chain((n > 0 && (n - 1) % stride != 0).then(|| n - 1))
}

/// The pressure of candidate `j` after `step.sample_time`: RK4 of [`ChamberStep::rate`]
/// in [`REFERENCE_STEPS`] steps, the position moving at the step's velocity.
fn true_solution(step: &ChamberStep, side: &SideCandidates, j: usize) -> f64 {
    let h = step.sample_time / REFERENCE_STEPS as f64;
    let rate = |p: f64, t: f64| step.rate(side, j, p, step.position + t * step.velocity);
    let mut p = step.pressure;
    for i in 0..REFERENCE_STEPS {
        let t = i as f64 * h;
        let k1 = rate(p, t);
        let k2 = rate(p + 0.5 * h * k1, t + 0.5 * h);
        let k3 = rate(p + 0.5 * h * k2, t + 0.5 * h);
        let k4 = rate(p + h * k3, t + h);
        p += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    p
}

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

impl Predicted<'_> {
    /// What happened at this input and side, in a check's message: `what`.
    fn at(&self, what: String) -> String {
        let (k, chamber, m) = (self.k, self.side.chamber, self.m);
        format!("input {k}, chamber {chamber:?}, {what} (measurements {m:?})")
    }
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

/// The boxes of coefficients [`bounds_bracket`] asks [`Estimator::predict_bounds_boxes`]
/// for, on a side whose DFCUs each have one flow class (none otherwise): the whole side's,
/// the ranges of runs of four candidates of each of [`subsets`], and single candidates'.
fn coefficient_boxes(side: &SideCandidates, seed: u64) -> Vec<[f64; 4]> {
    if side.inlet.classes.len() != 1 || side.outlet.classes.len() != 1 || side.is_empty() {
        return Vec::new();
    }
    let (k_in, k_out) = (&side.inlet_coefficients, &side.outlet_coefficients);
    let range = |of: &[usize]| {
        of.iter().fold(
            [
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            ],
            |[a, b, c, d], &j| {
                [
                    a.min(k_in[j]),
                    b.max(k_in[j]),
                    c.min(k_out[j]),
                    d.max(k_out[j]),
                ]
            },
        )
    };
    let n = side.len();
    let mut boxes = vec![range(&(0..n).collect::<Vec<_>>())];
    for indices in subsets(n, seed) {
        boxes.extend(indices.chunks(4).map(range));
    }
    boxes.extend((0..n).step_by(7).map(|j| range(&[j])));
    boxes
}

/// A value no estimator writes: the entries `predict_subset` must leave alone hold it.
const UNTOUCHED: f64 = -1.234_567_890_123e300;

impl Run<'_, dyn EstimatorConfig + '_, ControlContext<'_>, Measurements> {
    fn no_allocation(&self) -> Conformance {
        super::need_allocator(self.check)?;
        let s = setup(self.check, self.config, self.ctx)?;
        for (k, m) in self.inputs.iter().enumerate() {
            for side in &s.sides {
                let n = side.len();
                let step = chamber_step(self.ctx, side.chamber, m);
                let boxes = coefficient_boxes(side, k as u64);
                let g = boxes.len();
                let (mut out, mut lower, mut upper) =
                    (vec![0.0; n], vec![0.0; n.max(g)], vec![0.0; n.max(g)]);
                let indices: Vec<usize> = (0..n).step_by(2).collect();
                let e = &*s.estimator;
                for name in [
                    "predict",
                    "predict_subset",
                    "predict_bounds",
                    "predict_bounds_subset",
                    "predict_bounds_boxes",
                ] {
                    let count = super::allocations_during(|| match name {
                        "predict" => e.predict(&step, side, &mut out),
                        "predict_subset" => {
                            e.predict_subset(&step, side, &indices, &mut out);
                        }
                        "predict_bounds" => {
                            e.predict_bounds(&step, side, &mut lower[..n], &mut upper[..n]);
                        }
                        "predict_bounds_subset" => {
                            let (lo, hi) = (&mut lower[..n], &mut upper[..n]);
                            e.predict_bounds_subset(&step, side, &indices, lo, hi);
                        }
                        _ => {
                            let (lo, hi) = (&mut lower[..g], &mut upper[..g]);
                            e.predict_bounds_boxes(&step, side, &boxes, lo, hi);
                        }
                    });
                    if count > 0 {
                        return Err(self.fail(format!(
                            "input {k}, chamber {:?}: {name} allocated ({})",
                            side.chamber,
                            super::allocations(count)
                        )));
                    }
                }
            }
        }
        Ok(())
    }

    /// Runs `check_one` for each input and each side, after [`Estimator::predict`].
    fn each_prediction(
        &self,
        mut check_one: impl FnMut(&Predicted<'_>) -> Conformance,
    ) -> Conformance {
        let s = setup(self.check, self.config, self.ctx)?;
        for (k, m) in self.inputs.iter().enumerate() {
            for side in &s.sides {
                let step = chamber_step(self.ctx, side.chamber, m);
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

    fn predict_writes_every_candidate(&self) -> Conformance {
        let again = setup(self.check, self.config, self.ctx)?;
        self.each_prediction(|p| {
            let n = p.side.len();
            let mut out = vec![UNTOUCHED; n];
            p.estimator.predict(&p.step, p.side, &mut out);
            let mut rebuilt = vec![0.0; n];
            let side = match p.side.chamber {
                Chamber::A => &again.sides[0],
                Chamber::B => &again.sides[1],
            };
            again.estimator.predict(&p.step, side, &mut rebuilt);
            for (j, ((&got, &first), &second)) in out.iter().zip(&p.full).zip(&rebuilt).enumerate()
            {
                let problem = if got.to_bits() == UNTOUCHED.to_bits() {
                    "predict left it as it was".to_owned()
                } else if !got.is_finite() {
                    format!("predict wrote {got:?}")
                } else if got.to_bits() != first.to_bits() {
                    format!("predict wrote {got:e}, and {first:e} on the first call")
                } else if got.to_bits() != second.to_bits() {
                    format!("predict wrote {got:e}, a second build {second:e}")
                } else {
                    continue;
                };
                return Err(self.fail(p.at(format!("candidate {j}: {problem}"))));
            }
            Ok(())
        })
    }

    fn near_true_solution(&self) -> Conformance {
        self.each_prediction(|p| {
            let s = &p.step;
            let scale = s
                .pressure
                .abs()
                .max(s.supply_pressure.abs())
                .max(s.tank_pressure.abs());
            for j in judged_candidates(p.side.len()) {
                let truth = true_solution(s, p.side, j);
                if !truth.is_finite() {
                    continue;
                }
                let euler = s.pressure + s.sample_time * s.rate(p.side, j, s.pressure, s.position);
                let change = (truth - s.pressure).abs();
                let resolved = (euler - truth).abs() <= 0.1 * change;
                if !resolved {
                    continue;
                }
                let got = p.full[j];
                let error = (got - truth).abs();
                let tolerance = 0.25 * change + 1e-9 * scale;
                let near = error <= tolerance; // false for NaN, which is near nothing
                if !near {
                    return Err(self.fail(p.at(format!(
                        "candidate {j}: predict wrote {got:e} Pa, the chamber's true pressure \
                         after the sample is {truth:e} Pa (from {:e} Pa; forward Euler: {euler:e} \
                         Pa), an error of {error:e} Pa, more than a quarter of the true change",
                        s.pressure
                    ))));
                }
            }
            Ok(())
        })
    }

    fn subset_matches_predict(&self) -> Conformance {
        self.each_prediction(|p| {
            let n = p.side.len();
            for indices in subsets(n, p.k as u64) {
                let mut out = vec![UNTOUCHED; n];
                if !p
                    .estimator
                    .predict_subset(&p.step, p.side, &indices, &mut out)
                {
                    continue;
                }
                let mut chosen = indices.iter().peekable();
                for (j, (&got, &want)) in out.iter().zip(&p.full).enumerate() {
                    let is_chosen = chosen.next_if_eq(&&j).is_some();
                    if is_chosen && got.to_bits() != want.to_bits() {
                        return Err(self.fail(p.at(format!(
                            "candidate {j}: predict_subset wrote {got:e}, predict {want:e}"
                        ))));
                    }
                    if !is_chosen && got.to_bits() != UNTOUCHED.to_bits() {
                        return Err(self.fail(p.at(format!(
                            "predict_subset wrote candidate {j}, which it was not asked for"
                        ))));
                    }
                }
            }
            Ok(())
        })
    }

    fn bounds_bracket(&self) -> Conformance {
        self.each_prediction(|p| {
            let n = p.side.len();
            let bracket = |what: &str, lower: &[f64], upper: &[f64], chosen: &[usize]| {
                let mut chosen = chosen.iter().peekable();
                for (j, ((&lo, &want), &hi)) in lower.iter().zip(&p.full).zip(upper).enumerate() {
                    if chosen.next_if_eq(&&j).is_none() {
                        if lo.to_bits() != UNTOUCHED.to_bits()
                            || hi.to_bits() != UNTOUCHED.to_bits()
                        {
                            return Err(self.fail(p.at(format!(
                                "{what} wrote candidate {j}, which it was not asked for"
                            ))));
                        }
                        continue;
                    }
                    // Also false for NaN, which brackets nothing.
                    if !(lo <= want && want <= hi) {
                        return Err(self.fail(p.at(format!(
                            "candidate {j}: the bounds [{lo:e}, {hi:e}] of {what} do not \
                             bracket the prediction {want:e}"
                        ))));
                    }
                }
                Ok(())
            };
            let mut lower = vec![f64::NAN; n];
            let mut upper = vec![f64::NAN; n];
            if p.estimator
                .predict_bounds(&p.step, p.side, &mut lower, &mut upper)
            {
                let all: Vec<usize> = (0..n).collect();
                bracket("predict_bounds", &lower, &upper, &all)?;
            }
            for indices in subsets(n, p.k as u64) {
                let (mut lower, mut upper) = (vec![UNTOUCHED; n], vec![UNTOUCHED; n]);
                if p.estimator
                    .predict_bounds_subset(&p.step, p.side, &indices, &mut lower, &mut upper)
                {
                    if let Some(j) = p.full.iter().position(|v| !v.is_finite()) {
                        return Err(self.fail(p.at(format!(
                            "predict_bounds_subset returned true, but candidate {j}'s \
                             prediction is not finite"
                        ))));
                    }
                    bracket("predict_bounds_subset", &lower, &upper, &indices)?;
                }
            }
            let boxes = coefficient_boxes(p.side, p.k as u64);
            let (mut lower, mut upper) = (vec![f64::NAN; boxes.len()], vec![f64::NAN; boxes.len()]);
            if !boxes.is_empty()
                && p.estimator
                    .predict_bounds_boxes(&p.step, p.side, &boxes, &mut lower, &mut upper)
            {
                let (k_in, k_out) = (&p.side.inlet_coefficients, &p.side.outlet_coefficients);
                for (g, (b, (&lo, &hi))) in boxes.iter().zip(lower.iter().zip(&upper)).enumerate() {
                    for (j, &want) in p.full.iter().enumerate() {
                        let inside =
                            (b[0]..=b[1]).contains(&k_in[j]) && (b[2]..=b[3]).contains(&k_out[j]);
                        // Also false for NaN, which brackets nothing.
                        if inside && !(lo <= want && want <= hi) {
                            return Err(self.fail(p.at(format!(
                                "candidate {j}: the bounds [{lo:e}, {hi:e}] of \
                                 predict_bounds_boxes' box {g} ({b:?}) do not bracket the \
                                 prediction {want:e}"
                            ))));
                        }
                    }
                }
            }
            Ok(())
        })
    }
}
