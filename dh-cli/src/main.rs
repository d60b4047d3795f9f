//! The `dh` command line (placeholder until the CLI lands): prints the built-in defaults.

use dh_core::{CylinderGeometry, DfcuTable};

fn main() {
    let cylinder = CylinderGeometry::paper();
    let dfcu = DfcuTable::build(&dh_valves::EqualSize::paper(), "valve.pa")
        .expect("the paper DFCU is valid");
    println!("dh: digital hydraulic control framework");
    println!(
        "paper cylinder: A_A = {:.4e} m^2, A_B = {:.4e} m^2, stroke {} m",
        cylinder.area_a(),
        cylinder.area_b(),
        cylinder.stroke
    );
    println!(
        "paper DFCU: {} valves, {} openings",
        dfcu.elements.len(),
        dfcu.len()
    );
}
