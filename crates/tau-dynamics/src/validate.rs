//! Validation of a linear model against the nonlinear one (thesis §4.1.2): the same torque pulse, from the same
//! equilibrium, applied to both; the joint-angle error over time tells the range in which the linear model holds.
//!
//! The nonlinear model is integrated with [`Dynamics::step`] under `u_eq + pulse` (zero-order hold), the linear
//! model `x̃̇ = Ã x̃ + B̃ u` with the same fourth-order Runge–Kutta step and the same piecewise-constant input.
//! Offline only: the report holds the trajectories in `Vec`s.
//!
//! Not here: the linearization itself (`linearize.rs`).

use nalgebra::{SVector, Vector3, Vector6};
use tau_kinematics::Joints;

use crate::linearize::{LinearModel, Matrix12, Matrix12x6};
use crate::{Dynamics, DynamicsError, State};

type Vector12 = SVector<f64, 12>;

/// A rectangular torque pulse added to the equilibrium torques from t = 0, and the simulation it is seen through.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pulse {
    /// The pulse torque per joint (N·m).
    pub torque_nm: Vector6<f64>,
    /// How long the pulse lasts (s); rounded to whole steps.
    pub duration_s: f64,
    /// How long both models are simulated (s); rounded to whole steps.
    pub horizon_s: f64,
    /// Integration step of both models (s).
    pub dt_s: f64,
}

impl Pulse {
    /// A pulse of `magnitude_nm` on one joint (1-based; a number outside 1..=6 gives no pulse).
    pub fn on_joint(joint: usize, magnitude_nm: f64, duration_s: f64, horizon_s: f64, dt_s: f64) -> Pulse {
        let mut torque_nm = Vector6::zeros();
        if (1..=6).contains(&joint) {
            torque_nm[joint - 1] = magnitude_nm;
        }
        Pulse { torque_nm, duration_s, horizon_s, dt_s }
    }
}

/// The two responses and their difference.
#[derive(Clone, Debug, PartialEq)]
pub struct ValidationReport {
    /// Sample times (s), starting at 0.
    pub time_s: Vec<f64>,
    /// Joint angles of the nonlinear model (rad, absolute).
    pub q_nonlinear_rad: Vec<Joints>,
    /// Joint angles of the linear model (rad, absolute: q0 + δq).
    pub q_linear_rad: Vec<Joints>,
    /// Largest |q_nonlinear − q_linear| over time and joints (rad).
    pub max_error_rad: f64,
    /// Root mean square of q_nonlinear − q_linear over time and joints (rad).
    pub rms_error_rad: f64,
    /// Largest |q_linear − q0| over time and joints (rad): the size of the response.
    pub max_response_rad: f64,
}

impl ValidationReport {
    /// `max_error_rad / max_response_rad`: the relative error of the linear model for this pulse.
    pub fn relative_error(&self) -> f64 {
        if self.max_response_rad > 0.0 { self.max_error_rad / self.max_response_rad } else { 0.0 }
    }
}

/// Applies `pulse` to the nonlinear `model` and to `lin` from the equilibrium `lin` was made at and compares
/// the joint angles.
pub fn validate_linear(model: &Dynamics, lin: &LinearModel, pulse: &Pulse) -> Result<ValidationReport, DynamicsError> {
    let bad = |what, requirement| Err(DynamicsError::InvalidArgument { what, requirement });
    if !(pulse.dt_s.is_finite() && pulse.dt_s > 0.0) {
        return bad("pulse.dt_s", "must be positive and finite");
    }
    if !(pulse.horizon_s.is_finite() && pulse.horizon_s >= pulse.dt_s) {
        return bad("pulse.horizon_s", "must be finite and at least one step");
    }
    if !(pulse.duration_s.is_finite() && pulse.duration_s >= 0.0 && pulse.torque_nm.iter().all(|x| x.is_finite())) {
        return bad("pulse", "duration and torques must be finite, duration >= 0");
    }
    const MAX_STEPS: f64 = 1e7;
    let steps_f = (pulse.horizon_s / pulse.dt_s).round();
    if steps_f > MAX_STEPS {
        return bad("pulse.horizon_s", "must be at most 1e7 steps of dt_s");
    }
    let steps = steps_f as usize;
    let pulse_steps = (pulse.duration_s / pulse.dt_s).round() as usize;
    let dt = pulse.dt_s;
    let q0 = lin.joints_rad;
    let mut state = State::at_rest(lin.operating_point);
    let mut x = Vector12::zeros();
    let mut report = ValidationReport {
        time_s: Vec::with_capacity(steps + 1),
        q_nonlinear_rad: Vec::with_capacity(steps + 1),
        q_linear_rad: Vec::with_capacity(steps + 1),
        max_error_rad: 0.0,
        rms_error_rad: 0.0,
        max_response_rad: 0.0,
    };
    let mut sum_sq = 0.0;
    for i in 0..=steps {
        let q_nl = model.joint_state(&state)?.0;
        let q_lin = q0 + x.fixed_rows::<6>(6).into_owned();
        let e = q_nl - q_lin;
        report.max_error_rad = report.max_error_rad.max(e.amax());
        report.max_response_rad = report.max_response_rad.max((q_lin - q0).amax());
        sum_sq += e.norm_squared();
        report.time_s.push(i as f64 * dt);
        report.q_nonlinear_rad.push(q_nl);
        report.q_linear_rad.push(q_lin);
        if i == steps {
            break;
        }
        let u = if i < pulse_steps { pulse.torque_nm } else { Vector6::zeros() };
        state = model.step(&state, &(lin.equilibrium_torques_nm + u), &Vector3::zeros(), dt)?;
        x = rk4_linear(&lin.a_tilde, &lin.b_tilde, &x, &u, dt);
    }
    report.rms_error_rad = (sum_sq / (6 * (steps + 1)) as f64).sqrt();
    Ok(report)
}

/// One classical RK4 step of `ẋ = A x + B u` with u constant.
fn rk4_linear(a: &Matrix12, b: &Matrix12x6, x: &Vector12, u: &Vector6<f64>, dt: f64) -> Vector12 {
    let bu = b * u;
    let f = |x: &Vector12| a * x + bu;
    let k1 = f(x);
    let k2 = f(&(x + k1 * (0.5 * dt)));
    let k3 = f(&(x + k2 * (0.5 * dt)));
    let k4 = f(&(x + k3 * dt));
    x + (k1 + (k2 + k3) * 2.0 + k4) * (dt / 6.0)
}
