//! [`HapticCycle`]: the daemon's cycle function — `tau_cycle::Cycle` (α–β velocity estimate → FK warm-started →
//! rendering by `tau-haptics` → gravity compensation → the `tau-law` LQR-I and its clamp) behind `tau-loop`'s
//! [`CycleFn`]. It translates, nothing more: the cycle's output into the telemetry's fields (FK status, TCP pose and
//! twist, reference, contact, penetration, force, conditioning) and its faults into the loop's causes
//! (`FkStatus::Failed` for FK; `cycle_fn_fault` [`FAULT_GRAVITY`] / [`FAULT_LAW`]); `rearm` into the bumpless
//! [`Cycle::reset`] at the present pose; the loop's soft-start scale into the law's limit scale.
//!
//! `tau-cycle` runs as one step, so its time is charged to the `control` phase; `fk`, `collide` and `ik` stay
//! empty (a split needs marks inside `tau-cycle`).
//!
//! [`HapticCycle::apply`] applies a [`CycleCommand`] (move / add / remove a wall, the stiffness scale: an IPC
//! command the daemon validated, or one a recording holds) at a cycle boundary, in place: the walls live in a
//! fixed array of `MAX_WALLS`, the renderer gets a new environment built on the stack; nothing allocates.
//! [`CycleCommand::recorded`] and [`CycleCommand::from_recorded`] are its form in a recording (`tau-record`).
//!
//! Not here: the cycle's numerics (`tau-cycle`), building it from the configuration (`rig.rs`), the IPC
//! command's wire form and validation (`tau-ipc`; the daemon maps it to a [`CycleCommand`]).

use tau_cycle::{Cycle, CycleFault, Stage};
use tau_device::{EncoderSample, JOINTS};
use tau_haptics::{ContactMode, MAX_WALLS, Wall};
use tau_kinematics::{Joints, Pose};
use tau_loop::{CycleFn, FkStatus, Lap, Phase, Telemetry};
use tau_record::{RecordedCommand, command_kind};

/// `cycle_fn_fault` code: gravity compensation failed at the measured pose.
pub const FAULT_GRAVITY: u8 = 1;
/// `cycle_fn_fault` code: the control law refused its inputs.
pub const FAULT_LAW: u8 = 2;

/// A command for the cycle function, applied at a cycle boundary (the loop's own commands — output on/off,
/// clear — never reach the cycle).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CycleCommand {
    /// Replace wall `index` (world frame).
    MoveWall {
        /// Which wall (0-based).
        index: usize,
        /// A point on the surface (m).
        point_m: [f64; 3],
        /// The outward normal.
        normal: [f64; 3],
    },
    /// Append a wall (world frame).
    AddWall {
        /// A point on the surface (m).
        point_m: [f64; 3],
        /// The outward normal.
        normal: [f64; 3],
    },
    /// Remove wall `index`; the walls after it move down by one.
    RemoveWall {
        /// Which wall (0-based).
        index: usize,
    },
    /// Scale the position stiffness of the controller (fraction of the designed gains).
    SetStiffnessScale(f64),
}

impl CycleCommand {
    /// The command as a recording holds it (plain numbers, a kind code of [`command_kind`]).
    pub fn recorded(&self) -> RecordedCommand {
        let index_of = |i: usize| u32::try_from(i).unwrap_or(u32::MAX);
        match *self {
            CycleCommand::MoveWall { index, point_m, normal } => {
                RecordedCommand { kind: command_kind::MOVE_WALL, index: index_of(index), point_m, normal, value: 0.0 }
            }
            CycleCommand::AddWall { point_m, normal } => {
                RecordedCommand { kind: command_kind::ADD_WALL, index: 0, point_m, normal, value: 0.0 }
            }
            CycleCommand::RemoveWall { index } => {
                RecordedCommand { kind: command_kind::REMOVE_WALL, index: index_of(index), ..Default::default() }
            }
            CycleCommand::SetStiffnessScale(s) => {
                RecordedCommand { kind: command_kind::SET_STIFFNESS, value: s, ..Default::default() }
            }
        }
    }

    /// The command a recording holds; `None` for a kind code no cycle command has.
    pub fn from_recorded(r: &RecordedCommand) -> Option<CycleCommand> {
        let (point_m, normal) = (r.point_m, r.normal);
        Some(match r.kind {
            command_kind::MOVE_WALL => CycleCommand::MoveWall { index: r.index as usize, point_m, normal },
            command_kind::ADD_WALL => CycleCommand::AddWall { point_m, normal },
            command_kind::REMOVE_WALL => CycleCommand::RemoveWall { index: r.index as usize },
            command_kind::SET_STIFFNESS => CycleCommand::SetStiffnessScale(r.value),
            _ => return None,
        })
    }
}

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

    /// At a cycle boundary: applies a wall or stiffness command in place. Returns whether it changed anything.
    /// No allocation, no lock.
    pub fn apply(&mut self, cmd: CycleCommand) -> bool {
        let before = (self.walls, self.n_walls);
        let walls_changed = match cmd {
            CycleCommand::MoveWall { index, point_m, normal } if index < self.n_walls => {
                match Wall::new(point_m.into(), normal.into()) {
                    Ok(w) => {
                        self.walls[index] = w;
                        true
                    }
                    Err(_) => false,
                }
            }
            CycleCommand::AddWall { point_m, normal } if self.n_walls < MAX_WALLS => {
                match Wall::new(point_m.into(), normal.into()) {
                    Ok(w) => {
                        self.walls[self.n_walls] = w;
                        self.n_walls += 1;
                        true
                    }
                    Err(_) => false,
                }
            }
            CycleCommand::RemoveWall { index } if index < self.n_walls => {
                self.walls.copy_within(index + 1..self.n_walls, index);
                self.n_walls -= 1;
                true
            }
            CycleCommand::SetStiffnessScale(s) => {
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
    fn run(&mut self, sample: &EncoderSample, rec: &mut Telemetry, lap: &mut Lap<'_>) -> [f64; JOINTS] {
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
                let twist = fk.jacobian * out.qd_rad_per_s;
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
