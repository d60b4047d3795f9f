//! proptest strategies for the inputs of the conformance checks: measurements, force and
//! motion references, position samples, valve layouts and valve commands.
//!
//! The ranges: supply pressure 5 ... 21 MPa, tank pressure 0 ... 0.5 MPa, chamber pressures
//! between tank and supply, the position anywhere in the stroke, velocities within
//! +-0.5 m/s, force references within +-1.25 times the largest force the supply can make.
//! The ends of each range (a closed chamber at tank pressure, the piston at an end stop, at
//! rest) are drawn often, not only by chance.
//!
//! The valve layouts are four-way valves of equal-size, binary and custom DFCUs, each with
//! at most 16 openings, so that even the exhaustive search over all four-way combinations
//! (at most 2^16) builds and runs fast.

use proptest::collection::{vec, SizeRange};
use proptest::prelude::*;

use crate::core::{
    build_tables, CylinderGeometry, FourWayValve, Measurements, PerPath, Reference, Valve,
    ValveCommand,
};
use crate::valves::{Binary, Custom, CustomValve, EqualSize, ValveSpec};

/// Least supply pressure drawn (Pa).
pub const MIN_SUPPLY_PRESSURE: f64 = 5e6;
/// Greatest supply pressure drawn (Pa).
pub const MAX_SUPPLY_PRESSURE: f64 = 21e6;
/// Greatest tank pressure drawn (Pa).
pub const MAX_TANK_PRESSURE: f64 = 0.5e6;
/// Greatest speed drawn (m/s).
pub const MAX_SPEED: f64 = 0.5;

/// A fraction in [0, 1], exactly 0 or 1 one time in five.
fn fraction() -> impl Strategy<Value = f64> {
    prop_oneof![1 => Just(0.0), 1 => Just(1.0), 8 => 0.0..=1.0f64]
}

/// A value in [-max, max], exactly 0 one time in ten.
fn symmetric(max: f64) -> impl Strategy<Value = f64> {
    prop_oneof![1 => Just(0.0), 9 => -max..=max]
}

/// Measurements of `geometry`'s cylinder: supply and tank pressures in the kit's ranges,
/// chamber pressures between them, the position in the stroke, the velocity within
/// +-0.5 m/s, the time in [0, 10] s.
pub fn measurements(geometry: CylinderGeometry) -> impl Strategy<Value = Measurements> {
    (
        0.0..=10.0f64,
        fraction(),
        symmetric(MAX_SPEED),
        (fraction(), fraction()),
        MIN_SUPPLY_PRESSURE..=MAX_SUPPLY_PRESSURE,
        prop_oneof![Just(0.0), 0.0..=MAX_TANK_PRESSURE],
    )
        .prop_map(
            move |(time, x, velocity, (a, b), supply, tank)| Measurements {
                time,
                position: x * geometry.stroke,
                velocity,
                pressure_a: (tank + a * (supply - tank)).clamp(tank, supply),
                pressure_b: (tank + b * (supply - tank)).clamp(tank, supply),
                supply_pressure: supply,
                tank_pressure: tank,
            },
        )
}

/// A force reference (N) for `geometry`'s cylinder: within +-1.25 times the largest force
/// the greatest supply pressure can make, so that some cannot be reached.
pub fn force_reference(geometry: CylinderGeometry) -> impl Strategy<Value = f64> {
    symmetric(1.25 * MAX_SUPPLY_PRESSURE * geometry.area_a().max(geometry.area_b()))
}

/// A force controller's inputs: `len` samples of [`measurements`] and [`force_reference`].
pub fn control_inputs(
    geometry: CylinderGeometry,
    len: impl Into<SizeRange>,
) -> impl Strategy<Value = Vec<(Measurements, f64)>> {
    vec((measurements(geometry), force_reference(geometry)), len)
}

/// A motion reference: the position in the stroke, the rate within +-0.5 m/s, the
/// acceleration within +-10 m/s^2.
pub fn motion_reference(geometry: CylinderGeometry) -> impl Strategy<Value = Reference> {
    (fraction(), symmetric(MAX_SPEED), symmetric(10.0)).prop_map(move |(x, rate, acceleration)| {
        Reference {
            value: x * geometry.stroke,
            rate,
            acceleration,
        }
    })
}

/// An outer loop's inputs: `len` samples of [`measurements`] and [`motion_reference`].
pub fn outer_loop_inputs(
    geometry: CylinderGeometry,
    len: impl Into<SizeRange>,
) -> impl Strategy<Value = Vec<(Measurements, Reference)>> {
    vec((measurements(geometry), motion_reference(geometry)), len)
}

