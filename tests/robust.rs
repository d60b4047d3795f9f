//! Robust analysis acceptance tests (issue 4): the paper's Examples 1-3 and Fig. 3, 4, 5,
//! 7, 8, reproduced by `dh::controllers::linear`.

use std::sync::OnceLock;

use dh::controllers::linear::{
    analyse, step_analysis, LoopKind, RobustConfig, RobustProblem, RobustReport, VelocityBound,
};
use proptest::prelude::*;

/// The full paper analysis (1500 plants), computed once for all tests of this module.
fn paper_report() -> &'static RobustReport {
    static REPORT: OnceLock<RobustReport> = OnceLock::new();
    REPORT.get_or_init(|| analyse(&RobustConfig::paper()).expect("paper analysis"))
}

#[test]
fn example_1_2_delta_m_bounds_the_envelope_and_eq19_is_an_almost_exact_fit() {
    let r = paper_report();
    assert_eq!(r.plant_count, 1500);
    // Fig. 3: the envelope of |Delta| over the grid stays below Delta_M.
    assert!(r.delta_bound_check.covers);
    assert!(r.delta_envelope_over_bound_max < 1.0);
    assert!(r.delta_bound_check.interior);
    // Fig. 4: eq 19 holds, with a margin within a few per cent of 1.
    let v = &r.velocity_loop;
    assert!(v.criterion_holds);
    assert!(v.criterion_margin > 1.0);
    assert!(
        (v.criterion_margin - 1.0).abs() < 0.03,
        "eq 19 margin {}",
        v.criterion_margin
    );
    assert!(r.velocity.eq19.minimum_interior);
    // ...so K_Pvel = 19000 N s/m is (almost) the largest gain passing eq 19.
    let kmax = v.max_gain_passing.expect("a largest gain");
    assert!((19000.0..19000.0 * 1.03).contains(&kmax), "{kmax}");
    // Eq 17 against the grid itself holds too, with more margin than eq 19.
    let e17 = &r.velocity.eq17;
    assert!(e17.criterion_holds);
    assert!(e17.criterion_margin > v.criterion_margin);
    assert!(e17.minimum_interior);
    assert!(e17.max_gain_passing.unwrap() > kmax);
}

#[test]
fn figure_5_velocity_steps_overshoot_35_percent_and_settle_in_013_s() {
    let r = paper_report();
    let v = &r.velocity_loop;
    assert!(
        (v.max_overshoot_percent - 35.0).abs() <= 3.0,
        "max overshoot {} %",
        v.max_overshoot_percent
    );
    let ts = v
        .worst_settling_time_s
        .expect("every velocity step settles");
    assert!(
        (ts - 0.13).abs() <= 0.25 * 0.13,
        "worst 2 % settling {ts} s"
    );
    let s = &r.velocity.steps;
    assert!(s.all_settled);
    // The worst plant is the lightest, slowest-pressure, longest-delay corner.
    let p = s.max_overshoot_plant;
    assert_eq!(
        (p.mass, p.tau_a, p.tau_b, p.delay),
        (250.0, 6.4e-3, 6.4e-3, 7e-3)
    );
    // Every response ends at the reference (the loop has an integrator in the plant).
    for m in &s.metrics {
        assert!((m.final_value - 1.0).abs() < 1e-3, "{m:?}");
    }
    // The kept series start at rest and have the advertised spacing.
    assert!(!s.series.is_empty());
    let n = (s.config.duration_s / s.output_step_s).round() as usize + 1;
    for series in &s.series {
        assert_eq!(series.output.len(), n);
        assert_eq!(series.output[0], 0.0);
    }
}

#[test]
fn example_3_position_loop_is_robust_and_its_steps_overshoot_and_settle() {
    let r = paper_report();
    let p = &r.position_loop;
    assert!(p.criterion_holds, "{p:?}");
    assert!(r.position.criterion.minimum_interior);
    let kp_max = p.max_gain_passing.expect("a largest Kp");
    assert!(kp_max > 32.0);
    let scale = r.position.max_scale_passing.unwrap();
    assert!((scale * 32.0 - kp_max).abs() < 1e-9 * kp_max);
    // Fig. 8: every plant's position step overshoots, and all settle.
    let s = &r.position.steps;
    assert!(p.max_overshoot_percent > 0.0);
    assert!(s.metrics.iter().all(|m| m.overshoot_percent > 0.0));
    assert!(s.all_settled);
    let ts = p
        .worst_settling_time_s
        .expect("every position step settles");
    assert!(ts < 0.8 * s.config.duration_s);
    for m in &s.metrics {
        assert!((m.final_value - 1.0).abs() < 0.02, "{m:?}");
    }
}

