//! The fault machinery does not allocate per sample: the fault-aware searches with the
//! circulating assignment (their step, and new valve conditions after the first), and the
//! flow-balance identifier's observation (its periodic solve included), counted by the
//! kit's allocator.

use dh::controllers::FlowBalanceConfig;
use dh::core::{
    faults::{conditions_of, healthy_conditions},
    FaultIdentifier, FaultKind, ForceController, IdentifierContext, Measurements, Path,
    ValveCommand, ValveFault,
};

use crate::paper_setup::PaperSetup;

#[test]
fn fault_aware_steps_and_the_identifier_do_not_allocate() {
    let setup = PaperSetup::new();
    let (mut n_cand, mut exhaustive) = setup.searches();
    let mut identifier = FlowBalanceConfig::default()
        .build_identifier(&IdentifierContext {
            geometry: &setup.geometry,
            valve: &setup.equal,
            sample_time: 4e-3,
            sensor_period: 1e-3,
            wear_levelling: true,
        })
        .unwrap();
    // The first call builds the machinery (it may allocate).
    let healthy = healthy_conditions();
    assert!(n_cand.set_valve_conditions(&healthy) && n_cand.set_wear_levelling(true));
    assert!(exhaustive.set_valve_conditions(&healthy));
    let faulty = conditions_of(&[
        ValveFault::new(Path::PA, 3, FaultKind::StuckClosed, 0.0),
        ValveFault::new(Path::BT, 0, FaultKind::StuckOpen, 0.0),
    ]);

    let mut command = ValveCommand::default();
    let mut checksum = 0u64;
    let during = dh::testkit::allocations_during(|| {
        for k in 0..3000 {
            if k == 1000 {
                n_cand.set_valve_conditions(&faulty);
                exhaustive.set_valve_conditions(&faulty);
            }
            let t = k as f64 * 4e-3;
            let s = (7.0 * t).sin();
            let m = Measurements {
                time: t,
                position: ((0.2 + 0.05 * s) / 1e-5).round() * 1e-5,
                velocity: 0.35 * (7.0 * t).cos(),
                pressure_a: 5e6 + 4e6 * s,
                pressure_b: 5e6 - 3e6 * (3.0 * t).cos(),
                supply_pressure: 10e6,
                tank_pressure: 0.0,
            };
            let f = 3e3 * s;
            n_cand.step(&m, f, &mut command);
            checksum = checksum.wrapping_add(command.pa ^ command.bt << 8);
            for sub in 0..4 {
                let mut ms = m;
                ms.time = t + sub as f64 * 1e-3;
                identifier.observe(&ms, &command);
            }
            exhaustive.step(&m, -f, &mut command);
            checksum = checksum.wrapping_add(command.pb ^ command.at << 8);
        }
    });
    assert_eq!(
        during, 0,
        "{during} allocations during the fault-aware steps"
    );
    assert_ne!(std::hint::black_box(checksum), 0);
    assert!(identifier
        .diagnostics()
        .iter()
        .any(|(k, v)| k == "solves" && *v > 100.0));
}

/// The bench kit's controller of a `known`-fault run (the search wrapped in the schedule of
/// its faults) does not allocate per step, neither when a fault is told nor when the
/// schedule starts over as `controller_steps` cycles.
#[test]
fn the_bench_kits_known_fault_steps_do_not_allocate() {
    let mut s = dh::presets::paper_tracking(250.0);
    s.run.duration = Some(0.4);
    s.faults = vec![
        ValveFault::new(Path::PA, 3, FaultKind::StuckClosed, 0.1),
        ValveFault::new(Path::BT, 0, FaultKind::StuckOpen, 0.2),
    ];
    s.fault_handling.mode = dh::core::FaultMode::Known;
    s.fault_handling.wear_levelling = Some(true);
    let samples = dh::benchkit::record(&s).unwrap();
    let mut controller = dh::benchkit::controller(&s).unwrap();
    let mut step = dh::benchkit::controller_steps(&mut *controller, &samples);
    let during = dh::testkit::allocations_during(|| {
        for _ in 0..3 * samples.len() {
            step();
        }
    });
    assert_eq!(
        during, 0,
        "{during} allocations during the bench kit's steps"
    );
}

/// A clone of a search does not allocate where the search would not (a plain `Vec` clone
/// keeps only its length, and the searches fill their scratch within the capacity reserved
/// at build): before, a clone of the N_cand search allocated twice on its first step.
#[test]
fn cloned_searches_do_not_allocate() {
    let setup = PaperSetup::new();
    let (n_cand, exhaustive) = setup.searches();
    let faulty = conditions_of(&[ValveFault::new(Path::PA, 3, FaultKind::StuckClosed, 0.0)]);
    let searches: [(&str, Box<dyn ForceController>); 2] = [
        ("n_cand", Box::new(n_cand)),
        ("exhaustive", Box::new(exhaustive)),
    ];
    for (name, search) in searches {
        let mut told = search.clone();
        assert!(told.set_valve_conditions(&healthy_conditions()) && told.set_wear_levelling(true));
        for (what, original) in [("as built", search), ("told conditions", told)] {
            let mut clone = original.clone();
            let mut command = ValveCommand::default();
            let during = dh::testkit::allocations_during(|| {
                for k in 0..200 {
                    if k == 100 && what == "told conditions" {
                        clone.set_valve_conditions(&faulty);
                    }
                    let t = k as f64 * 4e-3;
                    let s = (7.0 * t).sin();
                    let m = Measurements {
                        time: t,
                        position: 0.2 + 0.05 * s,
                        velocity: 0.35 * (7.0 * t).cos(),
                        pressure_a: 5e6 + 4e6 * s,
                        pressure_b: 5e6 - 3e6 * (3.0 * t).cos(),
                        supply_pressure: 10e6,
                        tank_pressure: 0.0,
                    };
                    clone.step(&m, 3e3 * s, &mut command);
                }
            });
            assert_eq!(
                during, 0,
                "a clone of the {name} search {what}: {during} allocations"
            );
        }
    }
}
