//! The per-sample methods of the built-in controllers (with and without the switching
//! penalty) and the plant's steps with its energy account do not allocate: many control
//! steps with varying measurements, counted by the kit's allocator
//! ([`dh::testkit::allocations_during`]), make no allocation. The kit counts only the
//! allocations of the thread that runs the steps: the test harness's own threads (output
//! capture, the slow-test timer) may allocate at any time, as seen on CI.

use dh::controllers::{
    ExhaustiveSearchConfig, ForceController, ForceControllerConfig, LeastSquares6Config,
    NCandSearchConfig, OuterLoopConfig, PositionPidConfig, VelocityFilterConfig,
};
use dh::core::{FilterContext, Measurements, Reference, ValveCommand};

use crate::paper_setup::PaperSetup;

#[test]
fn control_steps_do_not_allocate() {
    let setup = PaperSetup::new();
    let (equal, binary) = (&setup.equal, &setup.binary);
    let (mut n_cand, mut exhaustive) = setup.searches();
    let mut pid = PositionPidConfig::paper().build(&setup.ctx(equal)).unwrap();
    let mut filter = LeastSquares6Config::default()
        .build(&FilterContext {
            sample_time: 1e-3,
            initial_position: 0.2,
        })
        .unwrap();
    // The same through the trait objects a simulator holds, with the switching penalty
    // (its per-side costs are recomputed every step).
    let mut switching = NCandSearchConfig::paper();
    switching.settings.switch_weight = 10.0;
    let mut boxed: Box<dyn ForceController> = switching.build(&setup.ctx(equal)).unwrap();
    let mut switching = ExhaustiveSearchConfig::paper();
    switching.settings.switch_weight = 10.0;
    let mut switching_exhaustive = switching.build(&setup.ctx(binary)).unwrap();

    let mut command = ValveCommand::default();
    let mut checksum = 0u64;
    let during = dh::testkit::allocations_during(|| {
        for k in 0..2000 {
            let t = k as f64 * 4e-3;
            let s = (7.0 * t).sin();
            let x_true = 0.2 + 0.05 * s;
            for sub in 0..4 {
                // 1 ms sensor samples, quantised to 10 um.
                let x = ((x_true + 1e-4 * sub as f64) / 1e-5).round() * 1e-5;
                filter.update(x);
            }
            let m = Measurements {
                time: t,
                position: (x_true / 1e-5).round() * 1e-5,
                velocity: filter.update(x_true),
                pressure_a: 5e6 + 4e6 * s,
                pressure_b: 5e6 - 3e6 * (3.0 * t).cos(),
                supply_pressure: 10e6 - 1e5 * s,
                tank_pressure: 1e4 * (k % 3) as f64,
            };
            let r = Reference {
                value: 0.2 + 0.05 * (7.0 * (t + 0.01)).sin(),
                rate: 0.35 * (7.0 * t).cos(),
                acceleration: -2.45 * s,
            };
            let f = pid.force_reference(&m, &r);
            n_cand.step(&m, f, &mut command);
            checksum = checksum.wrapping_add(command.pa ^ command.bt << 8);
            exhaustive.step(&m, -f, &mut command);
            checksum = checksum.wrapping_add(command.pb ^ command.at << 8);
            boxed.step(&m, f, &mut command);
            checksum = checksum.wrapping_add(command.pa);
            switching_exhaustive.step(&m, f, &mut command);
            checksum = checksum.wrapping_add(command.bt);
            checksum = checksum.wrapping_add(n_cand.prediction().force.to_bits() >> 40);
        }
    });
    assert_eq!(during, 0, "{during} allocations during the control steps");
    // The loop did real work (and the optimiser could not drop it).
    assert_ne!(std::hint::black_box(checksum), 0);
}

#[test]
fn plant_steps_with_the_energy_account_do_not_allocate() {
    use dh::core::{PerPath, PlantConfig, PlantContext};
    let setup = PaperSetup::new();
    let mut plant = dh::plants::CylinderConfig::paper(250.0)
        .build(&PlantContext {
            geometry: &setup.geometry,
            valve: &setup.equal,
        })
        .unwrap();
    let mut supply = 0.0;
    let during = dh::testkit::allocations_during(|| {
        for k in 0..500u64 {
            if k % 4 == 0 {
                let n = (k / 4) % 17;
                let code = (1u64 << n) - 1;
                plant.command(&PerPath {
                    pa: code,
                    at: 0xffff >> n,
                    pb: 0xffff >> (16 - n),
                    bt: code >> 1,
                });
            }
            plant.advance(1e-3).unwrap();
            supply += plant.energy().map_or(0.0, |e| e.supply);
        }
    });
    assert_eq!(during, 0, "{during} allocations during the plant steps");
    assert!(std::hint::black_box(supply) > 0.0);
}
