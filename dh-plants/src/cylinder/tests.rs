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

/// Every valve of PA and BT open: the piston extends at full speed.
const EXTEND: PerPath<u64> = PerPath {
    pa: 0xffff,
    at: 0,
    pb: 0,
    bt: 0xffff,
};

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

/// Issue 13, section 4: finite values that no physical plant has are refused when the plant
/// is built, naming the field; each was accepted before.
#[test]
fn absurd_but_finite_parameters_are_refused() {
    type Case = (&'static str, &'static str, fn(&mut CylinderConfig));
    let cases: [Case; 8] = [
        ("plant.supply_pressure", "1e9 Pa", |c| {
            c.supply_pressure = 1e308
        }),
        ("plant.cavitation_pressure", "1e9 Pa", |c| {
            c.cavitation_pressure = -1e300
        }),
        ("plant.initial_pressure_a", "supply_pressure", |c| {
            c.initial_pressure_a = Some(2e7)
        }),
        (
            "plant.initial_velocity",
            "fastest the valve can drive",
            |c| c.initial_velocity = 1e6,
        ),
        (
            "plant.initial_velocity",
            "fastest the valve can drive",
            |c| c.initial_velocity = -0.6,
        ),
        ("plant.load", "largest force the cylinder can exert", |c| {
            c.load = Box::new(ConstantLoad { force: 1e20 })
        }),
        ("plant.integration_step", "RK4 would be unstable", |c| {
            c.mass = 1e-9
        }),
        ("plant.integration_step", "RK4 would be unstable", |c| {
            c.bulk_modulus = 1e15
        }),
    ];
    for (field, why, change) in cases {
        let mut c = CylinderConfig::paper(250.0);
        change(&mut c);
        let e = prepared(c).unwrap_err().within("plant");
        let text = e.to_string();
        assert!(text.contains(why), "{field}: {text}");
        assert!(text.len() < 600, "{text}");
        assert_eq!(field_of(e), field);
    }
    // The paper's plant and its 500 kg twin are far inside every limit.
    let paper = CylinderConfig::paper(250.0);
    let g = CylinderGeometry::paper();
    let tables = dh_core::build_tables(&paper_equal_4x16()).unwrap();
    let l = limits::CylinderLimits::of(&paper, &g, &tables);
    assert!((l.speed_m_per_s - 0.531).abs() < 1e-3, "{l:?}");
    assert!(paper.integration_step * l.eigenvalue_per_s < 0.01, "{l:?}");
    assert!(prepared(CylinderConfig::paper(500.0)).is_ok());
    // The largest valid values pass: the valve's top speed, pressures at the supply.
    let mut c = CylinderConfig::paper(250.0);
    c.initial_velocity = -l.speed_m_per_s;
    c.initial_pressure_b = Some(c.supply_pressure);
    assert!(prepared(c).is_ok());
}

/// A piston diameter of 40 m (instead of 40 mm) makes the 25 us step unstable: refused,
/// with the longest step that passes, and that step does run.
#[test]
fn a_step_too_long_for_the_hydraulic_stiffness_is_refused() {
    let g = CylinderGeometry {
        piston_diameter: 40.0,
        rod_diameter: 20.0,
        ..CylinderGeometry::paper()
    };
    let v = paper_equal_4x16();
    let ctx = PlantContext {
        geometry: &g,
        valve: &v,
    };
    let e = CylinderConfig::paper(250.0).build_plant(&ctx).unwrap_err();
    let text = e.to_string();
    assert_eq!(e.field(), Some("integration_step"), "{text}");
    let hint: f64 = text
        .split("integration_step <= ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{text}"));
    let mut c = CylinderConfig::paper(250.0);
    c.integration_step = hint;
    let mut plant = c.build_plant(&ctx).unwrap();
    plant.command(&EXTEND);
    plant.advance(2e-4).unwrap();
    let s = plant.state();
    assert!(s.pressure_a <= 1e7 * 1.01 && s.pressure_a >= 0.0, "{s:?}");
}

/// A friction law far too steep for the step is refused when the plant is built, naming
/// the step and the longest that passes.
#[test]
fn friction_too_steep_for_the_step_is_refused() {
    let mut c = CylinderConfig::paper(250.0);
    c.friction = Box::new(crate::PaperFriction {
        coulomb_force: 1e20,
        ..crate::PaperFriction::paper()
    });
    let e = prepared(c).unwrap_err();
    assert_eq!(e.field(), Some("integration_step"), "{e}");
    assert!(
        e.to_string().contains("too long for the friction law"),
        "{e}"
    );
    // The paper's friction: 7e6 N s/m at rest, 1.5 x 100 kg / 7e6 = 2.14e-5 s passes.
    let mut c = CylinderConfig::paper(100.0);
    let e = prepared(c.clone()).unwrap_err();
    assert!(
        e.to_string().contains("integration_step <= 0.0000214 s"),
        "{e}"
    );
    c.integration_step = 2.14e-5;
    prepared(c.clone()).unwrap();
    // A blocked rod is not moved by friction: no check.
    c.integration_step = 1e-3;
    c.blocked = true;
    prepared(c).unwrap();
    // The paper's masses pass at the default step.
    prepared(CylinderConfig::paper(250.0)).unwrap();
}

