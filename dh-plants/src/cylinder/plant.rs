//! The running cylinder: the state, the valve dynamics and the fixed-step integration.

use dh_core::error::{DhError, Result};
use dh_core::ode::{rk4_step, Derivative};
use dh_core::{
    Diagnostics, EnergyIntegrals, FlowLaw, FrictionModel, IntegrationSteps, LoadModel,
    Measurements, PerPath, Plant, PlantState, ValveCommand, ValveFault,
};
use dh_valves::dynamics::{ValveDynamics, TIME_EPSILON};

use super::model::{
    check_state, check_step, quantise, rhs_powers, ConstantForce, DynLoad, LoadForce, LoadKind,
    Model, Powers, StepCheck, CAVITATION, FRICTION, LOAD, MECHANICAL, MECHANICAL_OUT, STORED,
    SUPPLY, TANK, THROTTLING,
};
use super::{State, POSITION, PRESSURE_A, PRESSURE_B, VELOCITY};

/// The running cylinder plant, built by [`CylinderConfig`](super::CylinderConfig): the
/// precomputed constants of eq 1, the friction and load models, the valve dynamics and the
/// state.
#[derive(Debug, Clone)]
pub struct Cylinder {
    pub(super) model: Model,
    pub(super) friction: Box<dyn FrictionModel>,
    pub(super) load: Box<dyn LoadModel>,
    pub(super) valves: ValveDynamics,
    pub(super) state: State,
    pub(super) time: f64,
    /// RK4 steps taken since the plant was built.
    pub(super) steps: u64,
    /// The energy integrals since the plant was built (J), by the indices of
    /// [`Powers`]: the RK4 quadrature of the power terms at the stages of every step.
    pub(super) energy: Powers,
    /// Steps in which friction would have reversed or sped up the piston, so that it was
    /// held instead (see the module doc, "Friction").
    pub(super) sticks: u64,
    /// Half the moving mass (kg), for the kinetic terms of the energy account.
    pub(super) half_mass: f64,
    /// The velocity the plant was built with (after the end stops), m/s.
    pub(super) initial_velocity: f64,
    /// [`EnergyIntegrals::end_stop_loss`] so far (J).
    pub(super) end_stop_loss: f64,
    /// [`EnergyIntegrals::friction_hold_loss`] so far (J).
    pub(super) friction_hold_loss: f64,
}

impl Cylinder {
    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The state vector `(x, v, pA, pB)`.
    pub fn state_vector(&self) -> State {
        self.state
    }

    /// The time derivative of the state now (eq 1 with the end-stop and cavitation rules).
    pub fn derivative(&self) -> State {
        let (m, valves, friction, load) = (
            &self.model,
            &self.valves,
            self.friction.as_ref(),
            self.load.as_ref(),
        );
        match self.valves.flow_law() {
            FlowLaw::Exact => {
                rhs_powers::<false>(m, valves, friction, load, self.time, &self.state).0
            }
            FlowLaw::Fast => {
                rhs_powers::<true>(m, valves, friction, load, self.time, &self.state).0
            }
        }
    }

    /// Number of RK4 steps taken since the plant was built.
    pub fn step_count(&self) -> u64 {
        self.steps
    }

    /// Replaces the external load from now on (a load that changes during a run), after
    /// validating it; errors name its fields (`force`).
    pub fn set_load(&mut self, load: Box<dyn LoadModel>) -> Result<()> {
        load.validate()?;
        self.load = load;
        Ok(())
    }

    /// Replaces the external load without validating it: for tests of the checks made
    /// during a run (a non-finite state stops [`Plant::advance`] with an error).
    pub fn set_load_unchecked(&mut self, load: Box<dyn LoadModel>) {
        self.load = load;
    }

    /// The valve dynamics (present openings, pending commands).
    pub fn valves(&self) -> &ValveDynamics {
        &self.valves
    }

