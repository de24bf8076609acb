//! The classic force-rendering wall (thesis §2.1.1, "traditional" haptic rendering), for contrast with the
//! position control: per cycle, from the same encoders, the same α–β velocity estimate and the same FK,
//! `τ = Jᵀ(k·p·n − b·(n·v)·n) + g(x)` for every wall the tool penetrates (p > 0), clamped to the same torque
//! limits (its own clamp: it is a co-simulation contrast, not a daemon path).
//!
//! Not here: the position-control cycle (`tau-cycle`), the plant.

use nalgebra::{Vector3, Vector6};
use tau_cycle::VelocityEstimator;
use tau_dynamics::Dynamics;
use tau_haptics::Wall;
use tau_kinematics::{Joints, Kinematics, Pose};

/// One cycle's output of the spring–damper controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpringDamperOutput {
    /// Clamped motor torques (N·m); zero on a fault.
    pub torques_nm: Vector6<f64>,
    /// Gravity compensation at the measured pose (N·m).
    pub gravity_nm: Vector6<f64>,
    /// Rendered force at the TCP (N).
    pub force_n: Vector3<f64>,
    /// Whether any wall was penetrated (as measured).
    pub contact: bool,
    /// Set when FK or gravity compensation failed (torques zero).
    pub fault: bool,
}

/// The spring–damper wall controller.
#[derive(Clone, Debug)]
pub struct SpringDamper {
    kinematics: Kinematics,
    model: Dynamics,
    walls: Vec<Wall>,
    stiffness_n_per_m: f64,
    damping_n_s_per_m: f64,
    torque_nm_max: Vector6<f64>,
    estimator: VelocityEstimator,
    last_pose: Pose,
}

impl SpringDamper {
    /// A controller for `walls` with wall stiffness `stiffness_n_per_m` and damping `damping_n_s_per_m`.
    pub fn new(
        model: Dynamics,
        walls: Vec<Wall>,
        stiffness_n_per_m: f64,
        damping_n_s_per_m: f64,
        torque_nm_max: [f64; 6],
        estimator: VelocityEstimator,
    ) -> SpringDamper {
        let kinematics = model.kinematics().clone();
        let last_pose = kinematics.geometry().home;
        SpringDamper {
            kinematics,
            model,
            walls,
            stiffness_n_per_m,
            damping_n_s_per_m,
            torque_nm_max: Vector6::from_fn(|j, _| torque_nm_max[j]),
            estimator,
            last_pose,
        }
    }

    /// Starts from the present pose at rest.
    pub fn reset(&mut self, q: &Joints, pose: &Pose) {
        self.estimator.reset(q);
        self.last_pose = *pose;
    }

    /// One cycle from the encoder angles.
    pub fn step(&mut self, q_measured: &Joints) -> SpringDamperOutput {
        let (_, qd) = self.estimator.update(q_measured);
        let mut out = SpringDamperOutput {
            torques_nm: Vector6::zeros(),
            gravity_nm: Vector6::zeros(),
            force_n: Vector3::zeros(),
            contact: false,
            fault: true,
        };
        let Ok(fk) = self.kinematics.forward(q_measured, &self.last_pose) else {
            return out;
        };
        self.last_pose = fk.tcp;
        let Ok(gravity) = self.model.equilibrium_torques(&self.model.platform_pose(&fk.tcp)) else {
            return out;
        };
        let twist = fk.jacobian * qd;
        let v = Vector3::new(twist[0], twist[1], twist[2]);
        let mut force = Vector3::zeros();
        for wall in &self.walls {
            let p = wall.penetration_m(&fk.tcp.position_m);
            if p > 0.0 {
                let n = wall.normal().into_inner();
                force += n * (self.stiffness_n_per_m * p - self.damping_n_s_per_m * n.dot(&v));
                out.contact = true;
            }
        }
        let wrench = Vector6::new(force.x, force.y, force.z, 0.0, 0.0, 0.0);
        let raw = gravity + fk.jacobian.transpose() * wrench;
        if !raw.iter().all(|v| v.is_finite()) {
            return out;
        }
        out.torques_nm = Vector6::from_fn(|j, _| raw[j].clamp(-self.torque_nm_max[j], self.torque_nm_max[j]));
        out.gravity_nm = gravity;
        out.force_n = force;
        out.fault = false;
        out
    }
}
