//! The co-simulation loop: the daemon's own control cycle (`tau-cycle`) sampled once per control period against
//! the nonlinear plant (`tau-sim`) integrated with the torques held (ZOH), with quantizing
//! encoders, the α–β velocity estimate, one period of transport delay and saturating drives, each switchable.
//! Every cycle is recorded as a [`Sample`]; penetration and force are measured on the TRUE plant (what the user
//! feels), while the controller sees only the encoders.
//!
//! Deterministic: no clock reaches the numbers (the wall-clock time is reported beside them, never in them).
//!
//! Not here: the scenario schema (`tau_setup::scenario`), the metrics (`metrics.rs`), files (`output.rs`).

use std::time::Instant;

use nalgebra::{Vector3, Vector6};
use tau_cycle::{Cycle, Tuning, VelocityEstimator};
use tau_dynamics::{State, Statics};
use tau_haptics::{ContactMode, Wall};
use tau_kinematics::{Joints, Kinematics, Pose};
use tau_law::JointReference;
use tau_sim::{Hand, Plant, PlantSettings, Realism};

use tau_setup::scenario::{Controller, Scenario};
use tau_setup::{Setup, SetupError};

use crate::spring_damper::SpringDamper;

/// Why a run could not start (a run that diverges is not an error: it is recorded and reported).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The configuration, the gain file, the model or a redesign failed.
    #[error(transparent)]
    Setup(#[from] SetupError),
    /// The scenario's walls, thresholds, start pose or servo step are unusable.
    #[error("scenario {scenario}: {problem}")]
    Scenario {
        /// Scenario name.
        scenario: String,
        /// What is wrong.
        problem: ScenarioProblem,
    },
}

/// What makes a validated scenario unusable on a configuration (its own file is fine, the combination is not).
#[derive(Debug, thiserror::Error)]
pub enum ScenarioProblem {
    /// A wall cannot be built at the operating point.
    #[error("wall: {0}")]
    Wall(tau_haptics::WallError),
    /// The start pose has no joint angles.
    #[error("start pose: {0}")]
    StartPose(tau_dynamics::DynamicsError),
    /// `controller = "spring-damper"` without `[spring_damper]`.
    #[error("spring_damper missing")]
    SpringDamperMissing,
    /// The control cycle refused its parts (thresholds, walls, gains).
    #[error("{0}")]
    Cycle(tau_cycle::BuildError),
    /// The servo step's target is not reachable.
    #[error("servo: {0}")]
    Servo(tau_kinematics::IkError),
    /// The servo prefilter's bandwidth does not suit the period.
    #[error("servo.prefilter_hz: {0}")]
    Prefilter(tau_law::PrefilterError),
}

/// One recorded control cycle. Angles and positions are the TRUE plant's at the start of the cycle; torques are
/// those applied to the plant during the cycle (after delay and saturation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Time (s).
    pub t_s: f64,
    /// True joint angles (rad).
    pub q_rad: [f64; 6],
    /// True TCP position (m).
    pub tcp_m: [f64; 3],
    /// True TCP orientation, roll–pitch–yaw (rad).
    pub rpy_rad: [f64; 3],
    /// The controller's joint reference (rad), when it has one.
    pub reference_q_rad: Option<[f64; 6]>,
    /// The reference TCP position (m), when there is one.
    pub reference_tcp_m: Option<[f64; 3]>,
    /// The torques the controller commanded this cycle (N·m).
    pub command_nm: [f64; 6],
    /// Gravity compensation in the command (N·m).
    pub gravity_nm: [f64; 6],
    /// Torques acting on the plant during this cycle (N·m).
    pub applied_nm: [f64; 6],
    /// The controller's contact state.
    pub contact: bool,
    /// True penetration (m, positive inside) into the deepest virtual wall; `None` without walls.
    pub penetration_m: Option<f64>,
    /// The hand's force on the TCP (N, world frame): what the user pushes with and feels back.
    pub force_n: [f64; 3],
    /// The hand's force into the deepest wall (N, along −normal); `None` without walls.
    pub force_normal_n: Option<f64>,
    /// The device's force on the tool (N, world frame): the torques acting on the plant beyond the true gravity
    /// torques, mapped to the TCP (`J⁻ᵀ (τ − g(q))`, force part). What pushes the hand, sideways or back.
    pub device_force_n: [f64; 3],
    /// The controller refused the cycle (FK, gravity or law fault).
    pub fault: bool,
}

