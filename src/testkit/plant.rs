//! Conformance checks of plants ([`PlantConfig`] and the [`Plant`] it builds).
//!
//! Every check builds the plant from its description against `ctx` and, for each input
//! (a valve command and a duration, e.g. from
//! [`strategy::plant_inputs`](super::strategy::plant_inputs)), issues the command and
//! advances the plant by the duration.

use crate::core::{Plant, PlantConfig, PlantContext, PlantState, ValveCommand};

use super::{measurement_bits, Conformance, ConformanceError, Run};

super::checks! {
    "plant": PlantConfig, PlantContext<'_>, Input;
    /// [`deterministic`] and [`finite_state`].
    fn conforms = [deterministic, finite_state];
    /// Two builds of the description, given the same commands and durations, have the same
    /// states and sensor readings after each advance (and before the first), bit for bit,
    /// and their advances succeed or fail alike.
    fn deterministic;
    /// Every advance succeeds, and the state and sensor readings are finite after each (and
    /// before the first).
    fn finite_state;
}

/// One input of the checks: a valve command and how long to advance after it (s).
type Input = (ValveCommand, f64);

fn state_values(s: &PlantState) -> [f64; 10] {
    [
        s.time,
        s.position,
        s.velocity,
        s.pressure_a,
        s.pressure_b,
        s.force,
        s.opening.pa,
        s.opening.at,
        s.opening.pb,
        s.opening.bt,
    ]
}

fn state_bits(s: &PlantState) -> [u64; 10] {
    state_values(s).map(f64::to_bits)
}

impl Run<'_, dyn PlantConfig + '_, PlantContext<'_>, Input> {
    fn plant(&self) -> Result<Box<dyn Plant>, ConformanceError> {
        self.built(self.config.build(self.ctx))
    }

    fn deterministic(&self) -> Conformance {
        let (mut a, mut b) = (self.plant()?, self.plant()?);
        let same = |when: &str, a: &dyn Plant, b: &dyn Plant| {
            let (sa, sb) = (a.state(), b.state());
            if state_bits(&sa) != state_bits(&sb) {
                return Err(self.fail(format!(
                    "{when}: the first build's state is {sa:?}, the second's {sb:?}"
                )));
            }
            let (ma, mb) = (a.sense(), b.sense());
            if measurement_bits(&ma) != measurement_bits(&mb) {
                return Err(self.fail(format!(
                    "{when}: the first build reads {ma:?}, the second {mb:?}"
                )));
            }
            Ok(())
        };
        same("before the first input", &*a, &*b)?;
        for (k, (command, duration)) in self.inputs.iter().enumerate() {
            a.command(command);
            b.command(command);
            let (ra, rb) = (a.advance(*duration), b.advance(*duration));
            if ra != rb {
                return Err(self.fail(format!(
                    "input {k}: the first build's advance gave {ra:?}, the second's {rb:?}"
                )));
            }
            if ra.is_err() {
                return Ok(());
            }
            same(&format!("after input {k}"), &*a, &*b)?;
        }
        Ok(())
    }

    fn finite_state(&self) -> Conformance {
        let mut plant = self.plant()?;
        let finite = |when: &str, plant: &dyn Plant| {
            let state = plant.state();
            if !state_values(&state).iter().all(|v| v.is_finite()) {
                return Err(self.fail(format!("{when}: the state is not finite: {state:?}")));
            }
            let reading = plant.sense();
            if !measurement_bits(&reading)
                .iter()
                .all(|&b| f64::from_bits(b).is_finite())
            {
                return Err(self.fail(format!(
                    "{when}: the sensor readings are not finite: {reading:?}"
                )));
            }
            Ok(())
        };
        finite("before the first input", &*plant)?;
        for (k, (command, duration)) in self.inputs.iter().enumerate() {
            plant.command(command);
            plant.advance(*duration).map_err(|e| {
                self.fail(format!(
                    "input {k}: advancing {duration} s after the command {command:?} failed: {e}"
                ))
            })?;
            finite(&format!("after input {k}"), &*plant)?;
        }
        Ok(())
    }
}
