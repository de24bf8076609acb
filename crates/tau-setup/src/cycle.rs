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
//!
//! **Commands cannot make a step** (docs/rendering.md, "Commands at run time"). The walls commanded and the
//! walls rendered differ while a command takes effect: a wall that would put the tool inside it, or that holds
//! the tool, is rendered through the tool's present position (the tool's distance to it unchanged, its contact
//! kept or begun there) and then slews, along its normal, to the commanded plane; the stiffness scale, in
//! contact, ramps likewise. Each cycle's slew is bounded so that its direct effect on every joint torque (the
//! law's angle gain times the reference it moves: `L_q J⁻¹ n Δs`, `Δscale L_q e`) stays within
//! [`CommandRamp::DIRECT_SHARE`] of the soft-start rate × period ([`CommandRamp`]). A free wall the tool
//! clears takes effect at once; a free wall still short of its plane follows a withdrawing tool at
//! `2 × escape_distance_m`. A wall removed while it holds the tool leaves the commanded walls at once (the next
//! command's indices are as documented) but stays rendered, after the commanded ones, and retreats along its
//! normal at the same bounded speed until the tool is free of it; then it is dropped.
//! [`CycleCommand::recorded`] and [`CycleCommand::from_recorded`] are its form in a recording (`tau-record`).
//!
//! Not here: the cycle's numerics (`tau-cycle`), building it from the configuration (`rig.rs`), the IPC
//! command's wire form and validation (`tau-ipc`; the daemon maps it to a [`CycleCommand`]).

use nalgebra::{Matrix6, Vector3, Vector6};
use tau_cycle::{Cycle, CycleFault, Stage};
use tau_device::{EncoderSample, JOINTS};
use tau_haptics::{ContactMode, ContactState, MAX_PLANES, MAX_WALLS, Wall};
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

/// How fast a command may change the torque: the soft start's rate, from the configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CommandRamp {
    /// The soft-start rate per joint (N·m/s): `torque_nm_max / ramp_s`.
    pub rate_nm_per_s: [f64; JOINTS],
    /// The ramp (s): `[safety] soft_start_s`, or [`CommandRamp::DEFAULT_RAMP_S`] when that is 0.
    pub ramp_s: f64,
    /// The loop period (s).
    pub period_s: f64,
}

impl CommandRamp {
    /// The ramp when `soft_start_s = 0` (a simulated device that starts held): as if the soft start took 1 s,
    /// the shortest the shipped rig configurations use.
    pub const DEFAULT_RAMP_S: f64 = 1.0;
    /// The share of the rate a slew's direct effect may use per cycle; the rest is left to the closed loop's
    /// response to it (the plant moving, the integrator, the velocity feedback).
    pub const DIRECT_SHARE: f64 = 0.5;
    /// A wall never moves more than this per cycle (m), even where no torque depends on it.
    pub const STEP_M_MAX: f64 = 1e-3;

    /// From the torque limits (N·m), `[safety] soft_start_s` and the period (s).
    pub fn new(torque_nm_max: &[f64; JOINTS], soft_start_s: f64, period_s: f64) -> CommandRamp {
        let ramp_s = if soft_start_s > 0.0 { soft_start_s } else { CommandRamp::DEFAULT_RAMP_S };
        CommandRamp { rate_nm_per_s: torque_nm_max.map(|t| t / ramp_s), ramp_s, period_s }
    }

    /// The torque change per cycle a slew may cause directly, per joint (N·m), shared by `active` slews.
    pub fn budget_nm(&self, active: usize) -> [f64; JOINTS] {
        let share = CommandRamp::DIRECT_SHARE * self.period_s / active.max(1) as f64;
        self.rate_nm_per_s.map(|r| r * share)
    }
}

/// The control cycle as the loop's cycle function.
pub struct HapticCycle {
    cycle: Cycle,
    pose: Pose,
    /// The forward Jacobian at `pose` (from the last FK), for the slew's bound.
    jacobian: Option<Matrix6<f64>>,
    /// The last contact cycle's `q − q_ref` (rad); `None` in free space.
    angle_error_rad: Option<Vector6<f64>>,
    /// The walls as commanded.
    commanded: [Wall; MAX_WALLS],
    /// Per wall, how far the rendered plane lies behind the commanded one along its normal (m; negative: in
    /// front of it). Zero: rendered as commanded.
    behind_m: [f64; MAX_WALLS],
    /// The walls rendered now: `n_walls` as commanded (the same indices), then `n_retreating` removed while
    /// they held the tool, retreating until it is free of them.
    walls: [Wall; MAX_WALLS],
    n_walls: usize,
    n_retreating: usize,
    /// The stiffness scale commanded (the law's ramps to it).
    stiffness_target: f64,
    ramp: CommandRamp,
    applied: u64,
    refused: u64,
}

