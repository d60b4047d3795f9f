//! The time series of a simulation ([`Trace`], one [`TraceRow`] per recorded sample) and
//! its flat table layout ([`TraceRecord`]), the one place that names, orders and computes
//! the columns of a trace file.
//!
//! [`TraceRecord`] derives `Serialize`: a CSV writer (the `csv` crate in `dh-cli`) takes the
//! header from its field names and the values from the same fields, so the two cannot
//! drift apart. Its numbers are written as text by [`number::format`].

use serde::{Deserialize, Serialize};

use crate::control::{Measurements, Prediction};
use crate::plant::PlantState;
use crate::valve::ValveCommand;

/// One recorded sample of a simulation. SI units.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TraceRow {
    /// Time (s).
    pub time: f64,
    /// Reference sampled at this time (m, or N without an outer loop).
    pub reference: f64,
    /// Reference rate (m/s, or N/s).
    pub reference_rate: f64,
    /// True plant state.
    pub state: PlantState,
    /// Measured (quantised) position (m).
    pub measured_position: f64,
    /// Filtered velocity estimate (m/s).
    pub estimated_velocity: f64,
    /// Measured chamber A pressure (Pa): what the controller saw.
    pub measured_pressure_a: f64,
    /// Measured chamber B pressure (Pa).
    pub measured_pressure_b: f64,
    /// Measured supply pressure (Pa).
    pub supply_pressure: f64,
    /// Measured tank pressure (Pa).
    pub tank_pressure: f64,
    /// Force reference of the last control sample (N).
    pub force_reference: f64,
    /// Prediction of the last control sample.
    pub prediction: Prediction,
    /// Command of the last control sample.
    pub command: ValveCommand,
}

impl TraceRow {
    /// What the controller saw at this sample: the measured (quantised) position and
    /// pressures and the filtered velocity, at the row's time.
    pub fn measurements(&self) -> Measurements {
        Measurements {
            time: self.time,
            position: self.measured_position,
            velocity: self.estimated_velocity,
            pressure_a: self.measured_pressure_a,
            pressure_b: self.measured_pressure_b,
            supply_pressure: self.supply_pressure,
            tank_pressure: self.tank_pressure,
        }
    }
}

/// The time series of a simulation.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Trace {
    /// Whether the reference is a motion (position) reference, i.e. an outer loop ran.
    pub motion_reference: bool,
    /// The recorded samples.
    pub rows: Vec<TraceRow>,
}

/// Where a run's recorded rows go, one at a time as the run makes them
/// ([`Simulation::run_into`](crate::Simulation::run_into)): into memory (a [`Trace`]), to a
/// file as they come (`dh simulate` streams `trace.csv`), or nowhere ([`Discard`]). A sink
/// that fails (a full disk) stops the run with its error.
pub trait TraceSink {
    /// Called once before the first row: whether the reference is a motion reference (see
    /// [`Trace::motion_reference`]) and how many rows will follow.
    fn begin(&mut self, motion_reference: bool, rows: usize) -> crate::error::Result<()> {
        let _ = (motion_reference, rows);
        Ok(())
    }

    /// Called with every recorded row, in order.
    fn record(&mut self, row: &TraceRow) -> crate::error::Result<()>;
}

/// A sink that keeps nothing: for runs whose metrics are all that is wanted (a sweep).
#[derive(Debug, Clone, Copy, Default)]
pub struct Discard;

impl TraceSink for Discard {
    fn record(&mut self, _row: &TraceRow) -> crate::error::Result<()> {
        Ok(())
    }
}

/// Rows reserved up front at most: a longer trace grows as it fills, so a run that fails
/// early never holds memory for rows it did not make.
const RESERVE_ROWS: usize = 1 << 16;

impl TraceSink for Trace {
    fn begin(&mut self, motion_reference: bool, rows: usize) -> crate::error::Result<()> {
        self.motion_reference = motion_reference;
        self.rows.clear();
        self.rows.reserve(rows.min(RESERVE_ROWS));
        Ok(())
    }

    fn record(&mut self, row: &TraceRow) -> crate::error::Result<()> {
        self.rows.push(*row);
        Ok(())
    }
}

impl Trace {
    /// The rows as table records, in order.
    pub fn records(&self) -> impl ExactSizeIterator<Item = TraceRecord> + '_ {
        self.rows
            .iter()
            .map(|r| TraceRecord::new(r, self.motion_reference))
    }
}

