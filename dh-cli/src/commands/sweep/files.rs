//! The files of a finished sweep: `sweep.csv`, `sweep.json` and the figures.

use serde::{Deserialize, Serialize};

use dh_core::trace::number;
use dh_core::Metrics;

use crate::commands::sweep_plot::{self, Layout};
use crate::montecarlo::RandomVary;
use crate::output::{csv_header, Outputs};

use super::{grid, ShardFile, Sweep, SweepRun, Vary, VERSION};

/// The content of `sweep.json`, generic over how the varied keys and the runs are held (as
/// values when a sweep writes it, as their JSON text when `dh merge` copies them).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SweepFile<V, W, R> {
    /// The scenario's name.
    pub scenario: String,
    /// The grid keys and their values.
    pub vary: V,
    /// The random keys and their distributions.
    pub random: W,
    /// The overrides applied to every run.
    pub overrides: Vec<String>,
    /// Samples per grid combination, `null` without Monte Carlo.
    pub samples: Option<usize>,
    /// The seed of the samples, `null` without Monte Carlo.
    pub seed: Option<u64>,
    /// The metric of `sweep.svg`.
    pub metric: String,
    /// The sweep's identity: a hash of the scenario, the varied keys, the overrides, the
    /// samples and the seed, the same in every shard.
    pub sweep_id: String,
    /// The dh version that ran it.
    pub dh_version: String,
    /// Runs of the whole sweep (of every shard).
    pub total_runs: usize,
    /// Which slice this is, `null` for a whole sweep (also a merged one).
    pub shard: Option<ShardFile>,
    /// Worker threads (for a merge: the sum over the shards).
    pub jobs: usize,
    /// Wall-clock time (s) of the sweep (for a merge: the sum over the shards).
    pub wall_s: f64,
    /// The runs, in order of their index.
    pub runs: Vec<R>,
}

/// The columns of `sweep.csv` after the run index and the varied values: the metrics and
/// times of one run (empty if it failed) and why it failed (empty if it did not).
#[derive(Debug, Default, Serialize)]
struct SweepColumns<'a> {
    #[serde(serialize_with = "number::serialize_option")]
    max_position_error_m: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    rms_position_error_m: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    peak_velocity_m_per_s: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    reference_peak_velocity_m_per_s: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    performance_index_s: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    performance_index_simulated_peak_s: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    max_force_error_n: Option<f64>,
    valve_switches: Option<u64>,
    valve_switches_pa: Option<u64>,
    valve_switches_at: Option<u64>,
    valve_switches_pb: Option<u64>,
    valve_switches_bt: Option<u64>,
    #[serde(serialize_with = "number::serialize_option")]
    max_valve_switching_frequency_hz: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    min_valve_switch_interval_s: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    supply_j: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    returned_to_tank_j: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    throttling_loss_j: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    mechanical_work_j: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    mechanical_work_out_j: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    friction_loss_j: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    load_work_j: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    kinetic_change_j: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    end_stop_loss_j: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    friction_hold_loss_j: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    mechanical_residual_j: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    stored_change_j: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    cavitation_floor_j: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    balance_residual_j: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    efficiency: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    simulated_s: Option<f64>,
    #[serde(serialize_with = "number::serialize_option")]
    wall_s: Option<f64>,
    error: &'a str,
}

/// The value of the numeric `sweep.csv` column `column` in run `r` (`supply_j`,
/// `efficiency`, ...), as the file has it; `None` where its cell is empty.
pub(super) fn column_value(column: &str, r: &SweepRun) -> Option<f64> {
    // Numbers are written as their shortest text (`number::serialize_option`), counts as
    // numbers.
    match &serde_json::to_value(SweepColumns::of(r)).ok()?[column] {
        serde_json::Value::String(t) => t.parse().ok(),
        v => v.as_f64(),
    }
}