    /// The energy account since the plant was built ([`Plant::energy`], never `None`).
    pub fn energy_integrals(&self) -> EnergyIntegrals {
        let e = &self.energy;
        EnergyIntegrals {
            supply: e[SUPPLY],
            returned_to_tank: e[TANK],
            throttling_loss: PerPath {
                pa: e[THROTTLING],
                at: e[THROTTLING + 1],
                pb: e[THROTTLING + 2],
                bt: e[THROTTLING + 3],
            },
            mechanical_work: e[MECHANICAL],
            mechanical_work_out: e[MECHANICAL_OUT],
            stored_change: e[STORED],
            cavitation_floor: e[CAVITATION],
            friction_loss: e[FRICTION],
            load_work: e[LOAD],
            kinetic_change: self.half_mass
                * (self.state[VELOCITY] * self.state[VELOCITY]
                    - self.initial_velocity * self.initial_velocity),
            end_stop_loss: self.end_stop_loss,
            friction_hold_loss: self.friction_hold_loss,
        }
    }
}

/// Eq 1 at the four RK4 stages of one step, with the stage times precomputed; sums the
/// power terms of the stages with RK4's weights (1, 2, 2, 1) into `powers`. `FAST`: the
/// valves' fast flow law ([`rhs_powers`]); `L`, the load.
struct Stages<'a, const FAST: bool, L> {
    model: &'a Model,
    valves: &'a ValveDynamics,
    friction: &'a dyn FrictionModel,
    load: L,
    times: [f64; 4],
    powers: &'a mut Powers,
}

impl<'a, const FAST: bool, L: LoadForce> Stages<'a, FAST, L> {
    /// One RK4 step of `h` from `y` at `t0` for `model`, its power terms summed into
    /// `powers` (set to zero first).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn step(
        model: &'a Model,
        valves: &'a ValveDynamics,
        friction: &'a dyn FrictionModel,
        load: L,
        t0: f64,
        h: f64,
        y: &State,
        powers: &'a mut Powers,
    ) -> State {
        *powers = Powers::zeros();
        let stages = Self {
            model,
            valves,
            friction,
            load,
            times: [t0, t0 + 0.5 * h, t0 + 0.5 * h, t0 + h],
            powers,
        };
        rk4_step(y, h, stages)
    }
}

impl<const FAST: bool, L: LoadForce> Derivative<4> for Stages<'_, FAST, L> {
    #[inline(always)]
    fn at(&mut self, stage: usize, y: &State) -> State {
        let (d, p) = rhs_powers::<FAST>(
            self.model,
            self.valves,
            self.friction,
            self.load,
            self.times[stage],
            y,
        );
        if stage == 1 || stage == 2 {
            *self.powers += p * 2.0;
        } else {
            *self.powers += p;
        }
        d
    }
}

impl Cylinder {
    /// [`Plant::advance`] for a finite `duration >= 0`, with the valves' fast flow law if
    /// `FAST` ([`Stages`]), for the load as `K` takes it (the plug-in, or its constant
    /// force).
    fn advance_with<const FAST: bool, K: LoadKind>(&mut self, duration: f64) -> Result<()> {
        let friction = self.friction.as_ref();
        let load = K::of(self.load.as_ref());
        let m = self.model;
        let x_blocked = self.state[POSITION];
        let t_end = self.time + duration;
        let mut t = self.time;
        while t < t_end {
            self.valves.settle(t);
            let brk = self.valves.next_break();
            let seg_end = if brk >= t_end - TIME_EPSILON {
                t_end
            } else {
                brk
            };
            let len = seg_end - t;
            let n = ((len / m.step) * (1.0 - 1e-9)).ceil().max(1.0);
            let h = len / n;
            let valves = &self.valves;
            for k in 0..n as usize {
                let t0 = t + k as f64 * h;
                let mut powers = Powers::zeros();
                let mut y = Stages::<FAST, _>::step(
                    &m,
                    valves,
                    friction,
                    load,
                    t0,
                    h,
                    &self.state,
                    &mut powers,
                );
                let check = if m.blocked {
                    StepCheck::Fine
                } else {
                    check_step(&m, friction, load, t0, h, &self.state, &y)
                };
                if let StepCheck::Unstable { limit } = check {
                    self.time = t0;
                    return Err(DhError::StateOutOfBounds {
                        time: t0 + h,
                        quantity: "piston speed (m/s) after one integration step",
                        value: y[VELOCITY].abs(),
                        limit,
                    });
                }
                if check == StepCheck::Stick {
                    // Friction RK4 did not resolve: the piston sticks for this step (it is
                    // held where it is, the pressures follow the flows).
                    let mut held = m;
                    held.blocked = true;
                    let mut start = self.state;
                    self.friction_hold_loss += self.half_mass * (start[VELOCITY] * start[VELOCITY]);
                    start[VELOCITY] = 0.0;
                    // The step's energy account is the held step's.
                    y = Stages::<FAST, _>::step(
                        &held,
                        valves,
                        friction,
                        load,
                        t0,
                        h,
                        &start,
                        &mut powers,
                    );
                    self.sticks += 1;
                }
                if let Err(e) = check_state(&m, &y, t0 + h) {
                    self.time = t0;
                    return Err(e);
                }
                let v = y[VELOCITY];
                m.constrain(&mut y, x_blocked);
                if y[VELOCITY] != v {
                    // An end stop zeroed the velocity into it (a blocked piston has none).
                    self.end_stop_loss += self.half_mass * (v * v);
                }
                self.state = y;
                // The same quadrature as the state's: (k1 + 2 k2 + 2 k3 + k4) h / 6.
                self.energy += powers * (h / 6.0);
            }
            self.steps += n as u64;
            t = seg_end;
        }
        self.time = t_end;
        self.valves.settle(t_end);
        Ok(())
    }
}

