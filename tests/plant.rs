//! Cylinder plant tests: equilibrium, eq 1 against closed-chamber oracles, end stops,
//! integrator convergence, non-finite states, the blocked piston and the speed of a run.

use dh::core::error::DhError;
use dh::core::fixtures::Lcg;
use dh::core::{Chamber, CylinderGeometry, FourWayValve, PerPath, Plant, PlantContext, PlantState};
use dh::plants::{ConstantLoad, Cylinder, CylinderConfig, ViscousFriction};
use dh::valves::paper_equal_4x16;

const ALL: u64 = 0xffff;

fn closed() -> PerPath<u64> {
    PerPath::default()
}

/// P to A and B to T open by `code`: the piston extends.
fn extend(code: u64) -> PerPath<u64> {
    PerPath {
        pa: code,
        bt: code,
        ..closed()
    }
}

/// P to B and A to T open by `code`: the piston retracts.
fn retract(code: u64) -> PerPath<u64> {
    PerPath {
        pb: code,
        at: code,
        ..closed()
    }
}

/// A to T and B to T open by `code`: both chambers drain.
fn drain(code: u64) -> PerPath<u64> {
    PerPath {
        at: code,
        bt: code,
        ..closed()
    }
}

/// Advances `plant` by `ms` steps of 1 ms.
fn run_ms(plant: &mut Cylinder, ms: usize) {
    for _ in 0..ms {
        plant.advance(1e-3).unwrap();
    }
}

fn prepare(plant: CylinderConfig) -> Cylinder {
    prepare_with(&plant, &paper_equal_4x16()).unwrap()
}

fn prepare_with(plant: &CylinderConfig, valve: &FourWayValve) -> dh::core::Result<Cylinder> {
    let geometry = CylinderGeometry::paper();
    plant.build_plant(&PlantContext {
        geometry: &geometry,
        valve,
    })
}

/// Pressure of a closed chamber after its volume went from `v0` to `v` (the integral of
/// eq 1 with no valve flow: dp = -B dV / V).
fn closed_chamber_pressure(p0: f64, bulk: f64, v0: f64, v: f64) -> f64 {
    p0 + bulk * (v0 / v).ln()
}

#[test]
fn closed_valves_and_rest_stay_at_rest() {
    let mut plant = prepare(CylinderConfig::paper(250.0));
    let s0 = plant.state();
    run_ms(&mut plant, 1000);
    let s = plant.state();
    assert!((s.time - 1.0).abs() < 1e-12);
    assert!((s.position - s0.position).abs() < 1e-12, "{}", s.position);
    assert!(s.velocity.abs() < 1e-12, "{}", s.velocity);
    assert!((s.pressure_a - s0.pressure_a).abs() < 1e-6);
    assert!((s.pressure_b - s0.pressure_b).abs() < 1e-6);
    assert!(s.force.abs() < 1e-6);
    assert_eq!(plant.sense().position, 0.2);
}

#[test]
fn external_force_compresses_chamber_a_as_eq_1_predicts() {
    let g = CylinderGeometry::paper();
    let load = 2000.0; // N, pushing the piston toward x = 0
    let mut c = CylinderConfig::paper(250.0);
    c.load = Box::new(ConstantLoad { force: load });
    let mut plant = prepare(c);
    let s0 = plant.state();
    let bulk = 1.2e9;

    // At t = 0 only the acceleration is non-zero: -F / m.
    let d = plant.derivative();
    assert_eq!(d[0], 0.0);
    assert!((d[1] + load / 250.0).abs() < 1e-9);
    assert_eq!((d[2], d[3]), (0.0, 0.0));

    let va0 = g.volume(Chamber::A, s0.position);
    let vb0 = g.volume(Chamber::B, s0.position);
    for step in 0..200 {
        plant.advance(1e-3).unwrap();
        let s = plant.state();
        // Eq 1a/1b with no valve flow: dpA/dt = -B A_A v / V_A, dpB/dt = B A_B v / V_B.
        let d = plant.derivative();
        let dpa = -bulk * g.area_a() * s.velocity / g.volume(Chamber::A, s.position);
        let dpb = bulk * g.area_b() * s.velocity / g.volume(Chamber::B, s.position);
        assert!(
            (d[2] - dpa).abs() <= 1e-9 * dpa.abs() + 1e-6,
            "{} vs {dpa}",
            d[2]
        );
        assert!(
            (d[3] - dpb).abs() <= 1e-9 * dpb.abs() + 1e-6,
            "{} vs {dpb}",
            d[3]
        );
        // Its integral along the simulated motion.
        let pa =
            closed_chamber_pressure(s0.pressure_a, bulk, va0, g.volume(Chamber::A, s.position));
        let pb =
            closed_chamber_pressure(s0.pressure_b, bulk, vb0, g.volume(Chamber::B, s.position));
        assert!(
            (s.pressure_a - pa).abs() < 1e-3,
            "step {step}: {} vs {pa}",
            s.pressure_a
        );
        assert!(
            (s.pressure_b - pb).abs() < 1e-3,
            "step {step}: {} vs {pb}",
            s.pressure_b
        );
        assert!(s.position < s0.position);
        assert!(s.pressure_a > s0.pressure_a);
    }
}