impl HapticCycle {
    /// Wraps `cycle`, whose last known TCP pose is `pose` (the start pose); commands ramp as
    /// [`CommandRamp::DEFAULT_RAMP_S`] at the law's limits and period until [`HapticCycle::with_ramp`].
    pub fn new(cycle: Cycle, pose: Pose) -> HapticCycle {
        let current = cycle.renderer().environment().virtual_walls();
        let filler = cycle.renderer().environment().planes()[0]; // only a placeholder
        let mut walls = [filler; MAX_WALLS];
        walls[..current.len()].copy_from_slice(current);
        let law = cycle.law();
        let ramp = CommandRamp::new(&law.torque_nm_max().into(), 0.0, law.period_s());
        HapticCycle {
            n_walls: current.len(),
            n_retreating: 0,
            stiffness_target: law.stiffness_scale(),
            cycle,
            pose,
            jacobian: None,
            angle_error_rad: None,
            commanded: walls,
            behind_m: [0.0; MAX_WALLS],
            walls,
            ramp,
            applied: 0,
            refused: 0,
        }
    }

    /// The same cycle with commands ramping at `ramp`.
    #[must_use]
    pub fn with_ramp(mut self, ramp: CommandRamp) -> HapticCycle {
        self.ramp = ramp;
        self
    }

    /// How fast commands may change the torque.
    pub fn ramp(&self) -> &CommandRamp {
        &self.ramp
    }

    /// The virtual walls as commanded (world frame): what the next command's index refers to.
    pub fn walls(&self) -> &[Wall] {
        &self.commanded[..self.n_walls]
    }

    /// The virtual walls rendered now (world frame): the commanded ones (a wall still slewing to its plane where
    /// it is), then those removed while they held the tool and still retreating from it.
    pub fn rendered_walls(&self) -> &[Wall] {
        &self.walls[..self.n_rendered()]
    }

    /// Walls rendered: the commanded ones and the retreating ones.
    fn n_rendered(&self) -> usize {
        self.n_walls + self.n_retreating
    }

    /// Whether a wall or the stiffness scale is still on its way to the commanded value, or a removed wall still
    /// retreating from the tool.
    pub fn slewing(&self) -> bool {
        self.behind_m[..self.n_walls].iter().any(|d| *d != 0.0)
            || self.n_retreating > 0
            || self.stiffness_target != self.cycle.law().stiffness_scale()
    }

    /// Commands applied, and commands the cycle refused at the boundary (a wall set without free space, an
    /// index or scale that no longer fits; the server validated them against its own view).
    pub fn command_counts(&self) -> (u64, u64) {
        (self.applied, self.refused)
    }

    /// At a cycle boundary: applies a wall or stiffness command in place. Returns whether it was accepted (a
    /// wall or scale may then still be slewing to it). No allocation, no lock.
    pub fn apply(&mut self, cmd: CycleCommand) -> bool {
        let ok = match cmd {
            // A moved wall keeps its surface friction; an added one is frictionless (commands carry no friction).
            CycleCommand::MoveWall { index, point_m, normal } if index < self.n_walls => {
                let friction = self.commanded[index].friction();
                Wall::new(point_m.into(), normal.into())
                    .is_ok_and(|w| self.place(index, w.with_friction(friction), false))
            }
            // A retreating wall keeps its slot until the tool is free of it: an addition needs a free slot beside it.
            CycleCommand::AddWall { point_m, normal } if self.n_rendered() < MAX_WALLS => {
                Wall::new(point_m.into(), normal.into()).is_ok_and(|w| self.place(self.n_walls, w, true))
            }
            CycleCommand::RemoveWall { index } if index < self.n_walls => self.remove(index),
            CycleCommand::SetStiffnessScale(s) if s.is_finite() && s > 0.0 && s <= 1.0 => {
                self.stiffness_target = s;
                if !self.cycle.law().in_contact() {
                    // No feedback acts in free space: the scale takes effect at once.
                    let _ = self.cycle.law_mut().set_stiffness_scale(s);
                }
                true
            }
            _ => false,
        };
        if ok {
            self.applied += 1;
        } else {
            self.refused += 1;
        }
        ok
    }

