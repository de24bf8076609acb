//! The plant as the controller sees it: one call per control period applies the torques (after the transport
//! delay and the drive's saturation, if on), integrates the nonlinear model over the period in RK4 steps with the
//! torques held (ZOH) and the hand's force evaluated at every stage of every step, at the stage's time and TCP, and returns what the encoders read.
//!
//! Not here: the equations of motion and the integrator (`tau-dynamics`), the controller.

use nalgebra::{Vector3, Vector6};
use tau_dynamics::{Dynamics, DynamicsError, State};
use tau_kinematics::{Joints, Pose};

use crate::Hand;

/// The imperfections of a real rig, each switchable (all on by default).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Realism {
    /// Encoders report whole counts.
    pub quantization: bool,
    /// Torques computed from the encoders read at the start of a period act during the next period.
    pub transport_delay: bool,
    /// The drives saturate at their torque limit.
    pub torque_saturation: bool,
}

impl Default for Realism {
    fn default() -> Self {
        Realism { quantization: true, transport_delay: true, torque_saturation: true }
    }
}

/// How the plant is simulated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantSettings {
    /// Control period (s): torques are held over it.
    pub period_s: f64,
    /// Integration steps per control period ([`substeps_for`] chooses them).
    pub substeps: u32,
    /// Encoder counts per joint revolution, joints 1..6.
    pub counts_per_rev: [f64; 6],
    /// Drive torque limits (N·m).
    pub torque_nm_max: [f64; 6],
    /// Which imperfections are on.
    pub realism: Realism,
}

/// The longest integration step (s) with a hand of at most [`HAND_REFERENCE_N_PER_M`] and
/// [`HAND_REFERENCE_N_S_PER_M`]: one RK4 step per 1 ms period then stays within 6e-9 rad of a 40 times finer
/// step over `wall-push-10n` with such a hand (and within 1e-8 rad over every shipped scenario; docs/modelling.md).
pub const STEP_S_MAX: f64 = 1e-3;
/// The hand stiffness (N/m) up to which [`STEP_S_MAX`] holds; a stiffer hand scales the step by √(ref / k).
pub const HAND_REFERENCE_N_PER_M: f64 = 1e4;
/// The hand damping (N·s/m) up to which [`STEP_S_MAX`] holds; more damping scales the step by ref / c.
pub const HAND_REFERENCE_N_S_PER_M: f64 = 100.0;

/// Integration steps per control period: at least `requested`, and enough that the step stays at or below
/// [`STEP_S_MAX`] scaled for the hand's spring (its time constant goes as 1/√k) and damper (as 1/c), so that a
/// stiff grip is resolved as well as the reference one.
pub fn substeps_for(period_s: f64, requested: u32, hand: &Hand) -> u32 {
    let (k, c) = hand.spring.as_ref().map_or((0.0, 0.0), |s| (s.stiffness_n_per_m, s.damping_n_s_per_m));
    let scale = (HAND_REFERENCE_N_PER_M / k.max(HAND_REFERENCE_N_PER_M))
        .sqrt()
        .min(HAND_REFERENCE_N_S_PER_M / c.max(HAND_REFERENCE_N_S_PER_M));
    let step_s = STEP_S_MAX * scale;
    requested.max((period_s / step_s - 1e-9).ceil() as u32).max(1)
}

/// The simulated device.
#[derive(Clone, Debug)]
pub struct Plant {
    model: Dynamics,
    settings: PlantSettings,
    state: State,
    hand: Hand,
    steps: u64,
    delayed_nm: Vector6<f64>,
    applied_nm: Vector6<f64>,
    hand_force_n: Vector3<f64>,
}

impl Plant {
    /// A plant at `start`, with a hand.
    pub fn new(model: Dynamics, settings: PlantSettings, start: State, hand: Hand) -> Plant {
        Plant {
            model,
            settings,
            state: start,
            hand,
            steps: 0,
            delayed_nm: Vector6::zeros(),
            applied_nm: Vector6::zeros(),
            hand_force_n: Vector3::zeros(),
        }
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.step_s()
    }

    /// The integration step (s).
    pub fn step_s(&self) -> f64 {
        self.settings.period_s / f64::from(self.settings.substeps.max(1))
    }