#[test]
fn external_force_settles_at_the_quasi_static_equilibrium() {
    let g = CylinderGeometry::paper();
    let load = 5000.0;
    let bulk = 1.2e9;
    let mut c = CylinderConfig::paper(250.0);
    c.load = Box::new(ConstantLoad { force: load });
    // Near-critical viscous damping, so the piston settles well within the second.
    c.friction = Box::new(ViscousFriction { coefficient: 5e4 });
    let mut plant = prepare(c);
    let s0 = plant.state();
    run_ms(&mut plant, 1000);
    let s = plant.state();
    // Oracle: the position where the closed chambers' pressures balance the load.
    let force_at = |x: f64| {
        let pa = closed_chamber_pressure(
            s0.pressure_a,
            bulk,
            g.volume(Chamber::A, s0.position),
            g.volume(Chamber::A, x),
        );
        let pb = closed_chamber_pressure(
            s0.pressure_b,
            bulk,
            g.volume(Chamber::B, s0.position),
            g.volume(Chamber::B, x),
        );
        g.force(pa, pb)
    };
    let (mut lo, mut hi) = (0.0, s0.position);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if force_at(mid) > load {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let x_eq = 0.5 * (lo + hi);
    assert!((s.position - x_eq).abs() < 1e-9, "{} vs {x_eq}", s.position);
    assert!((s.force - load).abs() < 1e-2, "{}", s.force);
    assert!(s.velocity.abs() < 1e-9);
    // About the linearised hydraulic stiffness: dx = F / (B (A_A^2 / V_A + A_B^2 / V_B)).
    let k = bulk
        * (g.area_a().powi(2) / g.volume(Chamber::A, 0.2)
            + g.area_b().powi(2) / g.volume(Chamber::B, 0.2));
    assert!(((s0.position - x_eq) - load / k).abs() < 0.01 * load / k);
}

#[test]
fn end_stops_hold_against_a_huge_force() {
    let stroke = CylinderGeometry::paper().stroke;
    for (load, command, stop) in [
        (-1e6, extend(ALL), stroke),
        (1e6, retract(ALL), 0.0),
        // The valves against the force: the force wins, the stop holds.
        (-1e6, retract(ALL), stroke),
        (1e6, extend(ALL), 0.0),
    ] {
        let mut c = CylinderConfig::paper(250.0);
        c.load = Box::new(ConstantLoad { force: load });
        let mut plant = prepare(c);
        plant.command(&command);
        let mut reached = false;
        for _ in 0..5000 {
            plant.advance(1e-4).unwrap();
            let s = plant.state();
            assert!(s.position >= 0.0 && s.position <= stroke, "{}", s.position);
            assert!(s.pressure_a >= 0.0 && s.pressure_b >= 0.0);
            if s.position == stop {
                reached = true;
                assert_eq!(s.velocity, 0.0);
            }
        }
        assert!(reached, "load {load}");
        let s = plant.state();
        assert_eq!(s.position, stop);
        assert_eq!(s.velocity, 0.0);
        // Release: the valves alone pull the piston off the stop again (after a delay).
        plant.set_load(Box::new(ConstantLoad::default())).unwrap();
        let away = if stop == 0.0 {
            extend(ALL)
        } else {
            retract(ALL)
        };
        plant.command(&away);
        run_ms(&mut plant, 100);
        let s = plant.state();
        assert!(s.position > 0.0 && s.position < stroke, "{}", s.position);
    }
}

/// A fixed, deterministic open-loop command pattern: every 4 ms each path gets an
/// equal-size code with a pseudo-random number of open valves.
struct Pattern(Lcg);

impl Pattern {
    fn command(&mut self) -> PerPath<u64> {
        PerPath::from_fn(|_| (1u64 << ((self.0.next_u64() >> 33) % 17)) - 1)
    }
}

/// Runs the switching pattern for `seconds` with RK4 step `step`, returning the state
/// every millisecond.
fn switching_run(step: f64, seconds: f64) -> Vec<PlantState> {
    let mut c = CylinderConfig::paper(250.0);
    c.integration_step = step;
    let mut plant = prepare(c);
    let mut pattern = Pattern(Lcg(12345));
    let n = (seconds * 1e3).round() as usize;
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        if k % 4 == 0 {
            plant.command(&pattern.command());
        }
        plant.advance(1e-3).unwrap();
        out.push(plant.state());
    }
    out
}