/// One row of a trace as a flat table record: the column names (with units) are the field
/// names, in field order.
///
/// The reference columns are named by the reference's kind: a motion reference fills
/// `position_ref_m` and `velocity_ref_m_per_s`, a force reference `force_ref_signal_n` and
/// `force_ref_rate_n_per_s`; the pair left `None` is skipped when serialised, so a record
/// has 30 columns either way (the measured pressures were added last, after the errors). Numbers serialise as the text of [`number::format`] (a
/// non-finite one as an empty cell): the record is meant for text tables, not for JSON.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TraceRecord {
    /// Time (s).
    #[serde(serialize_with = "number::serialize")]
    pub time_s: f64,
    /// Position reference (m); with a motion reference only.
    #[serde(
        skip_serializing_if = "Option::is_none",
        serialize_with = "number::serialize_option"
    )]
    pub position_ref_m: Option<f64>,
    /// Velocity reference (m/s); with a motion reference only.
    #[serde(
        skip_serializing_if = "Option::is_none",
        serialize_with = "number::serialize_option"
    )]
    pub velocity_ref_m_per_s: Option<f64>,
    /// Force reference signal (N); without a motion reference only.
    #[serde(
        skip_serializing_if = "Option::is_none",
        serialize_with = "number::serialize_option"
    )]
    pub force_ref_signal_n: Option<f64>,
    /// Rate of the force reference signal (N/s); without a motion reference only.
    #[serde(
        skip_serializing_if = "Option::is_none",
        serialize_with = "number::serialize_option"
    )]
    pub force_ref_rate_n_per_s: Option<f64>,
    /// True piston position (m).
    #[serde(serialize_with = "number::serialize")]
    pub position_m: f64,
    /// True piston velocity (m/s).
    #[serde(serialize_with = "number::serialize")]
    pub velocity_m_per_s: f64,
    /// Chamber A pressure (Pa).
    #[serde(serialize_with = "number::serialize")]
    pub pressure_a_pa: f64,
    /// Chamber B pressure (Pa).
    #[serde(serialize_with = "number::serialize")]
    pub pressure_b_pa: f64,
    /// Hydraulic force (N).
    #[serde(serialize_with = "number::serialize")]
    pub force_n: f64,
    /// Measured (quantised) position (m).
    #[serde(serialize_with = "number::serialize")]
    pub measured_position_m: f64,
    /// Filtered velocity estimate (m/s).
    #[serde(serialize_with = "number::serialize")]
    pub estimated_velocity_m_per_s: f64,
    /// Force reference of the last control sample (N).
    #[serde(serialize_with = "number::serialize")]
    pub force_reference_n: f64,
    /// Pressure reference of A (Pa).
    #[serde(serialize_with = "number::serialize")]
    pub pressure_a_ref_pa: f64,
    /// Pressure reference of B (Pa).
    #[serde(serialize_with = "number::serialize")]
    pub pressure_b_ref_pa: f64,
    /// Predicted pressure of A at the next sample (Pa).
    #[serde(serialize_with = "number::serialize")]
    pub pressure_a_predicted_pa: f64,
    /// Predicted pressure of B at the next sample (Pa).
    #[serde(serialize_with = "number::serialize")]
    pub pressure_b_predicted_pa: f64,
    /// Predicted force at the next sample (N).
    #[serde(serialize_with = "number::serialize")]
    pub force_predicted_n: f64,
    /// Opening code of the P-A path.
    pub code_pa: u64,
    /// Opening code of the A-T path.
    pub code_at: u64,
    /// Opening code of the P-B path.
    pub code_pb: u64,
    /// Opening code of the B-T path.
    pub code_bt: u64,
    /// Opening of the P-A DFCU as a fraction of its capacity.
    #[serde(serialize_with = "number::serialize")]
    pub opening_pa: f64,
    /// Opening of the A-T DFCU as a fraction of its capacity.
    #[serde(serialize_with = "number::serialize")]
    pub opening_at: f64,
    /// Opening of the P-B DFCU as a fraction of its capacity.
    #[serde(serialize_with = "number::serialize")]
    pub opening_pb: f64,
    /// Opening of the B-T DFCU as a fraction of its capacity.
    #[serde(serialize_with = "number::serialize")]
    pub opening_bt: f64,
    /// Position reference minus true position (m); `None` (an empty cell) without a motion
    /// reference, where there is no position to track.
    #[serde(serialize_with = "number::serialize_option")]
    pub position_error_m: Option<f64>,
    /// Force reference minus hydraulic force (N).
    #[serde(serialize_with = "number::serialize")]
    pub force_error_n: f64,
    /// Measured chamber A pressure (Pa).
    #[serde(serialize_with = "number::serialize")]
    pub measured_pressure_a_pa: f64,
    /// Measured chamber B pressure (Pa).
    #[serde(serialize_with = "number::serialize")]
    pub measured_pressure_b_pa: f64,
    /// Measured supply pressure (Pa).
    #[serde(serialize_with = "number::serialize")]
    pub supply_pressure_pa: f64,
    /// Measured tank pressure (Pa).
    #[serde(serialize_with = "number::serialize")]
    pub tank_pressure_pa: f64,
}

