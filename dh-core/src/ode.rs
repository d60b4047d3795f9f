//! The one fixed-step integrator of the framework: the classic fourth-order Runge-Kutta
//! step, shared by the cylinder plant and the linear analysis' step responses.
//!
//! ```
//! use dh_core::ode::rk4_step;
//! use nalgebra::SVector;
//!
//! // dy/dt = -y from y(0) = 1: after 0.1 s, e^-0.1 with a local error of about h^5/120.
//! let y = rk4_step(&SVector::<f64, 1>::new(1.0), 0.1, |_, y: &SVector<f64, 1>| -y);
//! assert!((y[0] - (-0.1f64).exp()).abs() < 1e-7);
//! ```

use nalgebra::SVector;

/// The time offsets of the four stages of [`rk4_step`] as fractions of the step:
/// 0, 1/2, 1/2, 1.
pub const RK4_STAGE_FRACTIONS: [f64; 4] = [0.0, 0.5, 0.5, 1.0];

/// The right-hand side of an ODE, evaluated at the stages of [`rk4_step`]. Any
/// `FnMut(usize, &SVector) -> SVector` closure is one; a hot loop implements it on a small
/// struct with an `#[inline(always)]` method, so that all four stages inline.
pub trait Derivative<const N: usize> {
    /// The derivative at stage `stage` (0 to 3) and state `y`.
    fn at(&mut self, stage: usize, y: &SVector<f64, N>) -> SVector<f64, N>;
}

impl<F, const N: usize> Derivative<N> for F
where
    F: FnMut(usize, &SVector<f64, N>) -> SVector<f64, N>,
{
    #[inline(always)]
    fn at(&mut self, stage: usize, y: &SVector<f64, N>) -> SVector<f64, N> {
        self(stage, y)
    }
}

/// One classic RK4 step of length `h` from `y`. `f.at(stage, y)` is the derivative at
/// stage `stage` (0 to 3, at the times `t + RK4_STAGE_FRACTIONS[stage] h`) and state `y`:
///
/// ```text
/// k1 = f(0, y), k2 = f(1, y + h/2 k1), k3 = f(2, y + h/2 k2), k4 = f(3, y + h k3)
/// y(t + h) = y + (k1 + 2 (k2 + k3) + k4) h/6
/// ```
///
/// The order of the floating-point operations is fixed (and bitwise deterministic).
#[inline(always)]
pub fn rk4_step<const N: usize>(
    y: &SVector<f64, N>,
    h: f64,
    mut f: impl Derivative<N>,
) -> SVector<f64, N> {
    let half = 0.5 * h;
    let k1 = f.at(0, y);
    let k2 = f.at(1, &(y + k1 * half));
    let k3 = f.at(2, &(y + k2 * half));
    let k4 = f.at(3, &(y + k3 * h));
    y + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0)
}
