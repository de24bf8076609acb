//! Time integration of the nonlinear model: one fixed step of the fourth-order Runge–Kutta–Munthe-Kaas scheme
//! on R³ × SO(3) × R⁶ under zero-order-hold torques (or a torque law evaluated at every stage).
//!
//! Position and twist are vectors; the orientation is advanced as `R = exp([ξ]×) R₀` with ξ integrated by the
//! classical RK4 tableau from `ξ̇ = dexp⁻¹_ξ(ω)`, so R stays exactly on SO(3) (up to the quaternion's
//! renormalisation, done once per step). Four evaluations of the equations of motion per step; order 4.
//!
//! Not here: the equations of motion (`model.rs`), the choice of step (the caller's; see the crate tests for the
//! measured accuracy).

use nalgebra::{UnitQuaternion, Vector3, Vector6};
use tau_kinematics::{Joints, Pose};

use crate::so3::{dexp_inv, exp};
use crate::{Dynamics, DynamicsError, State};

/// The rates of one stage: ṗ = v, ξ̇ = dexp⁻¹_ξ(ω), ν̇.
struct Rates {
    position: Vector3<f64>,
    rotation: Vector3<f64>,
    twist: Vector6<f64>,
}

impl Dynamics {
    /// One integration step of `dt_s` under constant motor torques (N·m, zero-order hold) and a constant
    /// world-frame force at the TCP (N). Fourth-order RKMK; four evaluations of the equations of motion.
    pub fn step(
        &self,
        state: &State,
        torques_nm: &Vector6<f64>,
        tcp_force_n: &Vector3<f64>,
        dt_s: f64,
    ) -> Result<State, DynamicsError> {
        if !torques_nm.iter().chain(tcp_force_n.iter()).all(|x| x.is_finite()) {
            return Err(DynamicsError::NonFinite { what: "torque or TCP force input" });
        }
        self.step_with(state, |_, _| *torques_nm, tcp_force_n, dt_s)
    }

    /// As [`Dynamics::step`], with the motor torques given by `torque_law(q, q̇)` at every stage (a
    /// continuous-time control law, a joint spring): for conservative laws the scheme then conserves their
    /// energy to its order, which constant (ZOH) torques sampled from a state-dependent law would not.
    pub fn step_with<F>(
        &self,
        state: &State,
        mut torque_law: F,
        tcp_force_n: &Vector3<f64>,
        dt_s: f64,
    ) -> Result<State, DynamicsError>
    where
        F: FnMut(&Joints, &Vector6<f64>) -> Vector6<f64>,
    {
        self.step_with_inputs(state, |_, q, qdot| (torque_law(q, qdot), *tcp_force_n), dt_s)
    }

    /// The general step: `inputs(stage_state, q, q̇)` returns the motor torques (N·m) and the world-frame TCP
    /// force (N) at every stage, e.g. a stiff spring between the TCP and a user's hand or a wall, which a
    /// constant force over the step would integrate only to first order.
    pub fn step_with_inputs<F>(&self, state: &State, mut inputs: F, dt_s: f64) -> Result<State, DynamicsError>
    where
        F: FnMut(&State, &Joints, &Vector6<f64>) -> (Vector6<f64>, Vector3<f64>),
    {
        self.step_with_timed_inputs(state, |_, stage, q, qdot| inputs(stage, q, qdot), dt_s)
    }

    /// As [`Dynamics::step_with_inputs`], with the stage's time within the step (s: 0, h/2, h/2, h) passed
    /// first, for inputs that also depend on time (a hand following a trajectory, a force ramp): evaluated at
    /// the stage's own time, they keep the scheme's order, where holding them over the step makes it first
    /// order.
    pub fn step_with_timed_inputs<F>(&self, state: &State, mut inputs: F, dt_s: f64) -> Result<State, DynamicsError>
    where
        F: FnMut(f64, &State, &Joints, &Vector6<f64>) -> (Vector6<f64>, Vector3<f64>),
    {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(DynamicsError::InvalidArgument {
                what: "step dt_s",
                requirement: "must be positive and finite",
            });
        }
        let p0 = state.platform.position_m;
        let r0 = state.platform.orientation;
        let nu0 = state.twist;
        let mut rates =
            |t_s: f64, xi: &Vector3<f64>, p: Vector3<f64>, nu: Vector6<f64>| -> Result<Rates, DynamicsError> {
                let stage = State { platform: Pose::new(p, exp(xi) * r0), twist: nu };
                let eom = self.equations_of_motion(&stage)?;
                let (tau, force) = inputs(t_s, &stage, &eom.joints_rad, &eom.joint_rates_rad_per_s);
                let omega = nu.fixed_rows::<3>(3).into_owned();
                Ok(Rates {
                    position: nu.fixed_rows::<3>(0).into_owned(),
                    rotation: dexp_inv(xi, &omega),
                    twist: eom.twist_rate(&tau, &force)?,
                })
            };
        let h = dt_s;
        let k1 = rates(0.0, &Vector3::zeros(), p0, nu0)?;
        let k2 = rates(0.5 * h, &(k1.rotation * (0.5 * h)), p0 + k1.position * (0.5 * h), nu0 + k1.twist * (0.5 * h))?;
        let k3 = rates(0.5 * h, &(k2.rotation * (0.5 * h)), p0 + k2.position * (0.5 * h), nu0 + k2.twist * (0.5 * h))?;
        let k4 = rates(h, &(k3.rotation * h), p0 + k3.position * h, nu0 + k3.twist * h)?;
        let sixth = h / 6.0;
        let p = p0 + (k1.position + (k2.position + k3.position) * 2.0 + k4.position) * sixth;
        let xi = (k1.rotation + (k2.rotation + k3.rotation) * 2.0 + k4.rotation) * sixth;
        let twist = nu0 + (k1.twist + (k2.twist + k3.twist) * 2.0 + k4.twist) * sixth;
        let orientation = UnitQuaternion::new_normalize((exp(&xi) * r0).into_inner());
        let next = State { platform: Pose::new(p, orientation), twist };
        if next.platform.position_m.iter().chain(next.twist.iter()).all(|x| x.is_finite()) {
            Ok(next)
        } else {
            Err(DynamicsError::NonFinite { what: "state after the step" })
        }
    }
}
