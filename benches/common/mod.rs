//! What the benchmarks share: realistic controller inputs taken from simulated runs, and the
//! plain reference implementation of eq 4 (Heun) that every optimised path is checked
//! against. Each bench binary uses the part it needs.

#![allow(dead_code)]

use dh::core::{Chamber, CylinderGeometry, DfcuTable, Measurements, Scenario, Trace, ValveCommand};

/// One control sample of a simulated run: what the controller saw, the force reference it
/// was given and the command it chose.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    /// The measurements of the sample (quantised position, filtered velocity, pressures).
    pub measurements: Measurements,
    /// The force reference of the sample (N).
    pub force_reference: f64,
    /// The command the scenario's controller chose.
    pub command: ValveCommand,
}

/// Every control sample (every 4 ms) of `scenario`'s run, rebuilt from its trace rows: the
/// measured position, estimated velocity and chamber pressures the controller saw, the
/// plant's supply and tank pressures, and the force reference.
pub fn control_samples(scenario: &Scenario) -> Vec<Sample> {
    let trace: Trace = scenario.simulate().expect("the scenario runs");
    let every = (scenario.run.sample_time / scenario.run.sensor_period).round() as usize;
    assert_eq!(
        scenario.run.trace_every, 1,
        "the trace must hold every sensor sample"
    );
    trace
        .rows
        .iter()
        .step_by(every)
        .map(|r| Sample {
            measurements: Measurements {
                time: r.time,
                position: r.measured_position,
                velocity: r.estimated_velocity,
                pressure_a: r.state.pressure_a,
                pressure_b: r.state.pressure_b,
                supply_pressure: 10e6,
                tank_pressure: 0.0,
            },
            force_reference: r.force_reference,
            command: r.command,
        })
        .collect()
}

/// The plain eq 4 (Heun) prediction of one chamber for one (inlet, outlet) opening pair,
/// from scratch: the flows from [`DfcuTable::flow`] (eq 2) and the chamber equation (eq 1)
/// from the shared [`dh::core::ChamberModel`].
#[allow(clippy::too_many_arguments)]
pub fn heun(
    geometry: &CylinderGeometry,
    chamber: Chamber,
    inlet: (&DfcuTable, usize),
    outlet: (&DfcuTable, usize),
    pressure: f64,
    m: &Measurements,
    bulk_modulus: f64,
    ts: f64,
) -> f64 {
    let model = geometry.chamber(chamber);
    let f = |p: f64, x: f64| {
        let q = inlet.0.flow(inlet.1, m.supply_pressure, p)
            - outlet.0.flow(outlet.1, p, m.tank_pressure);
        model.pressure_rate(bulk_modulus, q, x, m.velocity)
    };
    let f0 = f(pressure, m.position);
    let p_tilde = pressure + ts * f0;
    pressure + ts / 2.0 * (f0 + f(p_tilde, m.position + ts * m.velocity))
}

/// The prediction and size `b^T (u_in + u_out)` of every candidate of one side, in the
/// controllers' candidate order (inlet-major), each from scratch with [`heun`].
pub fn side_predictions(
    geometry: &CylinderGeometry,
    chamber: Chamber,
    inlet: &DfcuTable,
    outlet: &DfcuTable,
    m: &Measurements,
) -> Vec<(f64, f64)> {
    let p = match chamber {
        Chamber::A => m.pressure_a,
        Chamber::B => m.pressure_b,
    };
    let mut v = Vec::with_capacity(inlet.len() * outlet.len());
    for i in 0..inlet.len() {
        for o in 0..outlet.len() {
            let p_hat = heun(
                geometry,
                chamber,
                (inlet, i),
                (outlet, o),
                p,
                m,
                1.5e9,
                4e-3,
            );
            v.push((p_hat, inlet.sizes[i] + outlet.sizes[o]));
        }
    }
    v
}
