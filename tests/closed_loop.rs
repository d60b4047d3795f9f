//! Acceptance of the closed loop against the paper's results (Linjama, Huova, Huhtala 2016,
//! section 3; our readings in `docs/model.md`) and eq 11-12.

use dh::controllers::NCandSearchConfig;
use dh::core::experiments::{frequency_response, log_space, tracking, FrequencyResponseConfig};
use dh::core::{PerPath, Scenario, Step, Valve};
use dh::plants::CylinderConfig;
use dh::presets;
use dh::valves::EqualSize;

fn within(measured: f64, paper: f64, tolerance: f64) -> bool {
    (measured - paper).abs() <= tolerance * paper
}

#[test]
fn tracking_reproduces_the_paper_errors() {
    let light = tracking(&presets::paper_tracking(250.0)).unwrap().metrics;
    let heavy = tracking(&presets::paper_tracking(500.0)).unwrap().metrics;
    let e250 = light.max_position_error_m.unwrap();
    let e500 = heavy.max_position_error_m.unwrap();
    eprintln!(
        "max error 250 kg: {:.4} mm, 500 kg: {:.4} mm",
        e250 * 1e3,
        e500 * 1e3
    );
    eprintln!(
        "peak velocity {:.4} / {:.4} m/s, index {:.5} / {:.5} s (over the simulated peak \
         {:.5} / {:.5} s)",
        light.peak_velocity_m_per_s,
        heavy.peak_velocity_m_per_s,
        light.performance_index_s.unwrap(),
        heavy.performance_index_s.unwrap(),
        light.performance_index_simulated_peak_s.unwrap(),
        heavy.performance_index_simulated_peak_s.unwrap()
    );
    assert!(within(e250, 0.52e-3, 0.30), "250 kg: {e250}");
    assert!(within(e500, 0.73e-3, 0.30), "500 kg: {e500}");
    assert!(e500 > e250);
    for m in [&light, &heavy] {
        assert!(within(m.peak_velocity_m_per_s, 0.225, 0.05));
        // The paper's index: the error over the trajectory's peak velocity, 225 mm/s.
        let peak = m.reference_peak_velocity_m_per_s.unwrap();
        assert!((peak - 0.225).abs() < 1e-12, "{peak}");
        let error = m.max_position_error_m.unwrap();
        assert_eq!(m.performance_index_s, Some(error / peak));
    }
}

fn bandwidth(bulk_modulus: f64) -> f64 {
    let s = presets::paper_force(bulk_modulus, 100.0, 1.0);
    let cfg = FrequencyResponseConfig {
        omegas: log_space(80.0, 400.0, 8),
        bisection_steps: 6,
        ..FrequencyResponseConfig::default()
    };
    let r = frequency_response(&s, &cfg).unwrap();
    r.bandwidth_minus90_rad_per_s
        .expect("the phase crosses -90 degrees")
}

#[test]
fn force_bandwidth_reproduces_the_paper() {
    let soft = bandwidth(700e6);
    let stiff = bandwidth(1200e6);
    eprintln!("-90 deg bandwidth: {soft:.1} rad/s (700 MPa), {stiff:.1} rad/s (1200 MPa)");
    assert!(within(soft, 180.0, 0.15), "{soft}");
    assert!(within(stiff, 228.0, 0.15), "{stiff}");
}

/// A blocked piston and a step of the force reference: the chamber pressure's response to
/// its reference step, sampled every 1 ms. `instant_valves` removes the valves' delay and
/// ramp, the assumption under which eq 11 is derived (the command acts for the whole sample).
fn pressure_step(bulk_modulus: f64, estimate: f64, instant_valves: bool) -> (Vec<f64>, f64) {
    let mut valve = EqualSize::paper();
    if instant_valves {
        valve.unit.delay = 0.0;
        valve.unit.ramp = 0.0;
    }
    let mut plant = CylinderConfig::paper(250.0);
    plant.bulk_modulus = bulk_modulus;
    plant.blocked = true;
    let mut controller = NCandSearchConfig::paper();
    controller.settings.bulk_modulus_estimate = estimate;
    let step_time = 0.1;
    let s = Scenario {
        valve: PerPath::from_fn(|_| Box::new(valve.clone()) as Box<dyn Valve>),
        plant: Box::new(plant),
        controller: Box::new(controller),
        outer_loop: None,
        trajectory: Box::new(Step {
            initial: 0.0,
            final_value: 3000.0,
            time: step_time,
            length: 0.2,
        }),
        ..presets::paper_tracking(250.0)
    };
    let trace = s.simulate().unwrap();
    let i0 = trace.rows.iter().position(|r| r.time >= step_time).unwrap();
    let p: Vec<f64> = trace.rows[i0..]
        .iter()
        .map(|r| r.state.pressure_a)
        .collect();
    (p, trace.rows.last().unwrap().prediction.pressure_a_ref)
}

