//! The paper's scenarios, built in code (the same systems as the `dh` binary's built-in
//! scenario files `paper-250kg`, `paper-500kg`, `paper-force-700mpa`, `paper-force-1200mpa`,
//! `binary-4x4-ncand` and `binary-4x4-exhaustive`).

use dh_controllers::{
    ExhaustiveSearchConfig, LeastSquares6Config, NCandSearchConfig, PositionPidConfig,
};
use dh_core::{CylinderGeometry, FaultHandling, QuinticSequence, RunSettings, Scenario, Sine};
use dh_plants::CylinderConfig;

/// Position tracking with the paper's controller (N_cand = 6, Heun, B_hat = 1500 MPa,
/// modified PID with velocity feed-forward around the P velocity loop) and the 4 x 16
/// equal-valve system, moving mass `mass` (kg), oil bulk modulus 1200 MPa, the quintic
/// 120 mm / 1 s trajectory (4 s in all).
pub fn paper_tracking(mass: f64) -> Scenario {
    Scenario {
        name: format!("paper-{mass}kg"),
        description: "Position tracking of the paper's section 3.4 (Fig. 10, 11)".to_owned(),
        cylinder: CylinderGeometry::paper(),
        valve: dh_valves::paper_equal_4x16(),
        plant: Box::new(CylinderConfig::paper(mass)),
        velocity_filter: Box::new(LeastSquares6Config::default()),
        controller: Box::new(NCandSearchConfig::paper()),
        outer_loop: Some(Box::new(PositionPidConfig::paper())),
        trajectory: Box::new(QuinticSequence::default()),
        run: RunSettings::default(),
        faults: Vec::new(),
        fault_handling: FaultHandling::default(),
    }
}

/// Force control with the outer loops off: m = 500 kg at x0 = 0.2 m, oil bulk modulus
/// `bulk_modulus` (Pa; the paper uses 700e6 and 1200e6), a 2 kN force sinusoid at
/// `omega` rad/s as the force reference, `duration` seconds.
pub fn paper_force(bulk_modulus: f64, omega: f64, duration: f64) -> Scenario {
    let mut plant = CylinderConfig::paper(500.0);
    plant.bulk_modulus = bulk_modulus;
    Scenario {
        name: format!("paper-force-{}mpa", bulk_modulus / 1e6),
        description: "Force control, outer loops off (the paper's Fig. 9)".to_owned(),
        plant: Box::new(plant),
        outer_loop: None,
        trajectory: Box::new(Sine {
            amplitude: 2000.0,
            angular_frequency: omega,
            offset: 0.0,
            phase: std::f64::consts::FRAC_PI_2,
            start_time: 0.0,
            length: duration,
        }),
        ..paper_tracking(500.0)
    }
}

/// Position tracking at 250 kg with the 4 x 4 binary valve ([1, 2, 4, 8] x the paper valve)
/// and either the N_cand = 6 search or the exhaustive search over all 2^16 combinations.
pub fn binary_4x4(exhaustive: bool) -> Scenario {
    let mut s = paper_tracking(250.0);
    s.valve = dh_valves::binary_4x4();
    if exhaustive {
        s.name = "binary-4x4-exhaustive".to_owned();
        s.controller = Box::new(ExhaustiveSearchConfig::paper());
    } else {
        s.name = "binary-4x4-ncand".to_owned();
    }
    s
}