/// A finished run.
#[derive(Clone, Debug)]
pub struct Run {
    /// Every cycle.
    pub samples: Vec<Sample>,
    /// Control period (s).
    pub period_s: f64,
    /// The plant left its reachable set (or became non-finite) at this time (s): the run diverged.
    pub diverged_at_s: Option<f64>,
    /// Wall-clock time of the loop (s).
    pub wall_clock_s: f64,
    /// The walls (world frame).
    pub walls: Vec<Wall>,
    /// The first controller fault or rendering error, with its time (s), for the report.
    pub first_fault: Option<(f64, String)>,
    /// One encoder count at the tool (m): the largest displacement along the contact normal (the deepest wall's,
    /// at the analysis event) that a single count of one joint makes there, `max_j |n · J_v e_j| · 2π / counts`.
    /// The sensing resolution the wall metrics judge ripple and static penetration against; `None` without
    /// walls or when the run diverged before the event.
    pub tool_count_m: Option<f64>,
    /// What the device can do along the contact normal at the event's pose (the physical limits the wall
    /// metrics compare the rendered stiffness with); `None` without walls or before the event.
    pub contact_limits: Option<ContactLimits>,
}

/// The physical limits along a wall's normal at one pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactLimits {
    /// The largest force the drives can hold along the outward normal with gravity compensated, each joint within
    /// its torque limit (N): `max s` with `|g + s Jᵀ (n, 0)| ≤ τ_max`. Infinite if no joint takes part.
    pub force_capacity_n: f64,
    /// The tool's effective mass along the normal (kg): `1 / (nᵀ (J M_q⁻¹ Jᵀ)_vv n)`, what a force there
    /// accelerates before the controller can answer.
    pub effective_mass_kg: f64,
}

/// The Table 2 servo case: the cycle and its stepping reference.
struct Servo {
    cycle: Cycle,
    before: JointReference,
    after: JointReference,
    at_s: f64,
    after_tcp_m: [f64; 3],
    /// Shapes the step when the scenario asks for it.
    prefilter: Option<tau_law::Prefilter>,
}

enum Brain {
    Position(Box<Cycle>),
    Servo(Box<Servo>),
    SpringDamper(Box<SpringDamper>),
}

