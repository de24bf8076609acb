//! [`DemoCycle`]: a stand-in cycle function, so the daemon, its tests and its benchmark run the real
//! computational shape of a haptic cycle until `tau-cycle` is wired in: real forward kinematics
//! (tau-kinematics' Newton FK, warm-started from the last pose), a collision test against one virtual plane,
//! real inverse kinematics of the reference, and a joint-space PD in place of the LQR. The reference circles
//! (5 mm, 0.5 Hz) around the pose captured at arming, and the plane cuts through the circle, so the loop
//! goes Free ⇄ Contact twice a cycle of the circle.
//!
//! Not here: the real wall model, contact logic and control law (`tau-cycle` = `tau-haptics` + `tau-law`): this
//! file is replaced when that is wired; nothing else depends on it.

use nalgebra::{Vector3, Vector6};
use tau_device::{EncoderSample, JOINTS};
use tau_kinematics::{Joints, Kinematics, Pose};
use tau_loop::{CycleFn, CycleRecord, FkStatus, Lap, Phase};

/// Circle radius of the reference (m).
const RADIUS_M: f64 = 0.005;
/// Circle frequency (Hz).
const FREQUENCY_HZ: f64 = 0.5;
/// The plane sits this far along +x from the centre of the circle (m).
const WALL_OFFSET_M: f64 = 0.003;
/// PD gains (N·m/rad, N·m·s/rad), for the loopback joints' 5·10⁻³ kg·m².
const KP_NM_PER_RAD: f64 = 20.0;
const KD_NM_S_PER_RAD: f64 = 0.5;

/// FK → collide → IK → PD, allocation-free.
pub struct DemoCycle {
    kin: Kinematics,
    period_s: f64,
    pose: Pose,
    center: Pose,
    q_ref: Joints,
    t_s: f64,
}

impl DemoCycle {
    /// For the device `kin` describes, at the loop period `period_s`.
    pub fn new(kin: Kinematics, period_s: f64) -> DemoCycle {
        let home = kin.geometry().home;
        let q_ref = kin.home_joints();
        DemoCycle { kin, period_s, pose: home, center: home, q_ref, t_s: 0.0 }
    }
}

impl CycleFn for DemoCycle {
    fn run(&mut self, sample: &EncoderSample, rec: &mut CycleRecord, lap: &mut Lap<'_>) -> [f64; JOINTS] {
        let q = Joints::from_column_slice(&sample.q_rad);
        let qd = Vector6::from_column_slice(&rec.qd_rad_per_s);

        // Forward kinematics, seeded with the last pose.
        let fk = self.kin.forward(&q, &self.pose);
        lap.mark(Phase::Fk);
        let sol = match fk {
            Ok(sol) => sol,
            Err(_) => {
                rec.fk_status = FkStatus::Failed;
                return [0.0; JOINTS];
            }
        };
        self.pose = sol.tcp;
        let twist = sol.jacobian * qd;
        rec.fk_status = FkStatus::Converged;
        rec.fk_iterations = sol.iterations;
        rec.fk_residual_m = sol.residual_m;
        rec.condition = sol.parallel_ratio.min(sol.serial_ratio);
        rec.tcp_position_m = sol.tcp.position_m.into();
        rec.tcp_rpy_rad = sol.tcp.rpy_rad().into();
        rec.tcp_velocity_m_per_s = [twist[0], twist[1], twist[2]];
        rec.tcp_angular_velocity_rad_per_s = [twist[3], twist[4], twist[5]];
        if rec.rearm {
            // Bumpless: the reference starts at the present pose.
            self.center = sol.tcp;
            self.q_ref = q;
            self.t_s = 0.0;
        } else {
            self.t_s += self.period_s;
        }

        // Collision of the reference with the plane x = centre + offset.
        let w = std::f64::consts::TAU * FREQUENCY_HZ * self.t_s;
        let mut p_ref = self.center.position_m + Vector3::new(RADIUS_M * w.sin(), RADIUS_M * (1.0 - w.cos()), 0.0);
        let wall_x_m = self.center.position_m.x + WALL_OFFSET_M;
        rec.contact = p_ref.x > wall_x_m;
        if rec.contact {
            p_ref.x = wall_x_m;
        }
        rec.penetration_m = (sol.tcp.position_m.x - wall_x_m).max(0.0);
        rec.reference_position_m = p_ref.into();
        rec.reference_rpy_rad = self.center.rpy_rad().into();
        lap.mark(Phase::Collide);

        // Inverse kinematics of the reference (closed form for G0); keep the last one if unreachable.
        if let Ok(q_ref) = self.kin.inverse(&Pose::new(p_ref, self.center.orientation), &self.q_ref) {
            self.q_ref = q_ref;
        }
        rec.q_reference_rad = self.q_ref.into();
        lap.mark(Phase::Ik);

        // Joint PD (the LQR goes here).
        let tau = (self.q_ref - q) * KP_NM_PER_RAD - qd * KD_NM_S_PER_RAD;
        lap.mark(Phase::Control);
        tau.into()
    }
}
