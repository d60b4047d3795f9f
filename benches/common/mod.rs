//! What the benchmarks share besides the bench kit (`dh::benchkit`, which records their
//! inputs from simulated runs): the plain reference implementation of eq 4 (Heun) that every
//! optimised path is checked against. Each bench binary uses the part it needs.

#![allow(dead_code)]

use dh::core::{Chamber, CylinderGeometry, DfcuTable, Measurements};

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