fn arr3(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

fn arr6(v: &Vector6<f64>) -> [f64; 6] {
    std::array::from_fn(|i| v[i])
}

/// Runs a scenario with the given gains (the sweep passes redesigned ones; `None`: as the scenario asks).
///
/// # Errors
/// [`RunError`] when the scenario cannot be set up; a diverging run is returned with `diverged_at_s` set.
pub fn run(setup: &Setup, scenario: &Scenario, gains: Option<&Tuning>) -> Result<Run, RunError> {
    let bad = |problem: ScenarioProblem| RunError::Scenario { scenario: scenario.name.clone(), problem };
    let period_s = scenario.period_s(setup.gains.law.period_s);
    let gains = match gains {
        Some(g) => g.clone(),
        None => setup.gains_for(period_s, &scenario.simulation.weight_overrides())?,
    };
    let sim = &scenario.simulation;
    let origin = setup.origin();
    let origin_m = arr3(&origin.position_m);
    let kin = setup.model.kinematics().clone();
    let start_tcp = scenario.start_tcp(&origin);
    let start = State::at_rest(setup.model.platform_pose(&start_tcp));
    let walls = scenario
        .wall
        .iter()
        .map(|w| w.to_world(&origin.position_m))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| bad(ScenarioProblem::Wall(e)))?;
    let hand: Hand = scenario.hand.to_world(&origin_m);
    let settings = PlantSettings {
        period_s,
        substeps: tau_sim::substeps_for(period_s, sim.substeps, &hand),
        counts_per_rev: [sim.counts_per_rev; 6],
        torque_nm_max: setup.config.torque_nm_max,
        realism: Realism {
            quantization: sim.quantization,
            transport_delay: sim.transport_delay,
            torque_saturation: sim.torque_saturation,
        },
    };
    let mut plant = Plant::new(setup.model.clone(), settings, start, hand.clone());
    let q0 = plant.encoders().map_err(|e| bad(ScenarioProblem::StartPose(e)))?;
    let estimator = VelocityEstimator::new(sim.velocity_filter_hz, period_s);
    let contact = scenario.contact;
    let mut brain = match scenario.controller {
        Controller::SpringDamper => {
            let sd = scenario.spring_damper.ok_or_else(|| bad(ScenarioProblem::SpringDamperMissing))?;
            let mut c = SpringDamper::new(
                setup.model.clone(),
                walls.clone(),
                sd.stiffness_n_per_m,
                sd.damping_n_s_per_m,
                setup.config.torque_nm_max,
                estimator,
            );
            c.reset(&q0, &start_tcp);
            Brain::SpringDamper(Box::new(c))
        }
        Controller::Position => {
            let cycle =
                Cycle::build(setup.model.clone(), &walls, contact, &gains, sim.estimator_kind(), &q0, &start_tcp)
                    .map_err(|e| bad(ScenarioProblem::Cycle(e)))?;
            match scenario.servo {
                None => Brain::Position(Box::new(cycle)),
                Some(s) => {
                    let ik =
                        |tcp: &Pose| kin.inverse(tcp, &kin.home_joints()).map_err(|e| bad(ScenarioProblem::Servo(e)));
                    let target = Pose::new(start_tcp.position_m + Vector3::from(s.step_m), start_tcp.orientation);
                    let before = JointReference { q_rad: ik(&start_tcp)?, qd_rad_per_s: Vector6::zeros() };
                    let after = JointReference { q_rad: ik(&target)?, qd_rad_per_s: Vector6::zeros() };
                    let after_tcp_m = arr3(&target.position_m);
                    let prefilter = s
                        .prefilter_hz
                        .map(|hz| tau_law::Prefilter::new(std::f64::consts::TAU * hz, period_s))
                        .transpose()
                        .map_err(|e| bad(ScenarioProblem::Prefilter(e)))?
                        .map(|mut f| {
                            f.reset(&before.q_rad);
                            f
                        });
                    Brain::Servo(Box::new(Servo { cycle, before, after, at_s: s.at_s, after_tcp_m, prefilter }))
                }
            }
        }
    };
    let cycles = (scenario.duration_s / period_s).round() as usize;
    let mut samples = Vec::with_capacity(cycles);
    let mut diverged_at_s = None;
    let mut first_fault: Option<(f64, String)> = None;
    let started = Instant::now();
    for k in 0..cycles {
        let t_s = k as f64 * period_s;
        // The true pose's static terms: its joint angles, and (after the cycle) the device's force.
        let Ok(statics) = plant.model().statics(&plant.state().platform) else {
            diverged_at_s = Some(t_s);
            break;
        };
        let q_true = statics.joints_rad;
        let q_enc: Joints = plant.encoders_of(&q_true);
        let tcp = plant.tcp();
        let force = hand.force(t_s, &tcp.position_m, &plant.tcp_velocity_m_per_s());
        let mut sample = Sample {
            t_s,
            q_rad: arr6(&q_true),
            tcp_m: arr3(&tcp.position_m),
            rpy_rad: arr3(&tcp.rpy_rad()),
            reference_q_rad: None,
            reference_tcp_m: None,
            command_nm: [0.0; 6],
            gravity_nm: [0.0; 6],
            applied_nm: [0.0; 6],
            contact: false,
            penetration_m: None,
            force_n: arr3(&force),
            force_normal_n: None,
            device_force_n: [0.0; 3],
            fault: false,
        };
        if let Some((i, p)) = walls.iter().map(|w| w.penetration_m(&tcp.position_m)).enumerate().fold(
            None,
            |best: Option<(usize, f64)>, (i, p)| match best {
                Some((_, b)) if b >= p => best,
                _ => Some((i, p)),
            },
        ) {
            sample.penetration_m = Some(p);
            sample.force_normal_n = Some(-walls[i].normal().dot(&force));
        }
        let command = match &mut brain {
            Brain::Position(cycle) => {
                let out = cycle.step(&q_enc, 1.0);
                sample.contact = out.mode() == ContactMode::Contact;
                if let Some(r) = out.render.and_then(|r| r.reference) {
                    sample.reference_q_rad = Some(arr6(&r.q_rad));
                    sample.reference_tcp_m = Some(arr3(&r.tcp.position_m));
                }
                sample.gravity_nm = arr6(&out.gravity_nm);
                sample.fault = out.fault.is_some();
                if first_fault.is_none() {
                    let render_error = out.render.and_then(|r| r.error).map(|e| e.to_string());
                    first_fault = out.fault.map(|f| f.to_string()).or(render_error).map(|m| (t_s, m));
                }
                out.torques_nm
            }
            Brain::Servo(servo) => {
                let stepped = t_s >= servo.at_s;
                let target = if stepped { servo.after } else { servo.before };
                let r = servo.prefilter.as_mut().map_or(target, |f| f.step(&target.q_rad));
                let out = servo.cycle.step_servo(&q_enc, &r, 1.0);
                sample.reference_q_rad = Some(arr6(&r.q_rad));
                sample.reference_tcp_m = Some(if stepped { servo.after_tcp_m } else { arr3(&start_tcp.position_m) });
                sample.gravity_nm = arr6(&out.gravity_nm);
                sample.fault = out.fault.is_some();
                if first_fault.is_none() {
                    first_fault = out.fault.map(|f| (t_s, f.to_string()));
                }
                out.torques_nm
            }
            Brain::SpringDamper(c) => {
                let out = c.step(&q_enc);
                sample.contact = out.contact;
                sample.gravity_nm = arr6(&out.gravity_nm);
                sample.fault = out.fault;
                if out.fault && first_fault.is_none() {
                    first_fault = Some((t_s, "forward kinematics or gravity compensation failed".into()));
                }
                out.torques_nm
            }
        };
        sample.command_nm = arr6(&command);
        let advanced = plant.advance(&command);
        sample.applied_nm = arr6(&plant.applied_nm());
        sample.device_force_n = device_force(&statics, &plant.applied_nm());
        samples.push(sample);
        if advanced.is_err() {
            diverged_at_s = Some(t_s + period_s);
            break;
        }
    }
    let wall_clock_s = started.elapsed().as_secs_f64();
    let event_s = scenario.analysis.event_s;
    let tool_count_m = tool_count(&kin, &walls, &samples, event_s, sim.counts_per_rev);
    let contact_limits = contact_limits(setup, &walls, &samples, event_s);
    Ok(Run { samples, period_s, diverged_at_s, wall_clock_s, walls, first_fault, tool_count_m, contact_limits })
}

