//! Every plug-in of the crate passes dh's conformance kit (`dh::testkit`), on random valve
//! layouts and inputs, including the no-allocation checks (this test binary installs the
//! kit's counting allocator).

use dh::plugin::*;
use dh::testkit::{self, proptest, strategy};
use dh_example_fibonacci::{Fibonacci, MidpointConfig, PdPositionConfig, SwitchingNCandConfig};
use proptest::prelude::*;

dh::testkit::counting_allocator!();

fn switching(weight: f64) -> SwitchingNCandConfig {
    let mut search = SearchSettings::paper();
    search.estimator = Box::new(MidpointConfig {});
    SwitchingNCandConfig {
        n_cand: 4,
        switch_weight: weight,
        search,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn the_switching_search_conforms(
        valve in strategy::four_way_valve(),
        inputs in strategy::control_inputs(CylinderGeometry::paper(), 1..8),
        weight in 0.0..50.0f64,
    ) {
        let geometry = CylinderGeometry::paper();
        let ctx = ControlContext { geometry: &geometry, valve: &valve, sample_time: 4e-3 };
        testkit::force_controller::conforms(&switching(weight), &ctx, &inputs)?;
        testkit::force_controller::no_allocation(&switching(weight), &ctx, &inputs)?;
    }

    #[test]
    fn the_midpoint_estimator_conforms(
        valve in strategy::four_way_valve(),
        inputs in proptest::collection::vec(strategy::measurements(CylinderGeometry::paper()), 1..6),
    ) {
        let geometry = CylinderGeometry::paper();
        let ctx = ControlContext { geometry: &geometry, valve: &valve, sample_time: 4e-3 };
        testkit::estimator::conforms(&MidpointConfig {}, &ctx, &inputs)?;
        testkit::estimator::no_allocation(&MidpointConfig {}, &ctx, &inputs)?;
    }

    #[test]
    fn the_pd_loop_conforms(inputs in strategy::outer_loop_inputs(CylinderGeometry::paper(), 1..16)) {
        let (geometry, valve) = (CylinderGeometry::paper(), dh::valves::paper_equal_4x16());
        let ctx = ControlContext { geometry: &geometry, valve: &valve, sample_time: 4e-3 };
        testkit::outer_loop::conforms(&PdPositionConfig::default(), &ctx, &inputs)?;
        testkit::outer_loop::no_allocation(&PdPositionConfig::default(), &ctx, &inputs)?;
    }

    #[test]
    fn the_fibonacci_valve_conforms(count in 1usize..7) {
        let v = Fibonacci { count, unit: dh::valves::ValveSpec::paper() };
        testkit::valve::table_builds(&v)?;
        testkit::valve::flows_monotone(&v, 21e6)?;
    }
}

#[test]
fn bad_values_are_named() {
    let (geometry, valve) = (CylinderGeometry::paper(), dh::valves::paper_equal_4x16());
    let ctx = ControlContext {
        geometry: &geometry,
        valve: &valve,
        sample_time: 4e-3,
    };
    testkit::force_controller::errors_name_field(&switching(-1.0), &ctx).unwrap();
    let bad = PdPositionConfig {
        kp: 0.0,
        ..PdPositionConfig::default()
    };
    testkit::error_names_field(bad.build(&ctx)).unwrap();
}
