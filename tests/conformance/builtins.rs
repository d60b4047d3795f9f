//! Every built-in plug-in passes the conformance kit, on random valve layouts and inputs.

use dh::controllers::{
    BackwardDifferenceConfig, DerivativeInput, Discretisation, EulerConfig, ExhaustiveSearchConfig,
    HeunConfig, LeastSquares6Config, NCandSearchConfig, PositionPidConfig, Rk4Config,
    TrajectoryEntry, VelocityLoopConfig,
};
use dh::core::{
    ControlContext, CylinderGeometry, EstimatorConfig, FilterContext, ForceControllerConfig,
    FourWayValve, OuterLoopConfig, PlantConfig, PlantContext, Valve, VelocityFilterConfig,
};
use dh::plants::{ConstantLoad, CylinderConfig, SpringLoad, ViscousFriction};
use dh::testkit::{self, strategy, Conformance};
use dh::valves::{Binary, Custom, EqualSize};
use proptest::prelude::*;

const SAMPLE_TIME: f64 = 4e-3;

fn geometry() -> CylinderGeometry {
    CylinderGeometry::paper()
}

fn ctx<'a>(geometry: &'a CylinderGeometry, valve: &'a FourWayValve) -> ControlContext<'a> {
    ControlContext {
        geometry,
        valve,
        sample_time: SAMPLE_TIME,
    }
}

fn estimators() -> Vec<Box<dyn EstimatorConfig>> {
    vec![
        Box::new(HeunConfig {}),
        Box::new(EulerConfig {}),
        Box::new(Rk4Config {}),
    ]
}

/// The force controllers: both searches, with each estimator, N_cand from 1 to all, and
/// both with a switch weight.
fn force_controllers() -> Vec<Box<dyn ForceControllerConfig>> {
    let mut switching = NCandSearchConfig::paper();
    switching.settings.switch_weight = 10.0;
    let mut switching_exhaustive = ExhaustiveSearchConfig::paper();
    switching_exhaustive.settings.switch_weight = 25.0;
    let mut v: Vec<Box<dyn ForceControllerConfig>> = vec![
        Box::new(NCandSearchConfig::paper()),
        Box::new(NCandSearchConfig::new(1)),
        Box::new(NCandSearchConfig::new(10_000)),
        Box::new(switching),
        Box::new(switching_exhaustive),
    ];
    for estimator in estimators() {
        let mut n_cand = NCandSearchConfig::new(3);
        n_cand.settings.estimator = estimator.clone();
        let mut exhaustive = ExhaustiveSearchConfig::paper();
        exhaustive.settings.estimator = estimator;
        v.push(Box::new(n_cand));
        v.push(Box::new(exhaustive));
    }
    v
}

fn outer_loops() -> Vec<Box<dyn OuterLoopConfig>> {
    let mut tustin = PositionPidConfig::paper();
    tustin.discretisation = Discretisation::Tustin;
    tustin.derivative = DerivativeInput::VelocityEstimate;
    tustin.entry = TrajectoryEntry::VelocityAccelerationFeedForward;
    let mut feed_forward = VelocityLoopConfig::paper();
    feed_forward.acceleration_feed_forward = true;
    vec![
        Box::new(PositionPidConfig::paper()),
        Box::new(tustin),
        Box::new(VelocityLoopConfig::paper()),
        Box::new(feed_forward),
    ]
}

fn filters() -> Vec<Box<dyn VelocityFilterConfig>> {
    vec![
        Box::new(LeastSquares6Config::default()),
        Box::new(BackwardDifferenceConfig::default()),
    ]
}

fn plants() -> Vec<Box<dyn PlantConfig>> {
    let mut loaded = CylinderConfig::paper(500.0);
    loaded.load = Box::new(SpringLoad {
        stiffness: 1e5,
        rest_position: 0.25,
    });
    loaded.friction = Box::new(ViscousFriction {
        coefficient: 2000.0,
    });
    let mut blocked = CylinderConfig::paper(250.0);
    blocked.blocked = true;
    blocked.load = Box::new(ConstantLoad { force: 1000.0 });
    let mut paper = CylinderConfig::paper(250.0);
    // The strategies' valves reach several times the paper's flow, and a laminar one
    // (exponent 1) with the paper's coefficient is far stiffer than the paper's: a finer step
    // keeps RK4 within its stability limit for every valve they draw (the plant refuses a step
    // that is not). 5e-6 s was refused for one draw (binary 4-bit laminar paths: 226,000 1/s
    // times the step = 1.13); the stiffest draw, 16 laminar paper valves on both paths of a
    // chamber, is about 2.8e5 1/s, 0.7 at 2.5e-6 s.
    for c in [&mut paper, &mut loaded, &mut blocked] {
        c.integration_step = 2.5e-6;
    }
    vec![Box::new(paper), Box::new(loaded), Box::new(blocked)]
}

