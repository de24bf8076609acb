//! [`HapticCycle`]: the daemon's cycle function — `tau_cycle::Cycle` (α–β velocity estimate → FK warm-started →
//! rendering by `tau-haptics` → gravity compensation → the `tau-law` LQR-I and its clamp) behind `tau-loop`'s
//! [`CycleFn`]. It translates, nothing more: the cycle's output into the record's fields (FK status, TCP pose and
//! twist, reference, contact, penetration, force, conditioning) and its faults into the loop's causes
//! (`FkStatus::Failed` for FK; `cycle_fn_fault` [`FAULT_GRAVITY`] / [`FAULT_LAW`]); `rearm` into the bumpless
//! [`Cycle::reset`] at the present pose; the loop's soft-start scale into the law's limit scale.
//!
//! `tau-cycle` runs as one step, so its time is charged to the `control` phase; `fk`, `collide` and `ik` stay
//! empty (a split needs marks inside `tau-cycle`).
//!
//! Not here: the cycle's numerics (`tau-cycle`), building it from the configuration (`sim.rs`).

use tau_cycle::{Cycle, CycleFault, Stage};
use tau_device::{EncoderSample, JOINTS};
use tau_haptics::Mode as ContactMode;
use tau_kinematics::{Joints, Pose};
use tau_loop::{CycleFn, CycleRecord, FkStatus, Lap, Phase};

/// `cycle_fn_fault` code: gravity compensation failed at the measured pose.
pub const FAULT_GRAVITY: u8 = 1;
/// `cycle_fn_fault` code: the control law refused its inputs.
pub const FAULT_LAW: u8 = 2;

/// The control cycle as the loop's cycle function.
pub struct HapticCycle {
    cycle: Cycle,
    pose: Pose,
}

impl HapticCycle {
    /// Wraps `cycle`, whose last known TCP pose is `pose` (the start pose).
    pub fn new(cycle: Cycle, pose: Pose) -> HapticCycle {
        HapticCycle { cycle, pose }
    }

    /// The wrapped cycle.
    pub fn cycle(&self) -> &Cycle {
        &self.cycle
    }
}

impl CycleFn for HapticCycle {
    fn run(&mut self, sample: &EncoderSample, rec: &mut CycleRecord, lap: &mut Lap<'_>) -> [f64; JOINTS] {
        let q = Joints::from_column_slice(&sample.q_rad);
        if rec.rearm {
            // Bumpless: integrator, reference, estimator and contact states start from the present pose.
            if let Ok(fk) = self.cycle.kinematics().forward(&q, &self.pose) {
                self.pose = fk.tcp;
            }
            self.cycle.reset(&q, &self.pose);
        }
        let out = self.cycle.step_marked(&q, rec.torque_scale, &mut |stage| {
            lap.mark(match stage {
                Stage::Kinematics => Phase::Fk,
                Stage::Rendering => Phase::Collide,
            })
        });
        lap.mark(Phase::Control);
        match out.fk {
            Some(fk) => {
                self.pose = fk.tcp;
                let twist = fk.jacobian * out.q_dot_rad_s;
                rec.fk_status = FkStatus::Converged;
                rec.fk_iterations = fk.iterations;
                rec.fk_residual_m = fk.residual_m;
                rec.condition = fk.parallel_ratio.min(fk.serial_ratio);
                rec.tcp_position_m = fk.tcp.position_m.into();
                rec.tcp_rpy_rad = fk.tcp.rpy_rad().into();
                rec.tcp_velocity_m_per_s = [twist[0], twist[1], twist[2]];
                rec.tcp_angular_velocity_rad_per_s = [twist[3], twist[4], twist[5]];
            }
            None => rec.fk_status = FkStatus::Failed,
        }
        rec.cycle_fn_fault = match out.fault {
            Some(CycleFault::Gravity) => FAULT_GRAVITY,
            Some(CycleFault::Law(_)) => FAULT_LAW,
            Some(CycleFault::Kinematics(_)) | None => 0,
        };
        if let Some(r) = out.render {
            rec.contact = r.mode == ContactMode::Contact;
            rec.penetration_m = out.penetration_m();
            rec.force_n = r.force_n.into();
            if let Some(reference) = r.reference {
                rec.reference_position_m = reference.tcp.position_m.into();
                rec.reference_rpy_rad = reference.tcp.rpy_rad().into();
                rec.q_reference_rad = reference.q_rad.into();
            }
        }
        out.torques_nm.into()
    }
}
