//! The energy account and the switching penalty: the plant's integrals against hand
//! calculations, the balance on tracking runs (with the cavitation floor and an end stop),
//! and the switch weight's trade-off in closed loop.

use dh::core::{
    Chamber, CylinderGeometry, EnergyIntegrals, Metrics, PerPath, Plant, PlantContext, Scenario,
    ValveCommand,
};
use dh::plants::{Cylinder, CylinderConfig};
use dh::presets;
use dh::valves::paper_equal_4x16;

fn prepare(plant: &CylinderConfig) -> Cylinder {
    let geometry = CylinderGeometry::paper();
    plant
        .build_plant(&PlantContext {
            geometry: &geometry,
            valve: &paper_equal_4x16(),
        })
        .unwrap()
}

/// The plant of `plant` with the valves of `open` commanded open at t = 0.
fn commanded(plant: &CylinderConfig, open: ValveCommand) -> Cylinder {
    let mut plant = prepare(plant);
    plant.command(&open);
    plant
}

/// The paper's cylinder (250 kg) with its piston blocked and chamber A at `pressure_a`.
fn blocked(pressure_a: f64) -> CylinderConfig {
    let mut c = CylinderConfig::paper(250.0);
    c.blocked = true;
    c.initial_pressure_a = Some(pressure_a);
    c
}

/// The paper valve's coefficient by hand: 1.3 l/min at 3.5 MPa, exponent 0.53 (eq 2).
fn paper_k() -> f64 {
    (1.3e-3 / 60.0) / 3.5e6f64.powf(0.53)
}

/// The time a paper valve commanded open at t = 0 has flowed by `t`, weighted by its
/// opening: closed for the 2.5 ms delay, half open on average over the 1 ms ramp.
fn open_time(t: f64) -> f64 {
    t - 2.5e-3 - 0.5e-3
}

fn close(got: f64, want: f64, rel: f64, what: &str) {
    assert!(
        (got - want).abs() <= rel * want.abs(),
        "{what}: {got} vs {want} (relative {:.2e})",
        (got - want) / want
    );
}

fn run_plant(plant: &mut Cylinder, seconds: f64) -> EnergyIntegrals {
    for _ in 0..(seconds / 1e-3).round() as usize {
        plant.advance(1e-3).unwrap();
    }
    plant
        .energy()
        .expect("the cylinder keeps an energy account")
}

/// Hand calculation 1: a blocked piston, chamber A at p* = pS / 1.7 with one PA and one
/// AT valve open. Then pS - p* = 0.7 p*: the unchoked inlet and the choked outlet (pT = 0,
/// eq 2) pass the same flow Q* = K (0.7 p*)^0.53, the pressure stays at p*, and over the
/// open time (both valves open together) the supply gives pS Q* t, PA throttles
/// (pS - p*) Q* t, AT throttles p* Q* t, nothing is stored and no work is done.
#[test]
fn a_steady_through_flow_matches_the_hand_calculation() {
    let ps = 10e6;
    let p_star = ps / 1.7;
    let open = PerPath {
        pa: 1,
        at: 1,
        ..PerPath::default()
    };
    let mut plant = commanded(&blocked(p_star), open);
    let e = run_plant(&mut plant, 0.1);
    let q = paper_k() * (0.7 * p_star).powf(0.53);
    let t = open_time(0.1);
    // 1.3 l/min at 3.5 MPa, so about 1.3 (4.12 / 3.5)^0.53 = 1.42 l/min at 4.12 MPa.
    assert!((q * 6e4 - 1.42).abs() < 0.01, "{}", q * 6e4);
    close(e.supply, ps * q * t, 1e-9, "supply");
    close(e.throttling_loss.pa, (ps - p_star) * q * t, 1e-9, "PA loss");
    close(e.throttling_loss.at, p_star * q * t, 1e-9, "AT loss");
    assert_eq!((e.throttling_loss.pb, e.throttling_loss.bt), (0.0, 0.0));
    assert_eq!(e.returned_to_tank, 0.0);
    assert_eq!(
        (e.mechanical_work, e.friction_loss, e.load_work),
        (0.0, 0.0, 0.0)
    );
    assert!(
        e.stored_change.abs() < 1e-9 * e.supply,
        "{}",
        e.stored_change
    );
    assert!(e.balance_residual().abs() < 1e-12 * e.supply);
    close(plant.state().pressure_a, p_star, 1e-9, "pressure");
}

