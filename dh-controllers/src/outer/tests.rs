use super::*;
use crate::pid::ModifiedPid;
use dh_core::{Measurements, OuterLoop, Reference};

fn at(position: f64, velocity: f64) -> Measurements {
    Measurements {
        position,
        velocity,
        ..Default::default()
    }
}

/// Continuous unit-step response of G_p.
fn continuous_step(p: &ModifiedPid, t: f64) -> f64 {
    p.kp * (1.0 - (-t / p.tau_p).exp()) + p.ki * t + p.kd / p.tau_d * (-t / p.tau_d).exp()
}

/// Discrete response of G_p to a unit step in the error (feedback entry, no dead zone, zero
/// velocity, v_ref read back).
fn discrete_step(p: &PositionPidConfig, ts: f64, n: usize) -> Vec<f64> {
    let mut c = *p;
    c.entry = TrajectoryEntry::Feedback;
    c.integrator_dead_zone = 0.0;
    let mut pid = c.build_loop(ts).unwrap();
    let r = Reference {
        value: 1.0,
        rate: 0.0,
        acceleration: 0.0,
    };
    (0..n)
        .map(|_| {
            pid.force_reference(&at(0.0, 0.0), &r);
            pid.velocity_reference()
        })
        .collect()
}

#[test]
fn discrete_step_response_matches_the_continuous_one() {
    for disc in [Discretisation::BackwardEuler, Discretisation::Tustin] {
        let ts = 2e-5;
        let mut p = PositionPidConfig::paper();
        p.discretisation = disc;
        let ys = discrete_step(&p, ts, 5000);
        let g = &p.pid;
        // Sample k holds the output at t = k Ts; skip the first D impulse samples whose
        // area, not value, is what a discretisation preserves.
        for (k, y) in ys.iter().enumerate().skip(20) {
            let t = k as f64 * ts;
            let c = continuous_step(g, t);
            assert!(
                (y - c).abs() < 0.02 * c.abs().max(1.0),
                "{disc:?} k {k}: {y} vs {c}"
            );
        }
        // The D term's impulse keeps its area KD.
        let area: f64 = ys.iter().take(2000).sum::<f64>() * ts;
        let expected = {
            let t = 2000.0 * ts;
            g.kp * (t - g.tau_p * (1.0 - (-t / g.tau_p).exp())) + 0.5 * g.ki * t * t + g.kd
        };
        assert!(
            (area - expected).abs() < 0.02 * expected,
            "{disc:?}: {area} vs {expected}"
        );
    }
}

#[test]
fn p_and_i_terms_at_the_paper_sample_time() {
    // At Ts = 4 ms without the D term, backward Euler stays within a few percent.
    let ts = 4e-3;
    let mut p = PositionPidConfig::paper();
    p.pid.kd = 0.0;
    let ys = discrete_step(&p, ts, 100);
    for (k, y) in ys.iter().enumerate().skip(5) {
        let c = continuous_step(&p.pid, k as f64 * ts);
        assert!((y - c).abs() < 0.1 * c, "k {k}: {y} vs {c}");
    }
    // The integrator contributes KI Ts per sample of unit error.
    assert!((ys[99] - ys[98] - 120.0 * ts).abs() < 1e-3);
}

#[test]
fn tustin_integrates_by_the_trapezoidal_rule() {
    // Pure I term (KI = 100 1/s^2, Ts = 0.01 s: KI Ts / 2 = 0.5) on the error sequence
    // 1, 2, 0, -1: by hand, I = 0.5 (1 + 0) = 0.5, 0.5 + 0.5 (2 + 1) = 2, 2 + 0.5 (0 + 2) = 3,
    // 3 + 0.5 (-1 + 0) = 2.5. Backward Euler gives 1, 3, 3, 2.
    let mut c = PositionPidConfig::paper();
    c.pid = ModifiedPid {
        kp: 0.0,
        tau_p: 0.0,
        ki: 100.0,
        kd: 0.0,
        tau_d: 0.0,
    };
    c.entry = TrajectoryEntry::Feedback;
    c.integrator_dead_zone = 0.0;
    let errors = [1.0, 2.0, 0.0, -1.0];
    for (disc, expected) in [
        (Discretisation::Tustin, [0.5, 2.0, 3.0, 2.5]),
        (Discretisation::BackwardEuler, [1.0, 3.0, 3.0, 2.0]),
    ] {
        c.discretisation = disc;
        let mut pid = c.build_loop(0.01).unwrap();
        for (e, want) in errors.iter().zip(expected) {
            let r = Reference {
                value: *e,
                ..Default::default()
            };
            pid.force_reference(&at(0.0, 0.0), &r);
            assert!(
                (pid.integral() - want).abs() < 1e-12,
                "{disc:?}: {}",
                pid.integral()
            );
            assert!((pid.velocity_reference() - want).abs() < 1e-12);
        }
    }
}

#[test]
fn integrator_dead_zone() {
    let mut p = PositionPidConfig::paper().build_loop(4e-3).unwrap();
    let r = Reference::default();
    // 0.29 mm error: inside the dead zone, no integration.
    for _ in 0..50 {
        p.force_reference(&at(-2.9e-4, 0.0), &r);
    }
    assert_eq!(p.integral(), 0.0);
    // 0.3 mm: on the edge, integrates (eq 28 uses |e| >= 0.3 mm).
    p.force_reference(&at(-3e-4, 0.0), &r);
    assert!((p.integral() - 120.0 * 4e-3 * 3e-4).abs() < 1e-15);
    // Negative errors integrate downwards.
    for _ in 0..3 {
        p.force_reference(&at(1e-3, 0.0), &r);
    }
    assert!(p.integral() < 0.0);
}