impl TraceRecord {
    /// The record of `row`; `motion_reference` as [`Trace::motion_reference`].
    pub fn new(row: &TraceRow, motion_reference: bool) -> Self {
        let s = &row.state;
        let p = &row.prediction;
        let (motion, force) = if motion_reference {
            (Some(row), None)
        } else {
            (None, Some(row))
        };
        Self {
            time_s: row.time,
            position_ref_m: motion.map(|r| r.reference),
            velocity_ref_m_per_s: motion.map(|r| r.reference_rate),
            force_ref_signal_n: force.map(|r| r.reference),
            force_ref_rate_n_per_s: force.map(|r| r.reference_rate),
            position_m: s.position,
            velocity_m_per_s: s.velocity,
            pressure_a_pa: s.pressure_a,
            pressure_b_pa: s.pressure_b,
            force_n: s.force,
            measured_position_m: row.measured_position,
            estimated_velocity_m_per_s: row.estimated_velocity,
            force_reference_n: row.force_reference,
            pressure_a_ref_pa: p.pressure_a_ref,
            pressure_b_ref_pa: p.pressure_b_ref,
            pressure_a_predicted_pa: p.pressure_a,
            pressure_b_predicted_pa: p.pressure_b,
            force_predicted_n: p.force,
            code_pa: row.command.pa,
            code_at: row.command.at,
            code_pb: row.command.pb,
            code_bt: row.command.bt,
            opening_pa: s.opening.pa,
            opening_at: s.opening.at,
            opening_pb: s.opening.pb,
            opening_bt: s.opening.bt,
            position_error_m: motion.map(|r| r.reference - s.position),
            force_error_n: row.force_reference - s.force,
            measured_pressure_a_pa: row.measured_pressure_a,
            measured_pressure_b_pa: row.measured_pressure_b,
            supply_pressure_pa: row.supply_pressure,
            tank_pressure_pa: row.tank_pressure,
        }
    }
}

/// Numbers as text for tables: the shortest text that reads back to the same `f64`, and
/// `serialize_with` helpers that write it.
pub mod number {
    use serde::Serializer;

    /// The shortest of the plain (`16`, `0.001`) and the scientific (`1.2e9`) text of `x`,
    /// both of which read back to the same `f64`; a non-finite number is empty.
    pub fn format(x: f64) -> String {
        if x.is_finite() {
            let plain = format!("{x}");
            let sci = format!("{x:e}");
            if sci.len() < plain.len() {
                sci
            } else {
                plain
            }
        } else {
            String::new()
        }
    }

    /// Serialises `x` as the string [`format()`] gives (`serialize_with`).
    pub fn serialize<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&format(*x))
    }

    /// Serialises `Some(x)` as [`serialize`] does and `None` as an empty string
    /// (`serialize_with`).
    pub fn serialize_option<S: Serializer>(x: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&x.map(format).unwrap_or_default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_read_back_in_their_shortest_text() {
        for x in [0.0, 1.0, -2.5, 1e-5, 1.2e9, 0.1 + 0.2, 123456.789, 3.0e-12] {
            let s = number::format(x);
            assert_eq!(s.parse::<f64>().unwrap(), x, "{s}");
        }
        assert_eq!(number::format(16.0), "16");
        assert_eq!(number::format(1.2e9), "1.2e9");
        assert_eq!(number::format(f64::NAN), "");
        assert_eq!(number::format(f64::INFINITY), "");
    }

    #[test]
    fn records_name_the_reference_by_its_kind() {
        let mut row = TraceRow {
            reference: 0.1,
            ..TraceRow::default()
        };
        row.state.position = 0.04;
        let motion = TraceRecord::new(&row, true);
        assert_eq!(motion.position_ref_m, Some(0.1));
        assert_eq!(motion.force_ref_signal_n, None);
        assert!((motion.position_error_m.unwrap() - 0.06).abs() < 1e-15);
        let force = TraceRecord::new(&row, false);
        assert_eq!(force.force_ref_signal_n, Some(0.1));
        assert_eq!(force.position_ref_m, None);
        assert_eq!(force.position_error_m, None);
        // 30 columns either way: one pair of reference columns is skipped.
        for r in [motion, force] {
            let v = serde_json::to_value(r).unwrap();
            assert_eq!(v.as_object().unwrap().len(), 30);
            assert_eq!(v["time_s"], "0");
        }
    }
}