/// Coulomb friction never adds energy, even one too steep for the step that the build's
/// check did not see (a law steep only between the speeds it looks at): with 1e20 N the
/// piston sticks (it accelerated to 2.3e10 m/s before), and a piston coasting against
/// friction only slows down.
#[test]
fn friction_can_stop_the_piston_but_never_reverse_or_speed_it_up() {
    let stiff = || -> Box<dyn FrictionModel> {
        Box::new(crate::PaperFriction {
            coulomb_force: 1e20,
            ..crate::PaperFriction::paper()
        })
    };
    let mut plant = prepared(CylinderConfig::paper(250.0)).unwrap();
    plant.friction = stiff();
    plant.command(&EXTEND);
    for _ in 0..200 {
        plant.advance(1e-3).unwrap();
        let s = plant.state();
        assert_eq!(s.velocity, 0.0, "{s:?}");
        assert_eq!(s.position, 0.2);
        assert!(s.pressure_a <= 1e7 && s.pressure_b >= 0.0, "{s:?}");
    }
    assert!(plant.sticks > 0);
    // Coasting: closed valves, an initial speed, friction far too stiff for the step (a
    // 10 g mass: 7e6 N s/m x 25 us / 0.01 kg = 17500): the speed never grows, the piston
    // stops and stays.
    let mut c = CylinderConfig::paper(0.01);
    c.initial_velocity = 0.1;
    // So soft an oil that the chambers push back with next to nothing.
    c.bulk_modulus = 1.0;
    c.friction = Box::new(crate::ViscousFriction { coefficient: 0.0 });
    let mut plant = prepared(c).unwrap();
    plant.friction = Box::new(crate::PaperFriction::paper());
    let mut speed = 0.1_f64;
    for _ in 0..100 {
        plant.advance(1e-4).unwrap();
        let v = plant.state().velocity;
        assert!(v.abs() <= speed + 1e-12, "{v} after {speed}");
        speed = v.abs();
    }
    assert!(speed < 1e-3, "{speed}");
    // The kinetic energy a hold takes is in the account, so the mechanical side closes
    // (to the integration's error) on the 0.5 m 0.1^2 = 5e-5 J the piston started with.
    let e = plant.energy_integrals();
    assert!(plant.sticks > 0);
    assert!(
        (e.friction_hold_loss - 0.5 * 0.01 * 0.1 * 0.1).abs() < 1e-15,
        "{e:?}"
    );
    assert_eq!(e.kinetic_change, -e.friction_hold_loss);
    assert!(
        e.mechanical_residual().abs() <= 1e-9 * e.friction_hold_loss,
        "{e:?}"
    );
    // The paper's plant resolves its friction: no step sticks in a switching second.
    let mut plant = prepared(CylinderConfig::paper(250.0)).unwrap();
    for k in 0..250u64 {
        let code = if k % 50 < 25 { 0x00ff } else { 0 };
        plant.command(&PerPath {
            pa: code,
            at: 0xff00 ^ code,
            pb: 0xff00 ^ code,
            bt: code,
        });
        plant.advance(4e-3).unwrap();
    }
    assert_eq!(plant.sticks, 0);
    assert!(plant.state().position != 0.2);
}

/// A state beyond the model's bounds stops the run with the time, the quantity and the
/// value: a bulk modulus made unstable after the checks, a load made absurd after them.
#[test]
fn an_unstable_run_stops_at_the_bounds() {
    let mut plant = prepared(CylinderConfig::paper(250.0)).unwrap();
    plant.model.bulk_modulus = 1e17;
    plant.command(&EXTEND);
    let e = (0..100)
        .find_map(|_| plant.advance(1e-3).err())
        .expect("diverges");
    match &e {
        DhError::StateOutOfBounds {
            quantity, value, ..
        } => {
            assert!(quantity.contains("speed"), "{e}");
            assert!(value.is_finite());
        }
        other => panic!("{other}"),
    }
    assert!(!e.is_input());
    let mut plant = prepared(CylinderConfig::paper(250.0)).unwrap();
    plant.set_load_unchecked(Box::new(ConstantLoad { force: -1e25 }));
    let e = plant.advance(1e-3).unwrap_err();
    assert!(
        matches!(e, DhError::StateOutOfBounds { quantity, .. } if quantity.contains("position")),
        "{e}"
    );
    assert!(plant.state().position.is_finite());
}

