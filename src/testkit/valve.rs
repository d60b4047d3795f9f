//! Conformance checks of valves ([`Valve`], one DFCU): its table builds, and the flows of
//! its openings behave as flows through open valves do.

use crate::core::{DfcuTable, Valve};

use super::{Conformance, ConformanceError};

/// Pressures of the grid [`flows_monotone`] evaluates on, from 0 to its greatest pressure.
pub const PRESSURE_GRID_POINTS: usize = 17;

/// [`DfcuTable::build`] succeeds: the elements and openings are valid, with at least one
/// opening, each naming only the DFCU's valves.
pub fn table_builds(valve: &dyn Valve) -> Conformance {
    DfcuTable::build(valve).map(drop).map_err(|e| {
        ConformanceError::new(
            "valve::table_builds",
            format!("DfcuTable::build failed: {e}"),
        )
    })
}

/// For every opening and every pair of pressures `p_x >= p_y` of a grid of
/// [`PRESSURE_GRID_POINTS`] from 0 to `max_pressure` (Pa), the flow from X to Y is finite
/// and non-negative, does not decrease as `p_x` rises and does not increase as `p_y` rises.
/// Costs `openings x 17^2` flow evaluations.
pub fn flows_monotone(valve: &dyn Valve, max_pressure: f64) -> Conformance {
    const CHECK: &str = "valve::flows_monotone";
    let table = DfcuTable::build(valve)
        .map_err(|e| ConformanceError::new(CHECK, format!("DfcuTable::build failed: {e}")))?;
    if !(max_pressure.is_finite() && max_pressure > 0.0) {
        return Err(ConformanceError::new(
            CHECK,
            format!("the greatest pressure must be finite and > 0, not {max_pressure}"),
        ));
    }
    let n = PRESSURE_GRID_POINTS;
    let grid: Vec<f64> = (0..n)
        .map(|i| max_pressure * i as f64 / (n - 1) as f64)
        .collect();
    for j in 0..table.len() {
        let code = table.codes[j];
        let q = |x: usize, y: usize| table.flow(j, grid[x], grid[y]);
        for x in 0..n {
            for y in 0..=x {
                let flow = q(x, y);
                let at = format!(
                    "opening {j} (code {code:#b}) from {:e} Pa to {:e} Pa",
                    grid[x], grid[y]
                );
                if !(flow.is_finite() && flow >= 0.0) {
                    return Err(ConformanceError::new(
                        CHECK,
                        format!("the flow of {at} is {flow:e}, not finite and >= 0"),
                    ));
                }
                if x > y && flow < q(x - 1, y) {
                    return Err(ConformanceError::new(
                        CHECK,
                        format!(
                            "the flow of {at} is less than at the next lower upstream pressure"
                        ),
                    ));
                }
                if y > 0 && flow > q(x, y - 1) {
                    return Err(ConformanceError::new(
                        CHECK,
                        format!(
                            "the flow of {at} is greater than at the next lower downstream pressure"
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// [`table_builds`] and [`flows_monotone`] up to `max_pressure`.
pub fn conforms(valve: &dyn Valve, max_pressure: f64) -> Conformance {
    table_builds(valve)?;
    flows_monotone(valve, max_pressure)
}
