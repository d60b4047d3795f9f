//! The force controller's step times: a [`StepTimer`] (a [`RunObserver`]) reads a monotonic
//! clock ([`Instant`]) just before and just after each force-controller step; its buffer is
//! allocated before the run for every control sample, so timing adds no allocation to the
//! loop. A time includes one clock read (tens of ns). Every run of
//! [`crate::commands::simulate`] is timed so.

use std::time::Instant;

use serde::Serialize;

use dh_core::{Measurements, RunObserver, RunSettings, Scenario, ValveCommand};

/// The observer that watches nothing.
pub struct Unobserved;

impl RunObserver for Unobserved {}

/// The number of force-controller steps a run of `run` settings over `duration` seconds
/// makes: one every `sample_time`, the first at t = 0.
pub fn control_samples(run: &RunSettings, duration: f64) -> usize {
    let sensor_steps = (duration / run.sensor_period).round().max(0.0) as usize;
    let every = (run.sample_time / run.sensor_period).round().max(1.0) as usize;
    sensor_steps / every + 1
}

/// Times each force-controller step of a run (a [`RunObserver`]): the wall-clock time from
/// [`before_step`](RunObserver::before_step) to [`after_step`](RunObserver::after_step).
#[derive(Debug, Clone, Default)]
pub struct StepTimer {
    started: Option<Instant>,
    samples_ns: Vec<u64>,
}

impl StepTimer {
    /// A timer with room for `samples` steps: recording them allocates nothing.
    pub fn with_capacity(samples: usize) -> Self {
        Self {
            started: None,
            samples_ns: Vec::with_capacity(samples),
        }
    }

    /// A timer with room for every control sample of a run of `scenario` (built with its
    /// run settings and duration).
    pub fn for_scenario(scenario: &Scenario) -> Self {
        let duration = scenario
            .run
            .duration
            .unwrap_or_else(|| scenario.trajectory.duration());
        Self::with_capacity(control_samples(&scenario.run, duration))
    }

    /// The recorded step times (ns), in run order.
    pub fn samples_ns(&self) -> &[u64] {
        &self.samples_ns
    }

    /// Median, 99th percentile and maximum of the recorded times.
    pub fn times(&self) -> StepTimes {
        StepTimes::of(&self.samples_ns)
    }
}

impl RunObserver for StepTimer {
    fn before_step(&mut self, _: &Measurements, _: f64) {
        self.started = Some(Instant::now());
    }

    fn after_step(&mut self, _: &Measurements, _: f64, _: &ValveCommand) {
        let end = Instant::now();
        if let Some(start) = self.started.take() {
            let ns = end.duration_since(start).as_nanos();
            self.samples_ns.push(u64::try_from(ns).unwrap_or(u64::MAX));
        }
    }
}

/// Statistics of the force controller's step times, in microseconds (`step_time_us` of
/// `compare.json`). With no sample every time is NaN (`null` in JSON).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepTimes {
    /// The median (the mean of the two middle times for an even count).
    #[serde(rename = "median")]
    pub median_us: f64,
    /// The 99th percentile, nearest rank: the smallest time that at least 99 % of the steps
    /// do not exceed.
    #[serde(rename = "p99")]
    pub p99_us: f64,
    /// The longest step.
    #[serde(rename = "max")]
    pub max_us: f64,
    /// Number of steps timed.
    pub samples: usize,
}

impl StepTimes {
    /// The statistics of `samples_ns` (nanoseconds, any order).
    pub fn of(samples_ns: &[u64]) -> Self {
        let mut s = samples_ns.to_vec();
        s.sort_unstable();
        let n = s.len();
        // Divided, not multiplied by 1e-3: 7201 ns reads 7.201, not 7.2010000000000005.
        let us = |ns: u64| ns as f64 / 1e3;
        if n == 0 {
            return Self {
                median_us: f64::NAN,
                p99_us: f64::NAN,
                max_us: f64::NAN,
                samples: 0,
            };
        }
        let median_us = if n % 2 == 1 {
            us(s[n / 2])
        } else {
            (s[n / 2 - 1] as f64 + s[n / 2] as f64) / 2e3
        };
        // Nearest rank: ceil(0.99 n), 1-based.
        let rank = (99 * n).div_ceil(100).max(1);
        Self {
            median_us,
            p99_us: us(s[rank - 1]),
            max_us: us(s[n - 1]),
            samples: n,
        }
    }

    /// A max step time more than 10 times the 99th percentile and above 1 ms: one outlier,
    /// which on a shared machine is preemption, not the controller's work.
    pub fn preempted(&self) -> bool {
        self.max_us > 10.0 * self.p99_us && self.max_us > 1000.0
    }
}

/// Printed after the step times (`dh simulate`, `dh compare`) when a step's max time is far
/// above its 99th percentile ([`StepTimes::preempted`]).
pub const PREEMPTED_NOTE: &str = "probably one sample during which the operating system \
    ran another process (the times are wall-clock), not the controller's work; time on a \
    quiet machine, or read the median and p99";

/// Calls `inner` around each step and times the step with `timer` inside those calls, so
/// that `inner`'s own work is not counted.
pub(crate) struct Timed<'a> {
    /// The caller's observer.
    pub inner: &'a mut dyn RunObserver,
    /// The timer.
    pub timer: &'a mut StepTimer,
}

impl RunObserver for Timed<'_> {
    fn before_step(&mut self, m: &Measurements, force_reference: f64) {
        self.inner.before_step(m, force_reference);
        self.timer.before_step(m, force_reference);
    }

    fn after_step(&mut self, m: &Measurements, force_reference: f64, command: &ValveCommand) {
        self.timer.after_step(m, force_reference, command);
        self.inner.after_step(m, force_reference, command);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_timer_is_sized_for_every_control_sample() {
        let r = crate::scenario::load("paper-250kg", &["run.duration=0.2"]).unwrap();
        let mut timer = StepTimer::for_scenario(&r.scenario);
        let capacity = timer.samples_ns.capacity();
        let mut sim = r.build().unwrap();
        sim.run_observed(&mut timer).unwrap();
        assert_eq!(timer.samples_ns().len(), 51);
        assert_eq!(capacity, 51, "no reallocation during the run");
        assert_eq!(timer.samples_ns.capacity(), capacity);
    }
}