impl<'a> SweepColumns<'a> {
    fn of(r: &'a SweepRun) -> Self {
        let error = r.error.as_deref().unwrap_or("");
        let (Some(m), Some(run)) = (&r.metrics, &r.run) else {
            return Self {
                error,
                ..Self::default()
            };
        };
        let w = &m.valve_switches;
        let e = m.energy.as_ref();
        Self {
            max_position_error_m: m.max_position_error_m,
            rms_position_error_m: m.rms_position_error_m,
            peak_velocity_m_per_s: Some(m.peak_velocity_m_per_s),
            reference_peak_velocity_m_per_s: m.reference_peak_velocity_m_per_s,
            performance_index_s: m.performance_index_s,
            performance_index_simulated_peak_s: m.performance_index_simulated_peak_s,
            max_force_error_n: Some(m.max_force_error_n),
            valve_switches: Some(m.total_switches()),
            valve_switches_pa: Some(w.pa),
            valve_switches_at: Some(w.at),
            valve_switches_pb: Some(w.pb),
            valve_switches_bt: Some(w.bt),
            max_valve_switching_frequency_hz: Some(m.max_valve_switching_frequency_hz),
            min_valve_switch_interval_s: m.min_valve_switch_interval_s,
            supply_j: e.map(|e| e.supply_j),
            returned_to_tank_j: e.map(|e| e.returned_to_tank_j),
            throttling_loss_j: e.map(|e| {
                let t = &e.throttling_loss_j;
                t.pa + t.at + t.pb + t.bt
            }),
            mechanical_work_j: e.map(|e| e.mechanical_work_j),
            mechanical_work_out_j: e.map(|e| e.mechanical_work_out_j),
            friction_loss_j: e.map(|e| e.friction_loss_j),
            load_work_j: e.map(|e| e.load_work_j),
            kinetic_change_j: e.map(|e| e.kinetic_change_j),
            end_stop_loss_j: e.map(|e| e.end_stop_loss_j),
            friction_hold_loss_j: e.map(|e| e.friction_hold_loss_j),
            mechanical_residual_j: e.map(|e| e.mechanical_residual_j),
            stored_change_j: e.map(|e| e.stored_change_j),
            cavitation_floor_j: e.map(|e| e.cavitation_floor_j),
            balance_residual_j: e.map(|e| e.balance_residual_j),
            efficiency: e.and_then(|e| e.efficiency),
            simulated_s: Some(run.simulated_s),
            wall_s: Some(run.wall_s),
            error,
        }
    }
}

/// `sweep.csv`: the run index, the sample index (Monte Carlo only), one column per grid key
/// then per random key (the value as written), then [`SweepColumns`]. The varied keys are
/// known only at run time, so the header is written field by field: the keys, then the
/// names of the derived columns.
fn sweep_csv(vary: &[Vary], random: &[RandomVary], runs: &[SweepRun]) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.write_field("run")?;
    if !random.is_empty() {
        w.write_field("sample")?;
    }
    for k in vary
        .iter()
        .map(|v| &v.key)
        .chain(random.iter().map(|r| &r.key))
    {
        w.write_field(k)?;
    }
    w.write_record(&csv_header(&SweepColumns::default())?)?;
    for r in runs {
        w.write_field(r.index.to_string())?;
        if let Some(s) = r.sample {
            w.write_field(s.to_string())?;
        }
        for c in &r.columns {
            w.write_field(c)?;
        }
        w.serialize(SweepColumns::of(r))?;
    }
    w.into_inner().map_err(|e| e.into_error().into())
}

impl Sweep {
    /// What the figure needs to know of the sweep besides the rows of `sweep.csv`.
    pub fn layout(&self) -> Layout {
        Layout {
            name: self.name.clone(),
            grid: self
                .spec
                .vary
                .iter()
                .map(|v| (v.key.clone(), v.raw.clone()))
                .collect(),
            random: self.spec.random.iter().map(|r| r.key.clone()).collect(),
            samples: self.spec.samples.unwrap_or(1),
        }
    }

    /// `sweep.csv`, `sweep.json` and, for a whole sweep (a shard draws no figures: `dh
    /// merge` draws the whole sweep's), the figures ([`outputs_with`](Self::outputs_with)).
    pub fn outputs(&self) -> anyhow::Result<Outputs> {
        self.outputs_with(true)
    }