fn max_differences(a: &[PlantState], b: &[PlantState]) -> (f64, f64, f64) {
    let mut d = (0.0f64, 0.0f64, 0.0f64);
    for (x, y) in a.iter().zip(b) {
        d.0 = d.0.max((x.position - y.position).abs());
        d.1 = d.1.max((x.pressure_a - y.pressure_a).abs());
        d.2 = d.2.max((x.pressure_b - y.pressure_b).abs());
    }
    d
}

#[test]
fn integrator_converges_when_the_step_is_halved() {
    let coarse = switching_run(25e-6, 1.0);
    let fine = switching_run(12.5e-6, 1.0);
    let finer = switching_run(6.25e-6, 1.0);
    let (dx, dpa, dpb) = max_differences(&coarse, &fine);
    let (dx2, dpa2, dpb2) = max_differences(&fine, &finer);
    let (xmin, xmax) = coarse.iter().fold((f64::MAX, f64::MIN), |(lo, hi), s| {
        (lo.min(s.position), hi.max(s.position))
    });
    let vmax = coarse.iter().fold(0.0f64, |m, s| m.max(s.velocity.abs()));
    println!(
        "max over a 1-s switching run, 25 vs 12.5 us: |dx| = {dx:.3e} m, |dpA| = {dpa:.3e} Pa, \
         |dpB| = {dpb:.3e} Pa; 12.5 vs 6.25 us: {dx2:.3e} m, {dpa2:.3e} Pa, {dpb2:.3e} Pa; \
         x in [{xmin:.4}, {xmax:.4}] m, |v| <= {vmax:.3} m/s"
    );
    // The motion really exercises the plant, without touching a stop.
    assert!(xmax - xmin > 0.01 && xmin > 0.0 && xmax < 0.5);
    // Converged at 25 us: the step's effect is under a tenth of an encoder count (1 um)
    // and under a tenth of the controller's pressure weight W_up (1 kPa).
    assert!(dx < 1e-6, "position difference {dx} m");
    assert!(
        dpa < 1e3 && dpb < 1e3,
        "pressure differences {dpa}, {dpb} Pa"
    );
    // And converging: halving again shrinks the differences at least fourfold.
    assert!(dx2 < dx / 4.0 && dpa2 < dpa / 4.0 && dpb2 < dpb / 4.0);
}

#[test]
fn runs_are_deterministic() {
    let a = switching_run(25e-6, 0.2);
    let b = switching_run(25e-6, 0.2);
    assert_eq!(a, b);
}

#[test]
fn non_finite_load_stops_with_time_and_state() {
    let mut plant = prepare(CylinderConfig::paper(250.0));
    plant.command(&extend(0xff));
    run_ms(&mut plant, 500);
    let before = plant.state();
    assert!(plant
        .set_load(Box::new(ConstantLoad { force: f64::NAN }))
        .is_err());
    plant.set_load_unchecked(Box::new(ConstantLoad { force: f64::NAN }));
    let e = plant.advance(1e-3).unwrap_err();
    match &e {
        DhError::NonFiniteState { time, state } => {
            assert!((time - (0.5 + 25e-6)).abs() < 1e-12, "{time}");
            assert!(["position", "velocity"].contains(state), "{state}");
        }
        other => panic!("expected NonFiniteState, got {other:?}"),
    }
    let msg = e.to_string();
    assert!(
        msg.contains("0.500025") && msg.contains("non-finite"),
        "{msg}"
    );
    // The plant keeps its last finite state.
    assert_eq!(plant.state(), before);

    plant.set_load_unchecked(Box::new(ConstantLoad {
        force: f64::INFINITY,
    }));
    assert!(matches!(
        plant.advance(1e-3),
        Err(DhError::NonFiniteState { .. })
    ));
}