#[test]
fn example_3_the_integrator_causes_the_overshoot() {
    // Corners only, for speed: the same steps with KI = 0 overshoot less at every corner.
    let mut config = RobustConfig::paper();
    config.uncertainty = config.uncertainty.corners_of();
    let with = step_analysis(&RobustProblem::new(&config).unwrap(), LoopKind::Position).unwrap();
    config.position_pid.ki = 0.0;
    let without = step_analysis(&RobustProblem::new(&config).unwrap(), LoopKind::Position).unwrap();
    for (a, b) in with.metrics.iter().zip(&without.metrics) {
        assert_eq!(a.plant, b.plant);
        assert!(
            a.overshoot_percent > b.overshoot_percent + 5.0,
            "{a:?} vs {b:?}"
        );
    }
}

#[test]
fn report_has_the_robust_json_keys() {
    let r = paper_report();
    let json = serde_json::to_value(r).unwrap();
    for lp in ["velocity_loop", "position_loop"] {
        for key in [
            "criterion_holds",
            "criterion_margin",
            "margin_omega_rad_per_s",
            "max_gain_passing",
            "max_overshoot_percent",
            "worst_settling_time_s",
        ] {
            let v = &json[lp][key];
            assert!(!v.is_null(), "{lp}.{key} is missing or null");
        }
    }
    assert!(json["delta_envelope_over_bound_max"].is_number());
    // Curves for the plots, all on the frequency grid.
    let n = r.curves.omega_rad_per_s.len();
    assert_eq!(n, RobustConfig::paper().frequency.points);
    for c in [
        &r.curves.delta_envelope,
        &r.curves.delta_bound,
        &r.curves.velocity_inverse_complementary,
        &r.curves.delta_pos_envelope,
        &r.curves.position_inverse_complementary,
    ] {
        assert_eq!(c.len(), n);
        assert!(c.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn config_overrides_from_toml_and_rejects_bad_input() {
    let config: RobustConfig = toml::from_str(
        r#"
        velocity_gain = 15000.0
        [uncertainty.mass]
        min = 250.0
        max = 1000.0
        points = 2
        "#,
    )
    .unwrap();
    assert_eq!(config.uncertainty.mass.max, 1000.0);
    assert_eq!(
        config.uncertainty.delay,
        RobustConfig::paper().uncertainty.delay
    );
    assert!(toml::from_str::<RobustConfig>("[uncertainty]\nmas = 1\n").is_err());

    let mut bad = RobustConfig::paper();
    bad.uncertainty.mass.min = 0.0;
    assert!(analyse(&bad).is_err());
    let mut bad = RobustConfig::paper();
    bad.uncertainty.tau_a.min = 7e-3; // min > max
    assert!(RobustProblem::new(&bad).is_err());
    let mut bad = RobustConfig::paper();
    bad.frequency.points = 1;
    assert!(RobustProblem::new(&bad).is_err());
    let mut bad = RobustConfig::paper();
    bad.nominal.delay = f64::NAN;
    assert!(RobustProblem::new(&bad).is_err());
}

/// A small problem (corner grid, 200 frequencies) for the property test.
fn small_problem() -> &'static RobustProblem {
    static PROBLEM: OnceLock<RobustProblem> = OnceLock::new();
    PROBLEM.get_or_init(|| {
        let mut config = RobustConfig::paper();
        config.uncertainty = config.uncertainty.corners_of();
        config.frequency.points = 200;
        RobustProblem::new(&config).unwrap()
    })
}

fn max_gain(bound: VelocityBound) -> f64 {
    small_problem()
        .velocity_criterion(bound)
        .unwrap()
        .max_gain_passing
        .unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn gains_above_the_largest_passing_fail_and_below_pass(
        above in 1.0001f64..5.0,
        below in 0.001f64..0.9999,
    ) {
        let p = small_problem();
        for bound in [VelocityBound::DeltaM, VelocityBound::GridEnvelope] {
            let kmax = max_gain(bound);
            let m_above = p.velocity_margin(kmax * above, bound).unwrap();
            prop_assert!(m_above.value <= 1.0, "{bound:?}: K = {} passes", kmax * above);
            let m_below = p.velocity_margin(kmax * below, bound).unwrap();
            prop_assert!(m_below.value > 1.0, "{bound:?}: K = {} fails", kmax * below);
        }
        let smax = p.max_position_scale().unwrap().unwrap();
        prop_assert!(p.position_margin(smax * above).unwrap().value <= 1.0);
        prop_assert!(p.position_margin(smax * below).unwrap().value > 1.0);
    }
}