    /// Wall `index` commanded to `wall` (`added`: appended at `index == n_walls`), rendered from the tool's
    /// present position: a wall holding the tool keeps the tool's distance to it, a free wall the tool would be
    /// inside goes through the tool and holds it there; any other takes effect at once.
    fn place(&mut self, index: usize, wall: Wall, added: bool) -> bool {
        let x = self.pose.position_m;
        let d_new = wall.signed_distance_m(&x);
        let mut states = self.states();
        let holding = !added && states[index].is_contact();
        let follow_m = self.follow_m();
        let behind_m = if holding {
            self.walls[index].signed_distance_m(&x) - d_new
        } else if d_new < 0.0 {
            // The tool would be inside: out of its reach first (beyond the escape distance, so it starts free).
            (follow_m - d_new).max(0.0)
        } else {
            0.0
        };
        let before = self.snapshot();
        if added {
            // The retreating walls and the boundary planes after the commanded walls move up by one; the new
            // wall starts free.
            states.copy_within(index..MAX_PLANES - 1, index + 1);
            states[index] = ContactState::Free;
            let rendered = self.n_rendered();
            self.walls.copy_within(index..rendered, index + 1);
            self.n_walls += 1;
        }
        self.commanded[index] = wall;
        self.behind_m[index] = behind_m;
        self.walls[index] = shifted(&wall, behind_m);
        if !self.render(&states) {
            self.restore(before);
            return false;
        }
        true
    }

    /// The walls' state, to restore when the renderer refuses a change.
    fn snapshot(&self) -> Walls {
        (self.commanded, self.behind_m, self.walls, self.n_walls, self.n_retreating)
    }

    fn restore(&mut self, w: Walls) {
        (self.commanded, self.behind_m, self.walls, self.n_walls, self.n_retreating) = w;
    }

    /// How far a wall with outward `normal` may move this cycle (m) when `active` slews share the rate: the
    /// largest step whose direct torque change `L_q J⁻¹ (n, 0) Δs` (the law's angle gain at the present
    /// stiffness scale, the forward Jacobian at the last pose) stays within every joint's budget, at most
    /// [`CommandRamp::STEP_M_MAX`]; 0 before the first pose or at a singular Jacobian.
    pub fn wall_step_m(&self, normal: &Vector3<f64>, active: usize) -> f64 {
        let Some(jacobian) = self.jacobian else { return 0.0 };
        let budget = self.ramp.budget_nm(active);
        let gain = self.cycle.law().angle_gain_nm_per_rad();
        jacobian
            .lu()
            .solve(&Vector6::new(normal.x, normal.y, normal.z, 0.0, 0.0, 0.0))
            .map_or(0.0, |dq_per_m| allowed(&budget, &(gain * dq_per_m)))
            .min(CommandRamp::STEP_M_MAX)
    }

    /// How far a free wall still short of its plane stays from the tool (m): twice the contact's escape
    /// distance, so that it is surely free there.
    fn follow_m(&self) -> f64 {
        2.0 * self.cycle.renderer().config().escape_distance_m
    }

    /// Removes wall `index` from the commanded walls (the later ones move down by one); the others keep their
    /// contact states. A free wall goes at once; a wall holding the tool moves, rendered and in contact, behind
    /// the commanded walls and retreats from there ([`HapticCycle::slew`]).
    fn remove(&mut self, index: usize) -> bool {
        let mut states = self.states();
        let holding = states[index].is_contact();
        let before = self.snapshot();
        let rendered = self.n_rendered();
        self.commanded.copy_within(index + 1..self.n_walls, index);
        self.behind_m.copy_within(index + 1..self.n_walls, index);
        self.behind_m[self.n_walls - 1] = 0.0;
        if holding {
            // Last among the rendered walls, its contact state with it: the plane count stays.
            self.walls[index..rendered].rotate_left(1);
            states[index..rendered].rotate_left(1);
            self.n_retreating += 1;
        } else {
            self.walls.copy_within(index + 1..rendered, index);
            states.copy_within(index + 1.., index);
        }
        self.n_walls -= 1;
        if !self.render(&states) {
            self.restore(before);
            return false;
        }
        true
    }

    /// The renderer's contact states, one per plane, padded free.
    fn states(&self) -> [ContactState; MAX_PLANES] {
        let mut states = [ContactState::Free; MAX_PLANES];
        let now = self.cycle.renderer().states();
        states[..now.len()].copy_from_slice(now);
        states
    }

    /// Gives the renderer the walls rendered now, keeping `states`; false if they leave no free space.
    fn render(&mut self, states: &[ContactState; MAX_PLANES]) -> bool {
        match self.cycle.renderer().environment().with_walls(&self.walls[..self.n_rendered()]) {
            Ok(env) => {
                self.cycle.renderer_mut().set_environment_keeping(env, states);
                true
            }
            Err(_) => false,
        }
    }