    /// `sweep.csv`, `sweep.json` and, if `plots` and the sweep is whole (not a shard): (if
    /// there is something to draw of the metric) `sweep.svg` and (if the runs track a
    /// motion reference) `sweep-switches.svg`, the max position error against the valve
    /// switches ([`crate::energy::sweep_tradeoff`]).
    pub fn outputs_with(&self, plots: bool) -> anyhow::Result<Outputs> {
        let plots = plots && self.spec.shard.is_none();
        let mut outputs = Outputs::new();
        let csv = sweep_csv(&self.spec.vary, &self.spec.random, &self.runs)?;
        let layout = self.layout();
        let svg = if plots {
            sweep_plot::svg(&layout, &csv, &self.metric)?
        } else {
            None
        };
        outputs.add("sweep.csv", csv);
        outputs.add_json(
            "sweep.json",
            &SweepFile {
                scenario: self.name.clone(),
                vary: &self.spec.vary,
                random: &self.spec.random,
                overrides: self.sets.iter().map(|s| s.display()).collect(),
                samples: self.spec.samples,
                seed: self.spec.seed,
                metric: self.metric.clone(),
                sweep_id: self.id.clone(),
                dh_version: VERSION.to_owned(),
                total_runs: self.total,
                shard: self.spec.shard.map(|s| ShardFile {
                    index: s.index,
                    count: s.count,
                    runs: self.runs.iter().map(|r| r.index).collect(),
                }),
                jobs: self.jobs,
                wall_s: self.wall_s,
                runs: self.runs.iter().collect::<Vec<_>>(),
            },
        )?;
        if let Some(svg) = svg {
            outputs.add("sweep.svg", svg);
        }
        if !plots {
            return Ok(outputs);
        }
        // Each run's grid indices (a shard holds some of the runs; samples share a combination).
        let full = grid(&self.spec.vary)?;
        let runs: Vec<(Option<&Metrics>, Vec<usize>)> = self
            .runs
            .iter()
            .map(|r| {
                let combination = full[r.index / self.spec.samples.unwrap_or(1)].clone();
                (r.metrics.as_ref(), combination)
            })
            .collect();
        let along: Vec<f64> = self.spec.vary.first().map_or(Vec::new(), |v| {
            (v.values.iter().enumerate())
                .map(|(i, x)| match x {
                    toml::Value::Float(f) => *f,
                    toml::Value::Integer(n) => *n as f64,
                    _ => i as f64,
                })
                .collect()
        });
        if let Some(fig) = crate::energy::sweep_tradeoff(&self.name, &layout.grid, &along, &runs) {
            outputs.add("sweep-switches.svg", fig.to_svg()?);
        }
        Ok(outputs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::commands::simulate::RunInfo;
    use dh_core::Metrics;

    #[test]
    fn every_numeric_column_is_a_metric_to_plot() {
        let text = String::from_utf8(sweep_csv(&[], &[], &[]).unwrap()).unwrap();
        let header: Vec<&str> = text.trim_end().split(',').collect();
        assert_eq!(header.first(), Some(&"run"));
        assert_eq!(header.last(), Some(&"error"));
        assert_eq!(
            header[1..header.len() - 1],
            crate::commands::sweep_plot::METRICS
        );
    }

    #[test]
    fn failed_runs_keep_every_column() {
        let vary = [Vary::parse("plant.mass=1,2").unwrap()];
        let mut ok = SweepRun {
            index: 0,
            sample: None,
            columns: vec!["1".into()],
            values: serde_json::Map::new(),
            metrics: Some(Metrics::of(&dh_core::Trace::default())),
            run: Some(RunInfo {
                simulated_s: 16.0,
                wall_s: 1.2e9,
            }),
            faults: None,
            error: None,
        };
        ok.metrics.as_mut().unwrap().max_position_error_m = Some(0.5);
        let failed = SweepRun {
            index: 1,
            sample: None,
            columns: vec!["2".into()],
            values: serde_json::Map::new(),
            metrics: None,
            run: None,
            faults: None,
            error: Some("it failed, \"badly\"".into()),
        };
        let text = String::from_utf8(sweep_csv(&vary, &[], &[ok, failed]).unwrap()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[0],
            "run,plant.mass,max_position_error_m,rms_position_error_m,peak_velocity_m_per_s,\
             reference_peak_velocity_m_per_s,performance_index_s,\
             performance_index_simulated_peak_s,max_force_error_n,valve_switches,\
             valve_switches_pa,valve_switches_at,valve_switches_pb,valve_switches_bt,\
             max_valve_switching_frequency_hz,min_valve_switch_interval_s,supply_j,\
             returned_to_tank_j,throttling_loss_j,mechanical_work_j,mechanical_work_out_j,\
             friction_loss_j,load_work_j,kinetic_change_j,end_stop_loss_j,friction_hold_loss_j,\
             mechanical_residual_j,stored_change_j,cavitation_floor_j,balance_residual_j,\
             efficiency,simulated_s,wall_s,error"
        );
        assert!(lines[1].starts_with("0,1,0.5,"), "{}", lines[1]);
        assert!(lines[1].ends_with(",16,1.2e9,"), "{}", lines[1]);
        // The error stays in the error column: as many fields as the header.
        assert_eq!(
            lines[2],
            "1,2,,,,,,,,,,,,,,,,,,,,,,,,,,,,,,,,\"it failed, \"\"badly\"\"\""
        );
        let mut r = csv::Reader::from_reader(text.as_bytes());
        let n = r.headers().unwrap().len();
        assert!(r.records().all(|rec| rec.unwrap().len() == n));
    }
}