    /// The model.
    pub fn model(&self) -> &Dynamics {
        &self.model
    }

    /// The full state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The true TCP pose.
    pub fn tcp(&self) -> Pose {
        self.model.tcp_pose(&self.state.platform)
    }

    /// The true TCP velocity (m/s): v + ω × (R t).
    pub fn tcp_velocity_m_per_s(&self) -> Vector3<f64> {
        tcp_motion(&self.model, &self.state).1
    }

    /// The true joint angles and rates.
    pub fn joints(&self) -> Result<(Joints, Vector6<f64>), DynamicsError> {
        self.model.joint_state(&self.state)
    }

    /// What the encoders read now: the joint angles, in whole counts when quantization is on.
    pub fn encoders(&self) -> Result<Joints, DynamicsError> {
        Ok(self.encoders_of(&self.model.joints(&self.state.platform)?))
    }

    /// What the encoders read at the true joint angles `q_rad` (the plant's now, computed by the caller).
    pub fn encoders_of(&self, q_rad: &Joints) -> Joints {
        if !self.settings.realism.quantization {
            return *q_rad;
        }
        Joints::from_fn(|j, _| {
            let count = std::f64::consts::TAU / self.settings.counts_per_rev[j];
            (q_rad[j] / count).floor() * count
        })
    }

    /// Torques acting on the plant during the last period (N·m).
    pub fn applied_nm(&self) -> Vector6<f64> {
        self.applied_nm
    }

    /// The hand's force on the TCP at the end of the last period (N).
    pub fn hand_force_n(&self) -> Vector3<f64> {
        self.hand_force_n
    }

    /// One control period under `commanded_nm`.
    pub fn advance(&mut self, commanded_nm: &Vector6<f64>) -> Result<(), DynamicsError> {
        let s = self.settings;
        let mut torque = if s.realism.transport_delay {
            let now = self.delayed_nm;
            self.delayed_nm = *commanded_nm;
            now
        } else {
            *commanded_nm
        };
        if s.realism.torque_saturation {
            for j in 0..6 {
                torque[j] = torque[j].clamp(-s.torque_nm_max[j], s.torque_nm_max[j]);
            }
        }
        self.applied_nm = torque;
        let dt = self.step_s();
        if !torque.iter().all(|x| x.is_finite()) {
            return Err(DynamicsError::NonFinite { what: "torque input" });
        }
        for _ in 0..s.substeps.max(1) {
            let t0_s = self.time_s();
            let (model, hand) = (&self.model, &self.hand);
            // The hand at every stage, at the stage's time: its spring and damper act on the stage's TCP. The
            // last stage takes the profiles' value just before the step's end: a step in a force profile or in
            // the target's velocity at a step boundary belongs to the next step, as when it was held.
            let end_s = dt * (1.0 - 1e-9);
            let stage_inputs = |dt_s: f64, stage: &State, _: &Joints, _: &Vector6<f64>| {
                let (tcp_m, tcp_velocity) = tcp_motion(model, stage);
                (torque, hand.force(t0_s + dt_s.min(end_s), &tcp_m, &tcp_velocity))
            };
            self.state = self.model.step_with_timed_inputs(&self.state, stage_inputs, dt)?;
            self.steps += 1;
        }
        let (tcp_m, tcp_velocity) = tcp_motion(&self.model, &self.state);
        self.hand_force_n = self.hand.force(self.time_s(), &tcp_m, &tcp_velocity);
        if !self.hand_force_n.iter().all(|x| x.is_finite()) {
            return Err(DynamicsError::NonFinite { what: "hand force" });
        }
        Ok(())
    }
}

/// The TCP's position (m) and velocity (m/s: v + ω × (R t)) in `state`.
fn tcp_motion(model: &Dynamics, state: &State) -> (Vector3<f64>, Vector3<f64>) {
    let v = state.twist.fixed_rows::<3>(0).into_owned();
    let w = state.twist.fixed_rows::<3>(3).into_owned();
    let lever = state.platform.orientation * model.kinematics().geometry().tcp_in_platform_m;
    (model.tcp_pose(&state.platform).position_m, v + w.cross(&lever))
}
