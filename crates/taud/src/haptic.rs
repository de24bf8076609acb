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
//! [`HapticCycle::apply`] applies a validated IPC command (move / add / remove a wall, the stiffness scale) at a
//! cycle boundary, in place: the walls live in a fixed array of `MAX_WALLS`, the renderer gets a new
//! environment built on the stack; nothing allocates.
//!
//! Not here: the cycle's numerics (`tau-cycle`), building it from the configuration (`sim.rs`).

use tau_cycle::{Cycle, CycleFault, Stage};
use tau_device::{EncoderSample, JOINTS};
use tau_haptics::{MAX_WALLS, Mode as ContactMode, Wall};
use tau_ipc::Command;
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
    walls: [Wall; MAX_WALLS],
    n_walls: usize,
    applied: u64,
    refused: u64,
}

impl HapticCycle {
    /// Wraps `cycle`, whose last known TCP pose is `pose` (the start pose).
    pub fn new(cycle: Cycle, pose: Pose) -> HapticCycle {
        let current = cycle.renderer().environment().virtual_walls();
        let filler = cycle.renderer().environment().planes()[0]; // only a placeholder
        let mut walls = [filler; MAX_WALLS];
        walls[..current.len()].copy_from_slice(current);
        HapticCycle { n_walls: current.len(), cycle, pose, walls, applied: 0, refused: 0 }
    }

    /// The virtual walls rendered now (world frame).
    pub fn walls(&self) -> &[Wall] {
        &self.walls[..self.n_walls]
    }

    /// Commands applied, and commands the cycle refused at the boundary (a wall set without free space, an
    /// index or scale that no longer fits; the server validated them against its own view).
    pub fn command_counts(&self) -> (u64, u64) {
        (self.applied, self.refused)
    }

    /// At a cycle boundary: applies a wall or stiffness command in place (the loop's own commands — output
    /// on/off, clear — never reach here). Returns whether it changed anything. No allocation, no lock.
    pub fn apply(&mut self, cmd: Command) -> bool {
        let before = (self.walls, self.n_walls);
        let walls_changed = match cmd {
            Command::MoveWall { index, wall } if index < self.n_walls => {
                match Wall::new(wall.point_m.into(), wall.normal.into()) {
                    Ok(w) => {
                        self.walls[index] = w;
                        true
                    }
                    Err(_) => false,
                }
            }
            Command::AddWall(wall) if self.n_walls < MAX_WALLS => {
                match Wall::new(wall.point_m.into(), wall.normal.into()) {
                    Ok(w) => {
                        self.walls[self.n_walls] = w;
                        self.n_walls += 1;
                        true
                    }
                    Err(_) => false,
                }
            }
            Command::RemoveWall { index } if index < self.n_walls => {
                self.walls.copy_within(index + 1..self.n_walls, index);
                self.n_walls -= 1;
                true
            }
            Command::SetStiffnessScale(s) => {
                let ok = self.cycle.law_mut().set_stiffness_scale(s).is_ok();
                self.count(ok);
                return ok;
            }
            _ => false,
        };
        if !walls_changed {
            self.count(false);
            return false;
        }
        match self.cycle.renderer().environment().with_walls(&self.walls[..self.n_walls]) {
            Ok(env) => {
                self.cycle.renderer_mut().set_environment(env);
                self.count(true);
                true
            }
            Err(_) => {
                (self.walls, self.n_walls) = before;
                self.count(false);
                false
            }
        }
    }

    fn count(&mut self, ok: bool) {
        if ok {
            self.applied += 1;
        } else {
            self.refused += 1;
        }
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