/// Hand calculation 2: a blocked piston, chamber A at p0 = 8 MPa emptying through one AT
/// valve into a tank at pT = 0.5 MPa. The outlet stays choked (pT <= 0.3 pA), so eq 1 is
/// `dp/dt = -c s(t) p^0.53` with `c = B K 0.7^0.53 / V_A`, whose solution is
/// `p^0.47 = p0^0.47 - 0.47 c T` over the open time T. The oil gives up
/// `V_A (p0^2 - p1^2) / (2 B)`; the flow's volume `V_A (p0 - p1) / B` reaches the tank at
/// pT, and the valve throttles the rest.
#[test]
fn a_chamber_emptying_to_tank_matches_the_hand_calculation() {
    let (p0, pt, b) = (8e6, 0.5e6, 1.2e9);
    let mut c = blocked(p0);
    c.tank_pressure = pt;
    let open = PerPath {
        at: 1,
        ..PerPath::default()
    };
    let mut plant = commanded(&c, open);
    let e = run_plant(&mut plant, 0.2);
    let g = CylinderGeometry::paper();
    let v = g.volume(Chamber::A, 0.2);
    let k = b * paper_k() * 0.7f64.powf(0.53) / v;
    let p1 = (p0.powf(0.47) - 0.47 * k * open_time(0.2)).powf(1.0 / 0.47);
    close(plant.state().pressure_a, p1, 1e-8, "final pressure");
    assert!(pt <= 0.3 * p1, "the outlet must stay choked: {p1}");
    let released = v * (p0 * p0 - p1 * p1) / (2.0 * b);
    let to_tank = pt * v * (p0 - p1) / b;
    close(e.stored_change, -released, 1e-8, "stored");
    close(e.returned_to_tank, to_tank, 1e-8, "returned to tank");
    close(e.throttling_loss.at, released - to_tank, 1e-8, "AT loss");
    assert_eq!(e.supply, 0.0);
    assert_eq!(e.mechanical_work, 0.0);
    assert!(e.balance_residual().abs() < 1e-12 * released);
}

/// The compression energy `sum V p^2 / (2 B)` of the oil in both chambers in `state`
/// (the paper's geometry, B = 1.2 GPa).
fn compression_energy(state: &dh::core::PlantState) -> f64 {
    let g = CylinderGeometry::paper();
    let x = state.position;
    (g.volume(Chamber::A, x) * state.pressure_a.powi(2)
        + g.volume(Chamber::B, x) * state.pressure_b.powi(2))
        / (2.0 * 1.2e9)
}

/// A tracking run's energy metrics, its plant's final speed and the change of the
/// compression energy from the first state to the last.
fn tracking(mass: f64, seconds: f64) -> (Metrics, f64, f64) {
    let mut s: Scenario = presets::paper_tracking(mass);
    s.run.duration = Some(seconds);
    let mut sim = s.build().unwrap();
    let first = sim.plant().state();
    sim.run().unwrap();
    let last = sim.plant().state();
    (
        sim.metrics(),
        last.velocity,
        compression_energy(&last) - compression_energy(&first),
    )
}

/// The balance on the paper's tracking runs (shortened to the first move and a hold):
/// supply - returned = throttling + mechanical work + stored change, far inside 0.1 %,
/// also with the stored change taken from the end states alone (`V p^2 / (2 B)`); and on
/// the mechanical side the work equals friction plus the kinetic energy left.
#[test]
fn the_energy_balance_closes_on_tracking_runs() {
    for mass in [250.0, 500.0] {
        let (m, v_end, compression) = tracking(mass, 1.6);
        let e = m.energy.expect("energy metrics");
        let t = &e.throttling_loss_j;
        let lhs = e.supply_j - e.returned_to_tank_j;
        let rhs = t.pa + t.at + t.pb + t.bt + e.mechanical_work_j + e.stored_change_j;
        assert!(e.supply_j > 100.0, "{}", e.supply_j);
        assert!((lhs - rhs).abs() < 1e-3 * e.supply_j, "{lhs} vs {rhs}");
        assert!((lhs - rhs).abs() < 1e-9 * e.supply_j, "{lhs} vs {rhs}");
        assert_eq!(e.cavitation_floor_j, 0.0);
        // The state function differs from the integrated compression work by
        // integral p^2 dV / (2 B) and the quadrature: well inside 0.1 % of the supply.
        let by_states = lhs - (rhs - e.stored_change_j + compression);
        assert!(by_states.abs() < 1e-3 * e.supply_j, "{by_states}");
        assert!(by_states != 0.0);
        assert!(e.balance_residual_relative.unwrap().abs() < 1e-9);
        // Every path throttles; no work is done against a load.
        assert!([t.pa, t.at, t.pb, t.bt].iter().all(|&l| l > 0.0), "{t:?}");
        assert_eq!(e.load_work_j, 0.0);
        let kinetic = 0.5 * mass * v_end * v_end;
        close(
            e.mechanical_work_j,
            e.friction_loss_j + kinetic,
            1e-6,
            "mechanical side",
        );
        // The plant's own kinetic terms (it starts at rest, no stop is reached) and what the
        // mechanical side leaves: the integration's error, small but not zero.
        close(e.kinetic_change_j, kinetic, 1e-12, "kinetic change");
        assert_eq!(e.end_stop_loss_j, 0.0);
        assert!(e.mechanical_residual_j.abs() < 1e-9 * e.mechanical_work_j.abs());
        assert!(e.mechanical_residual_j != 0.0);
        assert!(e.mechanical_work_out_j >= e.mechanical_work_j);
        let eff = e.efficiency.unwrap();
        close(
            eff,
            e.mechanical_work_out_j / e.supply_j,
            1e-15,
            "efficiency",
        );
        assert!(eff > 0.0 && eff < 0.1, "{eff}");
        // Per-valve counts: one per valve, summing to the paths'.
        for p in dh::core::Path::ALL {
            let per = m.valve_switches_per_valve.get(p);
            assert_eq!(per.len(), 16);
            assert_eq!(per.iter().sum::<u64>(), *m.valve_switches.get(p));
        }
        assert!(m.max_valve_switching_frequency_hz > 0.0);
        let interval = m.min_valve_switch_interval_s.unwrap();
        assert!((interval - 4e-3).abs() < 1e-9, "{interval}");
    }
}

