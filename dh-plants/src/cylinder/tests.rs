use super::*;
use dh_core::PerPath;
use dh_valves::paper_equal_4x16;

fn prepared(c: CylinderConfig) -> Result<Cylinder> {
    let g = CylinderGeometry::paper();
    let v = paper_equal_4x16();
    c.build_plant(&PlantContext {
        geometry: &g,
        valve: &v,
    })
}

fn field_of(e: DhError) -> String {
    match e {
        DhError::InvalidParameter { field, .. } | DhError::InvalidConfig { field, .. } => field,
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn balanced_initial_pressures() {
    let c = prepared(CylinderConfig::paper(250.0)).unwrap();
    let s = c.state();
    assert!((s.pressure_a - 1e7 * 9.42477796e-4 / (1.25663706e-3 + 9.42477796e-4)).abs() < 1.0);
    assert!(s.force.abs() < 1e-9);
    assert_eq!(s.opening, PerPath::default());
    let d = c.derivative();
    assert_eq!(d, State::zeros());
}

#[test]
fn rejects_bad_parameters_naming_the_field() {
    type Change = Box<dyn Fn(&mut CylinderConfig)>;
    let cases: Vec<(&str, Change)> = vec![
        ("plant.mass", Box::new(|c| c.mass = 0.0)),
        ("plant.mass", Box::new(|c| c.mass = f64::NAN)),
        ("plant.bulk_modulus", Box::new(|c| c.bulk_modulus = -1.0)),
        (
            "plant.integration_step",
            Box::new(|c| c.integration_step = 0.0),
        ),
        (
            "plant.supply_pressure",
            Box::new(|c| c.supply_pressure = 0.0),
        ),
        (
            "plant.tank_pressure",
            Box::new(|c| c.tank_pressure = f64::INFINITY),
        ),
        (
            "plant.initial_position",
            Box::new(|c| c.initial_position = 0.6),
        ),
        (
            "plant.initial_position",
            Box::new(|c| c.initial_position = -1e-9),
        ),
        (
            "plant.initial_velocity",
            Box::new(|c| c.initial_velocity = f64::NAN),
        ),
        (
            "plant.initial_pressure_a",
            Box::new(|c| c.initial_pressure_a = Some(f64::NAN)),
        ),
        (
            "plant.initial_pressure_b",
            Box::new(|c| c.initial_pressure_b = Some(-1.0)),
        ),
        (
            "plant.encoder_resolution",
            Box::new(|c| c.encoder_resolution = -1e-5),
        ),
        (
            "plant.cavitation_pressure",
            Box::new(|c| c.cavitation_pressure = 1e5),
        ),
        (
            "plant.friction.coefficient",
            Box::new(|c| c.friction = Box::new(crate::ViscousFriction { coefficient: -1.0 })),
        ),
        (
            "plant.load.force",
            Box::new(|c| c.load = Box::new(ConstantLoad { force: f64::NAN })),
        ),
    ];
    for (field, change) in cases {
        let mut c = CylinderConfig::paper(250.0);
        change(&mut c);
        let e = prepared(c).unwrap_err().within("plant");
        assert!(e.to_string().contains(field), "{field}: {e}");
        assert_eq!(field_of(e), field);
    }
}

#[test]
fn forty_steps_per_millisecond_without_switching() {
    let mut c = prepared(CylinderConfig::paper(250.0)).unwrap();
    c.advance(1e-3).unwrap();
    assert_eq!(c.step_count(), 40);
    for _ in 0..999 {
        c.advance(1e-3).unwrap();
    }
    assert_eq!(c.step_count(), 40_000);
    assert!((c.time() - 1.0).abs() < 1e-12);
    assert!(c.valves().is_idle());
    // A command at 1 s: the paper valves start moving at 1.0025 s and stop at 1.0035 s,
    // so the next 4 ms are cut at both instants: [1, 1.0025] is 100 steps, [1.0025,
    // 1.0035] 40, [1.0035, 1.004] 20.
    c.command(&PerPath {
        pa: 1,
        at: 0,
        pb: 0,
        bt: 1,
    });
    c.advance(4e-3).unwrap();
    assert_eq!(c.step_count(), 40_000 + 160);
    let s = c.state();
    assert!((s.opening.pa - 1.0 / 16.0).abs() < 1e-12);
    assert!(s.velocity > 0.0);
}

#[test]
fn step_is_split_at_break_points() {
    let mut c = prepared(CylinderConfig::paper(250.0)).unwrap();
    c.command(&PerPath {
        pa: 0b11,
        at: 0,
        pb: 0,
        bt: 0b11,
    });
    // 1.01 ms is not a multiple of 25 us: [0, 1.01 ms] is cut into 41 equal steps.
    c.advance(1.01e-3).unwrap();
    assert_eq!(c.step_count(), 41);
    // [1.01, 2.5] ms -> 60 steps, [2.5, 3.0] -> 20.
    c.advance(1.99e-3).unwrap();
    assert_eq!(c.step_count(), 41 + 60 + 20);
    assert!((c.state().opening.bt - 0.5 * 2.0 / 16.0).abs() < 1e-12);
}

#[test]
fn sensing_quantises_the_position() {
    let mut c = CylinderConfig::paper(250.0);
    c.initial_position = 0.123_456_7;
    let c = prepared(c).unwrap();
    let m = c.sense();
    assert!((m.position - 0.12346).abs() < 1e-12);
    assert_eq!(m.velocity, 0.0);
    assert_eq!(m.supply_pressure, 1e7);
    assert_eq!(m.pressure_a, c.state().pressure_a);
}