/// The force the applied torques put on the TCP beyond holding gravity, at the true pose of the sample (the
/// cycle's start, whose static terms are `statics`): the force part of `J⁻ᵀ (τ − g(q))`.
fn device_force(statics: &Statics, applied_nm: &Vector6<f64>) -> [f64; 3] {
    // The platform wrench of the joint torques is J⁻ᵀ τ (power τᵀ q̇ = (J⁻ᵀ τ)ᵀ ν), and that of the gravity torques
    // is G, so the net wrench is J⁻ᵀ τ − G: the static terms only, no solve. Its
    // force part is the force at the TCP (a wrench's force does not depend on the point it is taken about).
    let w = statics.inverse_jacobian.tr_mul(applied_nm) - statics.gravity;
    [w[0], w[1], w[2]]
}

/// The sample at the event, its TCP pose, and the deepest wall's outward normal there.
fn at_event<'a>(walls: &[Wall], samples: &'a [Sample], event_s: f64) -> Option<(&'a Sample, Pose, Vector3<f64>)> {
    let at = samples.iter().find(|s| s.t_s >= event_s)?;
    let position_m = Vector3::from(at.tcp_m);
    let wall = walls.iter().max_by(|a, b| a.penetration_m(&position_m).total_cmp(&b.penetration_m(&position_m)))?;
    let [roll, pitch, yaw] = at.rpy_rad;
    let tcp = Pose::new(position_m, nalgebra::UnitQuaternion::from_euler_angles(roll, pitch, yaw));
    Some((at, tcp, wall.normal().into_inner()))
}