impl Plant for Cylinder {
    fn command(&mut self, command: &ValveCommand) {
        self.valves.command(self.time, command);
    }

    fn advance(&mut self, duration: f64) -> Result<()> {
        if !(duration.is_finite() && duration >= 0.0) {
            return Err(DhError::InvalidParameter {
                field: "duration".to_owned(),
                value: duration,
                reason: "must be finite and >= 0".to_owned(),
            });
        }
        // The loop instantiated per flow law, so the exact one's carries nothing of the fast,
        // and for a constant load, which then costs no call.
        match (self.valves.flow_law(), self.load.constant_force().is_some()) {
            (FlowLaw::Exact, true) => self.advance_with::<false, ConstantForce>(duration),
            (FlowLaw::Fast, true) => self.advance_with::<true, ConstantForce>(duration),
            (FlowLaw::Exact, false) => self.advance_with::<false, DynLoad>(duration),
            (FlowLaw::Fast, false) => self.advance_with::<true, DynLoad>(duration),
        }
    }

    fn state(&self) -> PlantState {
        let y = self.state;
        PlantState {
            time: self.time,
            position: y[POSITION],
            velocity: y[VELOCITY],
            pressure_a: y[PRESSURE_A],
            pressure_b: y[PRESSURE_B],
            force: self.model.geometry.force(y[PRESSURE_A], y[PRESSURE_B]),
            opening: PerPath::from_fn(|p| self.valves.opening(p, self.time)),
        }
    }

    fn diagnostics(&self) -> Diagnostics {
        vec![
            ("integration_steps".to_owned(), self.steps as f64),
            ("friction_sticks".to_owned(), self.sticks as f64),
        ]
    }

    fn integration_steps(&self, duration: f64) -> IntegrationSteps {
        // As `advance` cuts an interval without break points (the cast saturates).
        let n = ((duration / self.model.step) * (1.0 - 1e-9))
            .ceil()
            .max(1.0);
        IntegrationSteps {
            steps: n as u64,
            field: "integration_step",
        }
    }

    fn energy(&self) -> Option<EnergyIntegrals> {
        Some(self.energy_integrals())
    }

    fn apply_fault(&mut self, fault: &ValveFault) -> Result<()> {
        if self.valves.apply_fault(self.time, fault) {
            Ok(())
        } else {
            Err(DhError::InvalidParameter {
                field: "valve".to_owned(),
                value: fault.valve as f64,
                reason: format!("path {} has no such valve", fault.path.name()),
            })
        }
    }

    fn sense(&self) -> Measurements {
        let y = self.state;
        Measurements {
            time: self.time,
            position: quantise(y[POSITION], self.model.encoder),
            velocity: 0.0,
            pressure_a: y[PRESSURE_A],
            pressure_b: y[PRESSURE_B],
            supply_pressure: self.model.supply,
            tank_pressure: self.model.tank,
        }
    }
}