/// Runs `check` on every plug-in of `list`, naming the plug-in that fails.
fn each<T: ?Sized + std::fmt::Debug>(
    list: &[Box<T>],
    mut check: impl FnMut(&T) -> Conformance,
) -> Result<(), TestCaseError> {
    for p in list {
        check(p).map_err(|e| TestCaseError::fail(format!("{p:?}: {e}")))?;
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn force_controllers_conform(
        valve in strategy::four_way_valve(),
        inputs in strategy::control_inputs(geometry(), 1..8),
    ) {
        let g = geometry();
        let ctx = ctx(&g, &valve);
        each(&force_controllers(), |c| testkit::force_controller::conforms(c, &ctx, &inputs))?;
        each(&force_controllers(), |c| testkit::force_controller::no_allocation(c, &ctx, &inputs))?;
    }

    #[test]
    fn estimators_conform(
        valve in strategy::four_way_valve(),
        inputs in proptest::collection::vec(strategy::measurements(geometry()), 1..6),
    ) {
        let g = geometry();
        let ctx = ctx(&g, &valve);
        each(&estimators(), |e| testkit::estimator::conforms(e, &ctx, &inputs))?;
        each(&estimators(), |e| testkit::estimator::no_allocation(e, &ctx, &inputs))?;
    }

    #[test]
    fn outer_loops_conform(inputs in strategy::outer_loop_inputs(geometry(), 1..32)) {
        let (g, valve) = (geometry(), dh::valves::paper_equal_4x16());
        let ctx = ctx(&g, &valve);
        each(&outer_loops(), |o| testkit::outer_loop::conforms(o, &ctx, &inputs))?;
        each(&outer_loops(), |o| testkit::outer_loop::no_allocation(o, &ctx, &inputs))?;
    }

    #[test]
    fn velocity_filters_conform(
        positions in strategy::positions(geometry(), 1..32),
        initial in 0.0..=0.5f64,
    ) {
        let ctx = FilterContext { sample_time: 1e-3, initial_position: initial };
        each(&filters(), |f| testkit::velocity_filter::conforms(f, &ctx, &positions))?;
        each(&filters(), |f| testkit::velocity_filter::no_allocation(f, &ctx, &positions))?;
    }

    #[test]
    fn valves_conform(valve in strategy::dfcu()) {
        testkit::valve::conforms(valve.as_ref(), 21e6)?;
    }

    #[test]
    fn plants_conform(
        (valve, inputs) in strategy::four_way_valve()
            .prop_flat_map(|v| {
                let inputs = strategy::plant_inputs(&v, 1..6);
                (Just(v), inputs)
            }),
    ) {
        let g = geometry();
        let ctx = PlantContext { geometry: &g, valve: &valve };
        each(&plants(), |p| testkit::plant::conforms(p, &ctx, &inputs))?;
    }
}

#[test]
fn the_preset_valves_conform() {
    let valves: Vec<Box<dyn Valve>> = vec![
        Box::new(EqualSize::paper()),
        Box::new(Binary::paper_4bit()),
        Box::new(Custom::paper_with_faulty(8, &[2, 5])),
        Box::new(Custom::scaled_paper(&[1.0, 2.0, 3.0, 5.0, 8.0])),
    ];
    for v in &valves {
        testkit::valve::conforms(v.as_ref(), 21e6).unwrap();
    }
}

#[test]
fn bad_descriptions_name_their_field() {
    let g = geometry();
    let valve = dh::valves::paper_equal_4x16();
    let ctx = ctx(&g, &valve);
    let mut exhaustive = ExhaustiveSearchConfig::paper();
    exhaustive.settings.force_weight = -1.0;
    let mut switching = NCandSearchConfig::paper();
    switching.settings.switch_weight = f64::NAN;
    let bad: Vec<Box<dyn ForceControllerConfig>> = vec![
        Box::new(NCandSearchConfig::new(0)),
        Box::new(exhaustive),
        Box::new(switching),
    ];
    for c in &bad {
        testkit::force_controller::errors_name_field(c.as_ref(), &ctx).unwrap();
    }
    let mut pid = PositionPidConfig::paper();
    pid.pid.kp = -1.0;
    testkit::error_names_field(pid.build(&ctx)).unwrap();
    let mut velocity = VelocityLoopConfig::paper();
    velocity.gain = 0.0;
    testkit::error_names_field(velocity.build(&ctx)).unwrap();
    let filter_ctx = FilterContext {
        sample_time: 0.0,
        initial_position: 0.2,
    };
    testkit::error_names_field(LeastSquares6Config::default().build(&filter_ctx)).unwrap();
    testkit::error_names_field(BackwardDifferenceConfig::default().build(&filter_ctx)).unwrap();
    let plant_ctx = PlantContext {
        geometry: &g,
        valve: &valve,
    };
    testkit::error_names_field(CylinderConfig::paper(-1.0).build(&plant_ctx)).unwrap();
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// The strategies draw what they promise.
    #[test]
    fn the_strategies_stay_in_their_ranges(
        m in strategy::measurements(geometry()),
        f in strategy::force_reference(geometry()),
        valve in strategy::four_way_valve(),
    ) {
        let g = geometry();
        prop_assert!((0.0..=g.stroke).contains(&m.position));
        prop_assert!(m.velocity.abs() <= strategy::MAX_SPEED);
        prop_assert!(m.tank_pressure <= m.pressure_a && m.pressure_a <= m.supply_pressure);
        prop_assert!(m.tank_pressure <= m.pressure_b && m.pressure_b <= m.supply_pressure);
        prop_assert!(f.abs() <= 1.25 * strategy::MAX_SUPPLY_PRESSURE * g.area_a());
        let tables = dh::core::build_tables(&valve).unwrap();
        let combinations: usize = dh::core::Path::ALL.iter().map(|&p| tables.get(p).len()).product();
        prop_assert!(combinations <= 1 << 16);
    }
}

#[test]
fn built_in_trajectories_friction_and_loads_conform() {
    use dh::core::{FrictionModel, LoadModel};
    use dh::core::{QuinticSequence, Sine, Step, Trajectory};
    use dh::plants::{NoFriction, PaperFriction};
    use dh::testkit::models::{friction_opposes_motion, load_finite, trajectory_finite};
    let trajectories: Vec<Box<dyn Trajectory>> = vec![
        Box::new(QuinticSequence::default()),
        Box::new(Sine {
            amplitude: 1000.0,
            angular_frequency: 100.0,
            offset: 2000.0,
            phase: 0.3,
            start_time: 0.1,
            length: 2.0,
        }),
        Box::new(Step {
            initial: 0.0,
            final_value: 0.2,
            time: 0.5,
            length: 1.0,
        }),
    ];
    for t in &trajectories {
        trajectory_finite(t.as_ref(), 4.0).unwrap_or_else(|e| panic!("{t:?}: {e}"));
    }
    let frictions: Vec<Box<dyn FrictionModel>> = vec![
        Box::new(PaperFriction::paper()),
        Box::new(ViscousFriction::default()),
        Box::new(NoFriction {}),
    ];
    for f in &frictions {
        friction_opposes_motion(f.as_ref(), 0.5).unwrap_or_else(|e| panic!("{f:?}: {e}"));
    }
    let loads: Vec<Box<dyn LoadModel>> = vec![
        Box::new(ConstantLoad { force: -500.0 }),
        Box::new(SpringLoad {
            stiffness: 1e5,
            rest_position: 0.2,
        }),
    ];
    for l in &loads {
        load_finite(l.as_ref(), 4.0, 0.5, 0.5).unwrap_or_else(|e| panic!("{l:?}: {e}"));
    }
}

/// The input sequence on which the exhaustive search once panicked in `extreme_inputs`
/// (an index out of bounds in dh-controllers/src/force/prune.rs, on a force reference of
/// 1e308 after NaN and infinite inputs: a guessed bound had emptied the rows or columns;
/// the paper's valve, Heun's estimator, the four inputs drawn here).
#[test]
fn exhaustive_search_survives_extreme_inputs() {
    let g = geometry();
    let valve = dh::valves::paper_equal_4x16();
    let ctx = ctx(&g, &valve);
    let inputs = {
        use proptest::strategy::ValueTree;
        strategy::control_inputs(g, 4)
            .new_tree(&mut proptest::test_runner::TestRunner::deterministic())
            .expect("the strategy draws")
            .current()
    };
    for c in force_controllers() {
        testkit::force_controller::extreme_inputs(c.as_ref(), &ctx, &inputs)
            .unwrap_or_else(|e| panic!("{c:?}: {e}"));
    }
}