/// See [`Run::contact_limits`].
fn contact_limits(setup: &Setup, walls: &[Wall], samples: &[Sample], event_s: f64) -> Option<ContactLimits> {
    let (at, tcp, n) = at_event(walls, samples, event_s)?;
    let model = &setup.model;
    let q = Joints::from(at.q_rad);
    let j = model.kinematics().forward_jacobian(&tcp, &q)?;
    let platform = model.platform_pose(&tcp);
    let gravity_nm = model.gravity_torques(&platform).ok()?;
    let per_newton = j.transpose() * Vector6::new(n.x, n.y, n.z, 0.0, 0.0, 0.0);
    let limit = &setup.config.torque_nm_max;
    let mut force_capacity_n = f64::INFINITY;
    for k in 0..6 {
        let d = per_newton[k];
        if d != 0.0 {
            let room = if d > 0.0 { limit[k] - gravity_nm[k] } else { -limit[k] - gravity_nm[k] };
            force_capacity_n = force_capacity_n.min((room / d).max(0.0));
        }
    }
    let m_q = model.joint_mass_matrix(&platform).ok()?;
    let inverse_inertia = j * m_q.try_inverse()? * j.transpose();
    let nv = Vector6::new(n.x, n.y, n.z, 0.0, 0.0, 0.0);
    let effective_mass_kg = 1.0 / nv.dot(&(inverse_inertia * nv));
    Some(ContactLimits { force_capacity_n, effective_mass_kg })
}

/// See [`Run::tool_count_m`].
fn tool_count(kin: &Kinematics, walls: &[Wall], samples: &[Sample], event_s: f64, counts_per_rev: f64) -> Option<f64> {
    let (at, tcp, n) = at_event(walls, samples, event_s)?;
    let q = Joints::from(at.q_rad);
    let j = kin.forward_jacobian(&tcp, &q)?;
    let count_rad = std::f64::consts::TAU / counts_per_rev;
    Some((0..6).map(|c| (n.x * j[(0, c)] + n.y * j[(1, c)] + n.z * j[(2, c)]).abs()).fold(0.0, f64::max) * count_rad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tau_dynamics::{Dynamics, DynamicsParams};
    use tau_kinematics::Geometry;

    /// The one-evaluation form `J⁻ᵀ τ − G` agrees with solving `J_tcpᵀ w = τ − g(q)` through the TCP's forward
    /// Jacobian, at poses away from home and with torques that are not gravity's.
    #[test]
    fn the_device_force_is_the_tcp_wrench_of_the_net_torques() {
        let model = Dynamics::new(Kinematics::new(Geometry::g0()).unwrap(), DynamicsParams::default()).unwrap();
        let home_tcp = model.tcp_pose(&model.home());
        for (k, offset) in [[0.0, 0.0, 0.0], [0.02, -0.015, 0.01], [-0.02, 0.02, -0.02]].iter().enumerate() {
            let tcp = Pose::new(home_tcp.position_m + Vector3::from(*offset), home_tcp.orientation);
            let platform = model.platform_pose(&tcp);
            let q = model.joints(&platform).unwrap();
            let tau = Vector6::from_fn(|j, _| 0.1 * (j as f64 + 1.0) * if k % 2 == 0 { 1.0 } else { -1.0 });
            let g = model.gravity_torques(&platform).unwrap();
            let j = model.kinematics().forward_jacobian(&tcp, &q).unwrap();
            let w = j.transpose().lu().solve(&(tau - g)).unwrap();
            let f = device_force(&model.statics(&platform).unwrap(), &tau);
            let err = (Vector3::from(f) - w.fixed_rows::<3>(0)).amax();
            assert!(err < 1e-9 * w.amax().max(1.0), "at {offset:?}: {f:?} against {w:?}");
            assert!(w.fixed_rows::<3>(0).amax() > 0.1, "a force worth comparing: {w:?}");
        }
    }
}