/// A velocity filter's inputs: `len` position samples (m) in the stroke, each within 1 mm
/// of the previous one (at most 1 m/s at 1 ms), quantised to 10 um, as an encoder reads.
pub fn positions(
    geometry: CylinderGeometry,
    len: impl Into<SizeRange>,
) -> impl Strategy<Value = Vec<f64>> {
    (fraction(), vec(symmetric(1e-3), len)).prop_map(move |(start, steps)| {
        let mut x = start * geometry.stroke;
        steps
            .into_iter()
            .map(|dx| {
                x = (x + dx).clamp(0.0, geometry.stroke);
                (x / 1e-5).round() * 1e-5
            })
            .collect()
    })
}

/// A valve of the paper's miniature class, `scale` times its capacity, with its exponent,
/// choking ratio, delay and ramp drawn from a few values.
fn valve_spec(scale: f64) -> impl Strategy<Value = ValveSpec> {
    (
        prop::sample::select(vec![0.53, 0.5, 1.0, 0.7]),
        prop::sample::select(vec![0.3, 0.0, 0.5]),
        prop::sample::select(vec![2.5e-3, 0.0, 1e-3]),
        prop::sample::select(vec![1e-3, 0.0, 0.5e-3]),
    )
        .prop_map(move |(exponent, choke_ratio, delay, ramp)| {
            let paper = ValveSpec::paper();
            let k = paper.coefficient().expect("the paper valve is valid");
            ValveSpec {
                flow_coefficient: Some(scale * k),
                nominal_flow_l_per_min: None,
                nominal_pressure_drop_mpa: None,
                exponent,
                choke_ratio,
                delay,
                ramp,
            }
        })
}

/// One DFCU with at most 16 openings: equal-size (1 ... 6 valves, up to 7 openings), binary
/// (1 ... 4 bits), or custom (1 ... 4 valves of their own sizes and flow laws, the size
/// given or defaulted) with every code or a listed, shuffled subset of the codes.
pub fn dfcu() -> impl Strategy<Value = Box<dyn Valve>> {
    let equal = (1..=6usize, valve_spec(1.0))
        .prop_map(|(count, unit)| Box::new(EqualSize { count, unit }) as Box<dyn Valve>);
    let binary = (1..=4usize, valve_spec(1.0))
        .prop_map(|(bits, unit)| Box::new(Binary { bits, unit }) as Box<dyn Valve>);
    let custom_valve = (0.25..=4.0f64).prop_flat_map(|scale| {
        (valve_spec(scale), any::<bool>()).prop_map(move |(spec, sized)| CustomValve {
            spec,
            size: sized.then_some(scale),
        })
    });
    let custom = vec(custom_valve, 1..=4)
        .prop_flat_map(|valves| {
            let codes: Vec<u64> = (0..1u64 << valves.len()).collect();
            let n = codes.len();
            let listed = prop::sample::subsequence(codes, 1..=n).prop_shuffle();
            (Just(valves), prop::option::of(listed))
        })
        .prop_map(|(valves, openings)| Box::new(Custom { valves, openings }) as Box<dyn Valve>);
    prop_oneof![equal, binary, custom]
}

/// A four-way valve of four independent [`dfcu`]s: at most 2^16 four-way combinations.
pub fn four_way_valve() -> impl Strategy<Value = FourWayValve> {
    (dfcu(), dfcu(), dfcu(), dfcu()).prop_map(|(pa, at, pb, bt)| PerPath { pa, at, pb, bt })
}

/// A command of `valve`: on each path one of its DFCU's openings.
///
/// # Panics
///
/// If the valve's tables do not build.
pub fn valve_command(valve: &FourWayValve) -> impl Strategy<Value = ValveCommand> {
    let tables = build_tables(valve).expect("the valve's tables build");
    let codes = tables.map(|_, t| t.codes.clone());
    (
        prop::sample::select(codes.pa),
        prop::sample::select(codes.at),
        prop::sample::select(codes.pb),
        prop::sample::select(codes.bt),
    )
        .prop_map(|(pa, at, pb, bt)| PerPath { pa, at, pb, bt })
}

/// A plant's inputs for `valve`: `len` pairs of a [`valve_command`] and the time (s) to
/// advance after it, in [0.1, 5] ms.
///
/// # Panics
///
/// If the valve's tables do not build.
pub fn plant_inputs(
    valve: &FourWayValve,
    len: impl Into<SizeRange>,
) -> impl Strategy<Value = Vec<(ValveCommand, f64)>> {
    vec((valve_command(valve), 1e-4..=5e-3f64), len)
}