/// The time constant of the pressure response, from a regression of ln|error| on time over
/// the part of the response between 80 % and 20 % of the step.
fn time_constant(p: &[f64], target: f64) -> f64 {
    let step = target - p[0];
    let pts: Vec<(f64, f64)> = p
        .iter()
        .enumerate()
        .map(|(k, &pk)| (k as f64 * 1e-3, (target - pk) / step))
        .skip_while(|&(_, e)| e > 0.8)
        .take_while(|&(_, e)| e > 0.2)
        .map(|(t, e)| (t, e.ln()))
        .collect();
    assert!(pts.len() >= 3, "{pts:?}");
    let n = pts.len() as f64;
    let (st, se) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mt, me) = (st / n, se / n);
    let slope = pts.iter().map(|p| (p.0 - mt) * (p.1 - me)).sum::<f64>()
        / pts.iter().map(|p| (p.0 - mt).powi(2)).sum::<f64>();
    -1.0 / slope
}

#[test]
fn pressure_time_constant_matches_eq_12() {
    let (p, target) = pressure_step(700e6, 1500e6, true);
    let step = target - p[0];
    assert!(
        step > 1e6,
        "a 3 kN step raises the A reference by over 1 MPa"
    );
    let tau = time_constant(&p, target);
    let predicted = dh::core::pressure_time_constant(4e-3, 700e6, 1500e6).unwrap();
    let (q, q_target) = pressure_step(700e6, 1500e6, false);
    eprintln!(
        "tau measured {:.2} ms (instant valves), {:.2} ms (paper valves: 2.5 ms delay, 1 ms ramp); \
         eq 12 {:.2} ms",
        tau * 1e3,
        time_constant(&q, q_target) * 1e3,
        predicted * 1e3
    );
    assert!(within(tau, 6.4e-3, 0.25), "tau = {tau}");
    assert!(
        within(tau, predicted, 0.05),
        "tau = {tau}, eq 12: {predicted}"
    );
    // It settles at the reference.
    let last = *p.last().unwrap();
    assert!(((last - target) / step).abs() < 0.1);
}

#[test]
fn too_small_bulk_modulus_estimate_oscillates_with_growing_amplitude() {
    // B_hat well below B / 2: the factor 1 - B / B_hat of eq 11 is below -1.
    assert!(dh::core::pressure_error_factor(1200e6, 400e6) < -1.0);
    let (p, target) = pressure_step(1200e6, 400e6, true);
    let errors: Vec<f64> = p.iter().step_by(4).map(|pk| pk - target).collect();
    eprintln!("errors every 4 ms: {:?}", &errors[..12.min(errors.len())]);
    // The error changes sign every sample ...
    assert!(
        errors[..12].windows(2).all(|w| w[0] * w[1] < 0.0),
        "{errors:?}"
    );
    // ... and grows from sample to sample after the first, until the valves saturate.
    assert!(
        errors[1..5].windows(2).all(|w| w[1].abs() > w[0].abs()),
        "{errors:?}"
    );
    // It never settles.
    assert!(errors[8..12].iter().all(|e| e.abs() > 3e5), "{errors:?}");
}

#[test]
fn the_same_scenario_gives_bitwise_identical_traces() {
    let mut s = presets::paper_tracking(250.0);
    s.run.duration = Some(1.2);
    let a = s.simulate().unwrap();
    let b = s.clone().simulate().unwrap();
    assert_eq!(a.rows.len(), b.rows.len());
    for (x, y) in a.rows.iter().zip(&b.rows) {
        assert_eq!(x.state.position.to_bits(), y.state.position.to_bits());
        assert_eq!(x.state.pressure_a.to_bits(), y.state.pressure_a.to_bits());
        assert_eq!(x.command, y.command);
    }
}

#[test]
fn scenarios_round_trip_through_toml_and_json() {
    for s in [
        presets::paper_tracking(250.0),
        presets::paper_force(700e6, 100.0, 0.5),
        presets::binary_4x4(true),
        presets::binary_4x4(false),
    ] {
        let text = toml::to_string(&s).unwrap();
        let back: Scenario = toml::from_str(&text).unwrap();
        assert_eq!(toml::to_string(&back).unwrap(), text);
        let json = serde_json::to_string(&s).unwrap();
        let back: Scenario = serde_json::from_str(&json).unwrap();
        assert_eq!(serde_json::to_string(&back).unwrap(), json);
    }
}