#[test]
fn blocked_piston_pressure_responds_position_stays() {
    let g = CylinderGeometry::paper();
    let mut c = CylinderConfig::paper(250.0);
    c.blocked = true;
    let mut plant = prepare(c);
    let s0 = plant.state();
    plant.command(&extend(ALL));
    let tables = dh::core::build_tables(&paper_equal_4x16()).unwrap();
    let mut last_pa = s0.pressure_a;
    for k in 0..200 {
        plant.advance(1e-3).unwrap();
        let s = plant.state();
        assert_eq!(s.position, s0.position);
        assert_eq!(s.velocity, 0.0);
        assert!(s.pressure_a >= last_pa && s.pressure_a <= 1e7 + 1e-6);
        assert!(s.pressure_b <= s0.pressure_b);
        last_pa = s.pressure_a;
        if k == 5 {
            // Valves fully open: eq 1a with v = 0 is B / V_A Q_PA.
            let d = plant.derivative();
            let q = tables.pa.flow(16, 1e7, s.pressure_a);
            let expect = 1.2e9 / g.volume(Chamber::A, s0.position) * q;
            assert!(
                (d[2] - expect).abs() < 1e-9 * expect,
                "{} vs {expect}",
                d[2]
            );
            assert!(s.pressure_a > s0.pressure_a + 1e5);
        }
    }
    let s = plant.state();
    assert!((s.pressure_a - 1e7).abs() < 1e3, "{}", s.pressure_a);
    assert!(s.pressure_b < 1e3, "{}", s.pressure_b);
    assert_eq!(plant.sense().position, 0.2);
}

#[test]
fn cavitation_floor_holds() {
    // Drain both chambers and pull the piston out: the pressures stop at the floor.
    let mut c = CylinderConfig::paper(250.0);
    c.cavitation_pressure = -5e4;
    c.load = Box::new(ConstantLoad { force: -3e4 });
    let mut plant = prepare(c);
    plant.command(&drain(ALL));
    let mut floored = false;
    for _ in 0..300 {
        plant.advance(1e-3).unwrap();
        let s = plant.state();
        assert!(s.pressure_a >= -5e4 && s.pressure_b >= -5e4);
        floored |= s.pressure_a == -5e4;
    }
    assert!(floored);
}

#[test]
fn invalid_configuration_is_refused_by_field() {
    let mut c = CylinderConfig::paper(250.0);
    c.initial_position = 0.51;
    let e = prepare_with(&c, &paper_equal_4x16()).unwrap_err();
    assert_eq!(e.field(), Some("initial_position"), "{e}");
    let mut valve = paper_equal_4x16();
    valve.bt = Box::new(dh::valves::EqualSize {
        count: 0,
        unit: dh::valves::ValveSpec::paper(),
    });
    let e = prepare_with(&CylinderConfig::default(), &valve).unwrap_err();
    assert!(e.to_string().contains("valve.bt"), "{e}");
}

#[test]
fn a_command_before_the_first_advance_is_honoured() {
    let mut plant = prepare(CylinderConfig::paper(250.0));
    plant.command(&extend(ALL));
    plant.advance(2.5e-3).unwrap();
    assert_eq!(plant.state().opening.pa, 0.0);
    assert_eq!(plant.state().velocity, 0.0);
    plant.advance(0.5e-3).unwrap();
    assert!((plant.state().opening.pa - 0.5).abs() < 1e-12);
    plant.advance(0.5e-3).unwrap();
    assert_eq!(plant.state().opening.pa, 1.0);
    plant.command(&closed());
    plant.advance(3.5e-3).unwrap();
    assert_eq!(plant.state().opening.bt, 0.0);
}