/// Found by the mutation test: a 1e300 m piston overflowed its area to infinity and the
/// stability estimate to NaN, which passed; a viscous coefficient of 1e300 overflowed the
/// step instead of holding the piston.
#[test]
fn overflowing_parameters_are_refused_or_held() {
    let g = CylinderGeometry {
        piston_diameter: 1e300,
        ..CylinderGeometry::paper()
    };
    let e = g.validate().unwrap_err();
    assert_eq!(e.field(), Some("piston_diameter"), "{e}");
    // Refused at build (too steep for the step); past that check, held.
    let mut c = CylinderConfig::paper(500.0);
    c.friction = Box::new(crate::ViscousFriction { coefficient: 1e300 });
    assert_eq!(prepared(c).unwrap_err().field(), Some("integration_step"));
    let mut plant = prepared(CylinderConfig::paper(500.0)).unwrap();
    plant.friction = Box::new(crate::ViscousFriction { coefficient: 1e300 });
    plant.command(&EXTEND);
    for _ in 0..10 {
        plant.advance(1e-3).unwrap();
    }
    assert_eq!(plant.state().position, 0.2);
    assert!(plant.sticks > 0);
}

/// The opt-in fast flow law follows the exact run within rounding over a switching second,
/// and is a scenario choice that a scenario leaves out by default.
/// The command of sample `k` of the switching runs: 25 samples extending (0x00ff on PA
/// and BT), 25 retracting (0x000f), and so on.
fn switching_command(k: u64) -> PerPath<u64> {
    let code = if k % 50 < 25 { 0x00ff } else { 0x000f };
    PerPath {
        pa: code,
        at: 0xff00 ^ code,
        pb: 0xff00 ^ code,
        bt: code,
    }
}

#[test]
fn the_fast_flow_law_follows_the_exact_one() {
    let mut exact = prepared(CylinderConfig::paper(250.0)).unwrap();
    let mut fast = prepared(CylinderConfig {
        flow_law: FlowLaw::Fast,
        ..CylinderConfig::paper(250.0)
    })
    .unwrap();
    assert_eq!(fast.valves().flow_law(), FlowLaw::Fast);
    for k in 0..250u64 {
        let command = switching_command(k);
        for plant in [&mut exact, &mut fast] {
            plant.command(&command);
            plant.advance(4e-3).unwrap();
        }
        let (e, f) = (exact.state_vector(), fast.state_vector());
        assert!((e[POSITION] - f[POSITION]).abs() <= 1e-12, "{k}: {e} {f}");
        for i in [PRESSURE_A, PRESSURE_B] {
            assert!(
                (e[i] - f[i]).abs() <= 1e-9 * e[i].abs().max(1.0),
                "{k}: {e} {f}"
            );
        }
    }
    assert!(
        exact.state_vector() != fast.state_vector(),
        "the laws differ"
    );
    let text = toml::to_string(&CylinderConfig::paper(250.0)).unwrap();
    // Written out like every other default (`--resolved`, `scenario.toml`).
    assert!(text.contains("flow_law = \"exact\""), "{text}");
    let c: CylinderConfig = toml::from_str("flow_law = \"fast\"").unwrap();
    assert_eq!(c.flow_law, FlowLaw::Fast);
    let e = toml::from_str::<CylinderConfig>("flow_law = \"quick\"").unwrap_err();
    assert!(e.to_string().contains("exact"), "{e}");
    // A number or a table is not a flow law's name.
    for bad in ["flow_law = 1", "flow_law = { fast = {} }"] {
        let e = toml::from_str::<CylinderConfig>(bad)
            .unwrap_err()
            .to_string();
        assert!(e.contains("string"), "{bad}: {e}");
    }
}

/// A constant load that does not say so ([`LoadModel::constant_force`] is `None`): the
/// plant calls it at every stage.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct OpaqueConstantLoad {
    force: f64,
}

#[typetag::serde(name = "test_opaque_constant")]
impl LoadModel for OpaqueConstantLoad {
    fn validate(&self) -> Result<()> {
        Ok(())
    }

    fn force(&self, _t: f64, _x: f64, _v: f64) -> f64 {
        self.force
    }
}

/// The loop for a constant load ([`model::ConstantForce`]) runs bit for bit as the loop
/// that calls the load plug-in, over switching seconds with the load pushing either way.
#[test]
fn a_constant_load_runs_as_the_plug_in_call_would() {
    for force in [0.0, 1500.0, -800.0] {
        assert_eq!(ConstantLoad { force }.constant_force(), Some(force));
        let with = |load: Box<dyn LoadModel>| {
            prepared(CylinderConfig {
                load,
                ..CylinderConfig::paper(250.0)
            })
            .unwrap()
        };
        let mut known = with(Box::new(ConstantLoad { force }));
        let mut opaque = with(Box::new(OpaqueConstantLoad { force }));
        assert_eq!(opaque.load.constant_force(), None);
        for k in 0..250u64 {
            let command = switching_command(k);
            for plant in [&mut known, &mut opaque] {
                plant.command(&command);
                plant.advance(4e-3).unwrap();
            }
            let bits = |p: &Cylinder| p.state_vector().map(f64::to_bits);
            assert_eq!(bits(&known), bits(&opaque), "{force} N, {k}");
        }
        assert_eq!(known.energy_integrals(), opaque.energy_integrals());
        assert_eq!(known.step_count(), opaque.step_count());
    }
}