#[test]
fn every_command_is_a_tabulated_opening() {
    let mut s = presets::binary_4x4(false);
    s.run.duration = Some(1.5);
    let trace = s.simulate().unwrap();
    for r in &trace.rows {
        for code in [r.command.pa, r.command.at, r.command.pb, r.command.bt] {
            assert!(code < 16);
        }
    }
    let mut s = presets::paper_tracking(500.0);
    s.run.duration = Some(1.5);
    let trace = s.simulate().unwrap();
    for r in &trace.rows {
        for code in [r.command.pa, r.command.at, r.command.pb, r.command.bt] {
            assert_eq!(
                code & (code + 1),
                0,
                "equal-size codes open the first k valves"
            );
            assert!(code < 1 << 16);
        }
    }
}

#[test]
fn velocity_feed_forward_is_the_entry_that_reproduces_the_paper() {
    use dh::controllers::{PositionPidConfig, TrajectoryEntry};
    let error = |entry| {
        let mut s = presets::paper_tracking(250.0);
        let mut pid = PositionPidConfig::paper();
        pid.entry = entry;
        s.outer_loop = Some(Box::new(pid));
        tracking(&s).unwrap().metrics.max_position_error_m.unwrap()
    };
    let feedback = error(TrajectoryEntry::Feedback);
    let velocity = error(TrajectoryEntry::VelocityFeedForward);
    let acceleration = error(TrajectoryEntry::VelocityAccelerationFeedForward);
    eprintln!(
        "max error 250 kg: feedback {:.3} mm, velocity ff {:.3} mm, + acceleration ff {:.3} mm",
        feedback * 1e3,
        velocity * 1e3,
        acceleration * 1e3
    );
    assert!(within(velocity, 0.52e-3, 0.30));
    assert!(!within(feedback, 0.52e-3, 0.30) && feedback > 3.0 * velocity);
    assert!(acceleration < velocity);
}

#[test]
fn trajectories_round_trip_and_every_tag_deserialises() {
    use dh::core::{QuinticSequence, Sine, Trajectory};
    let all: Vec<Box<dyn Trajectory>> = vec![
        Box::new(QuinticSequence::default()),
        Box::new(Sine {
            amplitude: 2000.0,
            angular_frequency: 150.0,
            offset: 10.0,
            phase: 0.5,
            start_time: 0.1,
            length: 0.8,
        }),
        Box::new(Step {
            initial: 0.2,
            final_value: 0.21,
            time: 0.1,
            length: 1.0,
        }),
    ];
    for t in &all {
        let text = toml::to_string(t).unwrap();
        let back: Box<dyn Trajectory> = toml::from_str(&text).unwrap();
        assert_eq!(toml::to_string(&back).unwrap(), text);
        let json = serde_json::to_string(t).unwrap();
        let back: Box<dyn Trajectory> = serde_json::from_str(&json).unwrap();
        assert_eq!(serde_json::to_string(&back).unwrap(), json);
        assert_eq!(back.sample(0.55), t.sample(0.55));
    }
    for doc in [
        "type = \"quintic_sequence\"",
        "type = \"quintic_sequence\"\namplitude = -0.05\nmove_time = 0.5",
        "type = \"sine\"\namplitude = 1.0\nangular_frequency = 10.0",
        "type = \"step\"\ninitial = 0.0\nfinal_value = 1.0\ntime = 0.1",
    ] {
        let t: Box<dyn Trajectory> = toml::from_str(doc).unwrap_or_else(|e| panic!("{doc}: {e}"));
        t.validate().unwrap();
    }
    let err = toml::from_str::<Box<dyn Trajectory>>("type = \"quintic_sequence\"\nampltude = 1.0")
        .unwrap_err()
        .to_string();
    assert!(err.contains("ampltude"), "{err}");
}

#[test]
fn building_a_bad_scenario_names_the_field() {
    let message = |s: Scenario| s.build().unwrap_err().to_string();
    let mut s = presets::paper_tracking(250.0);
    s.run.sensor_period = 3e-3;
    assert!(message(s).contains("run.sensor_period"));
    let mut s = presets::paper_tracking(250.0);
    s.plant = Box::new(CylinderConfig::paper(-1.0));
    assert!(message(s).contains("plant.mass"));
    let mut s = presets::paper_tracking(250.0);
    s.controller = Box::new(NCandSearchConfig::new(0));
    assert!(message(s).contains("controller.n_cand"));
    let mut s = presets::paper_tracking(250.0);
    s.cylinder.dead_volume_a = f64::NAN;
    assert!(message(s).contains("cylinder.dead_volume_a"));
    let mut s = presets::paper_tracking(250.0);
    s.run.duration = Some(0.0);
    assert!(message(s).contains("run.duration"));
}