#[test]
fn friction_compensation_sign() {
    let mut c = VelocityLoopConfig::paper();
    let mut v = c.build_loop().unwrap();
    assert!(v.friction_estimate(0.01) > 249.0);
    assert!(v.friction_estimate(-0.01) < -249.0);
    assert_eq!(v.friction_estimate(0.0), 0.0);
    // Moving forward at the reference speed: only the compensation remains, pushing forward.
    let r = Reference {
        value: 0.0,
        rate: 0.1,
        acceleration: 2.0,
    };
    let f = v.force_reference(&at(0.0, 0.1), &r);
    assert!((f - 250.0 * (2000.0f64).tanh()).abs() < 1e-9);
    // Too slow: more force.
    assert!(v.force_reference(&at(0.0, 0.05), &r) > f);
    // Acceleration feed-forward.
    c.acceleration_feed_forward = true;
    let mut v = c.build_loop().unwrap();
    assert!((v.force_reference(&at(0.0, 0.1), &r) - f - 500.0).abs() < 1e-9);
    // Disabled compensation.
    c.friction_compensation = 0.0;
    c.acceleration_feed_forward = false;
    let mut v = c.build_loop().unwrap();
    assert_eq!(v.force_reference(&at(0.0, 0.1), &r), 0.0);
}

#[test]
fn trajectory_entries() {
    let r = Reference {
        value: 0.2,
        rate: 0.1,
        acceleration: 3.0,
    };
    let m = at(0.2, 0.0);
    let mut out = Vec::new();
    for entry in [
        TrajectoryEntry::Feedback,
        TrajectoryEntry::VelocityFeedForward,
        TrajectoryEntry::VelocityAccelerationFeedForward,
    ] {
        let mut c = PositionPidConfig::paper();
        c.entry = entry;
        c.velocity.friction_compensation = 0.0;
        let mut p = c.build_loop(4e-3).unwrap();
        out.push((p.force_reference(&m, &r), p.velocity_reference()));
    }
    // Zero error: feedback gives nothing, feed-forward the trajectory velocity.
    assert_eq!(out[0], (0.0, 0.0));
    assert!((out[1].1 - 0.1).abs() < 1e-15);
    assert!((out[1].0 - 19000.0 * 0.1).abs() < 1e-9);
    assert!((out[2].0 - out[1].0 - 250.0 * 3.0).abs() < 1e-9);
}

#[test]
fn velocity_estimate_derivative_input() {
    let mut c = PositionPidConfig::paper();
    c.derivative = DerivativeInput::VelocityEstimate;
    c.pid.kp = 1e-9;
    c.pid.ki = 0.0;
    c.entry = TrajectoryEntry::Feedback;
    let mut p = c.build_loop(4e-3).unwrap();
    let r = Reference {
        value: 0.2,
        rate: 0.1,
        acceleration: 0.0,
    };
    // Constant error rate 0.1 m/s: the D term settles at KD * 0.1.
    for _ in 0..100 {
        p.force_reference(&at(0.2, 0.0), &r);
    }
    assert!((p.velocity_reference() - 0.04).abs() < 1e-6);
}

#[test]
fn validation_names_fields() {
    let field = |c: PositionPidConfig| c.build_loop(4e-3).unwrap_err().field().map(String::from);
    let mut c = PositionPidConfig::paper();
    c.pid.kp = -1.0;
    assert_eq!(field(c).as_deref(), Some("kp"));
    let mut c = PositionPidConfig::paper();
    c.pid.tau_d = -1.0;
    assert_eq!(field(c).as_deref(), Some("tau_d"));
    let mut c = PositionPidConfig::paper();
    c.integrator_dead_zone = -1e-3;
    assert_eq!(field(c).as_deref(), Some("integrator_dead_zone"));
    let mut c = PositionPidConfig::paper();
    c.velocity.gain = f64::NAN;
    assert_eq!(field(c).as_deref(), Some("velocity.gain"));
    let mut c = PositionPidConfig::paper();
    c.velocity.acceleration_feed_forward = true;
    assert_eq!(
        field(c).as_deref(),
        Some("velocity.acceleration_feed_forward")
    );
    let mut v = VelocityLoopConfig::paper();
    v.friction_compensation = -1.0;
    let e = v.build_loop().unwrap_err();
    assert_eq!(e.field(), Some("friction_compensation"));
    assert!(PositionPidConfig::paper().build_loop(0.0).is_err());
}

#[test]
fn the_file_form_is_flat_and_complete() {
    let c: PositionPidConfig = toml::from_str("kp = 20.0\n[velocity]\ngain = 1e4\n").unwrap();
    assert_eq!(c.pid.kp, 20.0);
    assert_eq!(c.pid.ki, 120.0);
    assert_eq!(c.velocity.gain, 1e4);
    let back: PositionPidConfig = toml::from_str(&toml::to_string(&c).unwrap()).unwrap();
    assert_eq!(back, c);
    let e = toml::from_str::<PositionPidConfig>("kpp = 1.0").unwrap_err();
    assert!(e.to_string().contains("kpp"), "{e}");
    let e = toml::from_str::<PositionPidConfig>("pid = 1.0").unwrap_err();
    assert!(e.to_string().contains("pid"), "{e}");
}