    /// One cycle of every slew (walls to their planes, removed walls away from the tool, the scale to its
    /// target), each bounded by its share of the soft-start rate. Bounded: one 6 × 6 solve per slewing wall.
    fn slew(&mut self) {
        let walls = self.behind_m[..self.n_walls].iter().filter(|d| **d != 0.0).count() + self.n_retreating;
        let law = self.cycle.law();
        let stiffness = self.stiffness_target != law.stiffness_scale();
        if walls == 0 && !stiffness {
            return;
        }
        let budget = self.ramp.budget_nm(walls + usize::from(stiffness));
        if stiffness {
            let now = law.stiffness_scale();
            let step = match self.angle_error_rad.filter(|_| law.in_contact()) {
                Some(e) => {
                    let per_scale = law.designed_angle_gain_nm_per_rad() * e;
                    allowed(&budget, &per_scale).min(self.ramp.period_s / self.ramp.ramp_s)
                }
                None => f64::INFINITY, // free space: no feedback acts on it
            };
            let rest = self.stiffness_target - now;
            let next = if rest.abs() <= step { self.stiffness_target } else { now + step.copysign(rest) };
            let _ = self.cycle.law_mut().set_stiffness_scale(next);
        }
        if walls == 0 {
            return;
        }
        let active = walls + usize::from(stiffness);
        let follow_m = self.follow_m();
        let x = self.pose.position_m;
        let mut states = self.states();
        let mut hold = [false; MAX_WALLS];
        for i in 0..self.n_walls {
            let behind = self.behind_m[i];
            if behind == 0.0 {
                continue;
            }
            let step = self.wall_step_m(&self.commanded[i].normal().into_inner(), active);
            let d_new = self.commanded[i].signed_distance_m(&x);
            let next = if states[i].is_contact() {
                // Holding the tool: push it out (or let it in) at the bounded step.
                behind - behind.clamp(-step, step)
            } else if behind < 0.0 {
                0.0 // a free wall moving away from the tool: at once
            } else {
                // Free: approach by the step, or follow a withdrawing tool at `follow_m`; on reaching the tool,
                // hold it where it is.
                let next = (behind - step).min(follow_m - d_new).max(0.0);
                if d_new + next <= 0.0 {
                    hold[i] = true;
                    -d_new
                } else {
                    next
                }
            };
            self.behind_m[i] = next;
            self.walls[i] = shifted(&self.commanded[i], next);
        }
        self.retreat(&mut states, active);
        if self.render(&states) {
            for (i, _) in hold.iter().enumerate().filter(|(_, h)| **h) {
                self.cycle.renderer_mut().hold(i);
            }
        }
    }

    /// One cycle of the removed walls' retreat: each one still holding the tool moves into itself along its
    /// normal by the bounded step (`active` slews sharing the rate); each one the tool is free of is dropped (the
    /// later ones and the boundary planes move down in `states`). Bounded: at most `MAX_WALLS` walls.
    fn retreat(&mut self, states: &mut [ContactState; MAX_PLANES], active: usize) {
        let (first, end) = (self.n_walls, self.n_rendered());
        let mut kept = first;
        for i in first..end {
            // `i` walls in, `kept` of them are kept: wall `i` and its state sit at `kept` after the drops before it.
            if !states[kept].is_contact() {
                states.copy_within(kept + 1.., kept);
                continue;
            }
            let wall = self.walls[i];
            let step = self.wall_step_m(&wall.normal().into_inner(), active);
            self.walls[kept] = shifted(&wall, step);
            kept += 1;
        }
        self.n_retreating = kept - first;
    }

    /// The wrapped cycle.
    pub fn cycle(&self) -> &Cycle {
        &self.cycle
    }
}

/// The walls' state: commanded, how far behind, rendered, counts of commanded and retreating walls.
type Walls = ([Wall; MAX_WALLS], [f64; MAX_WALLS], [Wall; MAX_WALLS], usize, usize);

/// `wall` moved `behind_m` along its normal into itself.
fn shifted(wall: &Wall, behind_m: f64) -> Wall {
    let normal = wall.normal().into_inner();
    let point: Vector3<f64> = wall.point_m() - normal * behind_m;
    Wall::new(point, normal).map_or(*wall, |w| w.with_friction(wall.friction()))
}

/// The largest step whose direct torque change `step × per_unit` stays within `budget` on every joint.
fn allowed(budget: &[f64; JOINTS], per_unit: &Vector6<f64>) -> f64 {
    (0..JOINTS)
        .filter(|&j| per_unit[j].abs() > 0.0)
        .map(|j| budget[j] / per_unit[j].abs())
        .fold(f64::INFINITY, f64::min)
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
        self.slew();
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
                self.jacobian = Some(fk.jacobian);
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
        self.angle_error_rad = out.render.and_then(|r| r.reference).map(|r| out.q_law_rad - r.q_rad);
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