#[test]
fn plug_ins_report_their_work_after_a_run() {
    let mut s = presets::paper_tracking(250.0);
    s.run.duration = Some(0.4);
    let mut sim = s.build().unwrap();
    sim.run().unwrap();
    let d = sim.diagnostics();
    let get = |v: &[(String, f64)], k: &str| v.iter().find(|(n, _)| n == k).unwrap().1;
    // 0.4 s at Ts = 4 ms: samples at 0, 4, ..., 400 ms.
    assert_eq!(get(&d.controller, "steps"), 101.0);
    let exact = get(&d.controller, "exact_predictions");
    // The bounds settle most selections: far fewer exact predictions than 2 x 289 per step.
    assert!(exact > 0.0 && exact < 0.25 * 101.0 * 2.0 * 289.0, "{exact}");
    // 400 sensor periods of 40 RK4 steps at least.
    assert!(get(&d.plant, "integration_steps") >= 16_000.0);
    assert!(d.outer_loop.is_empty() && d.velocity_filter.is_empty());
    // The plug-ins stay readable: the controller's last prediction is that of the run.
    assert!(sim.controller().prediction().force.is_finite());
}

#[test]
fn metrics_are_computed_at_the_full_rate_whatever_the_trace_keeps() {
    let run = |every: usize| {
        let mut s = presets::paper_tracking(250.0);
        s.run.duration = Some(1.6);
        s.run.trace_every = every;
        let mut sim = s.build().unwrap();
        let trace = sim.run().unwrap();
        (
            trace.rows.len(),
            sim.metrics(),
            dh::core::Metrics::of_valves(&trace, PerPath::from_fn(|_| 16)),
        )
    };
    let (n_full, full, of_full) = run(1);
    let (n_thin, thin, of_thin) = run(1000);
    assert_eq!(n_full, 1601);
    assert_eq!(n_thin, 2);
    // The simulation's metrics do not depend on the thinning, to the bit...
    assert_eq!(full, thin);
    // ...and equal those of the full trace (which has no energy account: the plant
    // integrates it); the thinned trace's own would be wrong.
    assert!(full.energy.is_some() && of_full.energy.is_none());
    assert_eq!(
        dh::core::Metrics {
            energy: None,
            ..full.clone()
        },
        of_full
    );
    assert!(of_thin.max_position_error_m.unwrap() < 0.5 * full.max_position_error_m.unwrap());
    assert!(full.total_switches() > 10 * of_thin.total_switches());
}

/// An estimator whose every prediction is infinite (a plug-in gone wrong).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct InfiniteConfig;

#[derive(Debug, Clone)]
struct Infinite;

#[typetag::serde(name = "test_infinite_estimator")]
impl dh::core::EstimatorConfig for InfiniteConfig {
    fn build(
        &self,
        _: &dh::core::ControlContext<'_>,
    ) -> dh::core::Result<Box<dyn dh::core::Estimator>> {
        Ok(Box::new(Infinite))
    }
}

impl dh::core::Estimator for Infinite {
    fn predict(&self, _: &dh::core::ChamberStep, _: &dh::core::SideCandidates, out: &mut [f64]) {
        out.fill(f64::INFINITY);
    }
    fn order(&self) -> u32 {
        1
    }
}

#[test]
fn a_non_finite_prediction_stops_the_run_naming_it() {
    let mut s = presets::paper_tracking(250.0);
    let mut c = dh::controllers::NCandSearchConfig::paper();
    c.settings.estimator = Box::new(InfiniteConfig);
    s.controller = Box::new(c);
    let e = s.simulate().unwrap_err();
    assert!(!e.is_input());
    assert!(e.to_string().contains("predicted pressure A"), "{e}");
    // A B_hat so large that the paper's estimator would overflow is refused when built.
    let mut s = presets::paper_tracking(250.0);
    let mut c = dh::controllers::NCandSearchConfig::paper();
    c.settings.bulk_modulus_estimate = 1e308;
    s.controller = Box::new(c);
    let e = s.simulate().unwrap_err();
    assert!(e.is_input(), "{e}");
    assert!(e.to_string().contains("bulk_modulus_estimate"), "{e}");
}