/// A chamber held at a cavitation floor above 0 Pa: the energy that passes it unstored is
/// its own term, and with it the balance closes.
#[test]
fn the_cavitation_floor_is_accounted_for() {
    let mut c = CylinderConfig::paper(250.0);
    c.tank_pressure = 1e6;
    c.cavitation_pressure = 0.5e6;
    c.initial_velocity = 0.5;
    c.initial_pressure_a = Some(2e6);
    c.initial_pressure_b = Some(2e6);
    // The piston coasts with closed valves: chamber A expands to the floor.
    let mut plant = prepare(&c);
    let e = run_plant(&mut plant, 0.05);
    assert!(e.cavitation_floor < -1e-3, "{}", e.cavitation_floor);
    let scale = e.mechanical_work.abs() + e.stored_change.abs() + e.cavitation_floor.abs();
    assert!(e.balance_residual().abs() < 1e-9 * scale, "{e:?}");
    // Without the floor's term the balance would not close.
    assert!((e.balance_residual() + e.cavitation_floor).abs() > 1e-3 * scale);
}

/// A piston driven into the end stop: at the stop the chambers see no volume change and
/// no work is done, so the balance still closes.
#[test]
fn the_balance_closes_at_an_end_stop() {
    let mut c = CylinderConfig::paper(250.0);
    c.initial_position = 0.002;
    c.initial_velocity = -0.3;
    let open = PerPath {
        at: 0xffff,
        pb: 0b11,
        ..PerPath::default()
    };
    let mut plant = commanded(&c, open);
    let e = run_plant(&mut plant, 0.1);
    assert_eq!(plant.state().position, 0.0);
    let scale = e.supply + e.mechanical_work.abs();
    assert!(e.supply > 0.0 && e.mechanical_work < 0.0, "{e:?}");
    assert!(e.balance_residual().abs() < 1e-9 * scale, "{e:?}");
    // The impact takes the kinetic energy left at the stop: with it the mechanical side
    // closes to the integration's error of the step that reaches the stop; without it, not.
    let initial = 0.5 * 250.0 * 0.3 * 0.3;
    assert!(e.end_stop_loss > 0.0 && e.end_stop_loss < initial, "{e:?}");
    assert_eq!(e.kinetic_change, -initial);
    let moved = e.friction_loss.abs() + e.end_stop_loss + initial;
    assert!(e.mechanical_residual().abs() < 0.05 * moved, "{e:?}");
    assert!((e.mechanical_residual() + e.end_stop_loss).abs() > 0.5 * e.end_stop_loss);
}

/// The switch weight in closed loop: 0 is the paper's controller bit for bit; a weight of
/// 20 N halves the switchings on the first move of the 250 kg run for a small change of
/// the tracking error.
#[test]
fn a_switch_weight_trades_switchings_for_error_in_closed_loop() {
    let run = |w: Option<f64>| {
        let mut s = presets::paper_tracking(250.0);
        s.run.duration = Some(1.6);
        if let Some(w) = w {
            let mut c = dh::controllers::NCandSearchConfig::paper();
            c.settings.switch_weight = w;
            s.controller = Box::new(c);
        }
        let mut sim = s.build().unwrap();
        let trace = sim.run().unwrap();
        (trace, sim.metrics())
    };
    let (paper, m_paper) = run(None);
    let (zero, m_zero) = run(Some(0.0));
    assert_eq!(paper, zero);
    assert_eq!(m_paper, m_zero);
    let (_, m20) = run(Some(20.0));
    let (n0, n20) = (m_paper.total_switches(), m20.total_switches());
    assert!(2 * n20 < n0, "{n20} vs {n0}");
    let (e0, e20) = (
        m_paper.max_position_error_m.unwrap(),
        m20.max_position_error_m.unwrap(),
    );
    assert!(e20 < 1.3 * e0, "{e20} vs {e0}");
}
