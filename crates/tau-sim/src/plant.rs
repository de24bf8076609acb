//! The plant as the controller sees it: one call per control period applies the torques (after the transport
//! delay and the drive's saturation, if on), integrates the nonlinear model over the period in fine steps with the
//! torques held (ZOH) and the hand's force re-evaluated at every step, and returns what the encoders read.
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
    /// Integration steps per control period (≥ 10 gives ≥ 10 kHz at a 1 ms period).
    pub substeps: u32,
    /// Encoder counts per joint revolution, joints 1..6.
    pub counts_per_rev: [f64; 6],
    /// Drive torque limits (N·m).
    pub torque_nm_max: [f64; 6],
    /// Which imperfections are on.
    pub realism: Realism,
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
        let v = self.state.twist.fixed_rows::<3>(0).into_owned();
        let w = self.state.twist.fixed_rows::<3>(3).into_owned();
        let lever = self.state.platform.orientation * self.model.kinematics().geometry().tcp_in_platform_m;
        v + w.cross(&lever)
    }

    /// The true joint angles and rates.
    pub fn joints(&self) -> Result<(Joints, Vector6<f64>), DynamicsError> {
        self.model.joint_state(&self.state)
    }

    /// What the encoders read now: the joint angles, in whole counts when quantization is on.
    pub fn encoders(&self) -> Result<Joints, DynamicsError> {
        let (q, _) = self.joints()?;
        if !self.settings.realism.quantization {
            return Ok(q);
        }
        Ok(Joints::from_fn(|j, _| {
            let count = std::f64::consts::TAU / self.settings.counts_per_rev[j];
            (q[j] / count).floor() * count
        }))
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
        for _ in 0..s.substeps.max(1) {
            let tcp = self.tcp();
            self.hand_force_n = self.hand.force(self.time_s(), &tcp.position_m, &self.tcp_velocity_m_per_s());
            self.state = self.model.step(&self.state, &torque, &self.hand_force_n, dt)?;
            self.steps += 1;
        }
        Ok(())
    }
}
