//! The control cycle, exactly as the daemon runs it and the co-simulator verifies it: from six measured joint
//! angles to six clamped motor torques.
//!
//! One [`Cycle::step`]: velocity estimate from the encoder angles (a per-joint α–β tracker) → forward kinematics
//! warm-started from the previous cycle's pose → rendering (collision with the walls and the workspace box,
//! contact/release, reference by projection and inverse kinematics: `tau-haptics`) → gravity compensation at the
//! measured pose (`tau-dynamics`) → the LQR-with-integral-action law and its saturation (`tau-law`).
//! In free space the torques only compensate gravity; in contact the law holds the contact point, its torque
//! projected so that the device's force on the tool lies along the walls' normals (the renderer's
//! `torque_projector`: no sideways push on a frictionless wall; moments kept, so the orientation is held).
//!
//! Allocation-free, lock-free, bounded: every step of it is (FK and projection have iteration bounds). Numerical
//! failure is reported in [`CycleOutput::fault`] and the torques are then zero.
//!
//! Not here: time, devices, modes and faults of the daemon's safety chain (`tau-loop`), I/O.

mod tuning;

pub use tuning::{DesignMatrices, GainRows, Tuning};

use nalgebra::{Matrix6, Vector6};
use std::sync::Arc;
use tau_dynamics::Dynamics;
use tau_haptics::{
    ContactConfig, ContactConfigError, ContactMode, Environment, EnvironmentError, Measurement, RenderOutput, Renderer,
    Wall,
};
use tau_kinematics::{FkError, FkSolution, Joints, Kinematics, Pose};

use tau_law::{ControlLaw, GainsError, JointReference, JointState, Observer, Schedule, Torques};

/// Weight of the observer's disturbance estimate in the holding torque the release decision reads (the rest is the
/// law's last torque); see [`Cycle`]'s `holding_torque_estimate`. Chosen on the workspace matrix and the `release`
/// scenario: 0.65 and 0.8 give the same (one contact entry in all 648 cases, release after 6 ms), 0.5 leaves 4
/// cases with two entries, 1.0 releases after 15 ms.
pub const RELEASE_OBSERVER_WEIGHT: f64 = 0.75;

/// A per-joint α–β tracker: the velocity estimate of a constant-velocity model with steady-state gains,
/// parameterised by its bandwidth (critically damped: α = 1 − ζ², β = (1 − ζ)², ζ = exp(−2π f h)).
#[derive(Clone, Copy, Debug)]
pub struct VelocityEstimator {
    alpha: f64,
    beta_per_s: f64,
    period_s: f64,
    position_rad: Joints,
    velocity_rad_per_s: Vector6<f64>,
    primed: bool,
}

impl VelocityEstimator {
    /// An estimator of bandwidth `bandwidth_hz` sampled every `period_s`.
    pub fn new(bandwidth_hz: f64, period_s: f64) -> VelocityEstimator {
        let zeta = (-std::f64::consts::TAU * bandwidth_hz * period_s).exp();
        VelocityEstimator {
            alpha: 1.0 - zeta * zeta,
            beta_per_s: (1.0 - zeta) * (1.0 - zeta) / period_s,
            period_s,
            position_rad: Joints::zeros(),
            velocity_rad_per_s: Vector6::zeros(),
            primed: false,
        }
    }

    /// Starts again from `q` at rest (at start-up and when the loop is re-enabled).
    pub fn reset(&mut self, q: &Joints) {
        self.position_rad = *q;
        self.velocity_rad_per_s = Vector6::zeros();
        self.primed = true;
    }

    /// Feeds one measurement; returns the filtered angles and the velocity estimate.
    pub fn update(&mut self, q: &Joints) -> (Joints, Vector6<f64>) {
        if !self.primed {
            self.reset(q);
        }
        let predicted = self.position_rad + self.velocity_rad_per_s * self.period_s;
        let residual = q - predicted;
        self.position_rad = predicted + residual * self.alpha;
        self.velocity_rad_per_s += residual * self.beta_per_s;
        (self.position_rad, self.velocity_rad_per_s)
    }
}

/// Which state estimate [`Cycle::build`] gives the law.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EstimatorKind {
    /// The Kalman observer of the [`Tuning`] (encoders and commanded torques).
    Observer,
    /// Measured angles and an α–β velocity of this bandwidth (Hz).
    AlphaBeta {
        /// Bandwidth (Hz).
        bandwidth_hz: f64,
    },
}

/// Where the law's joint state comes from.
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)] // one per cycle, held inline on purpose: nothing in the cycle is boxed
pub enum StateEstimator {
    /// Measured angles and an α–β velocity (model-free; lags half a period and passes quantization noise).
    AlphaBeta(VelocityEstimator),
    /// The Kalman observer of `tau-law`: angles and velocity from the encoders and the commanded torques.
    Observer(Observer),
}

impl From<VelocityEstimator> for StateEstimator {
    fn from(e: VelocityEstimator) -> StateEstimator {
        StateEstimator::AlphaBeta(e)
    }
}

impl From<Observer> for StateEstimator {
    fn from(o: Observer) -> StateEstimator {
        StateEstimator::Observer(o)
    }
}

impl StateEstimator {
    fn reset(&mut self, q: &Joints) {
        match self {
            StateEstimator::AlphaBeta(e) => e.reset(q),
            StateEstimator::Observer(o) => o.reset(q),
        }
    }

    /// `(q, q̇)` for the law from the measured angles.
    fn update(&mut self, q: &Joints) -> (Joints, Vector6<f64>) {
        match self {
            StateEstimator::AlphaBeta(e) => (*q, e.update(q).1),
            StateEstimator::Observer(o) => o.update(q),
        }
    }

    fn commanded(&mut self, deviation_nm: &Vector6<f64>) {
        if let StateEstimator::Observer(o) = self {
            o.commanded(deviation_nm);
        }
    }
}

/// The stages of [`Cycle::step_marked`], in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// State estimate and forward kinematics.
    Kinematics,
    /// Collision, contact logic and the reference (projection and its inverse kinematics).
    Rendering,
}

/// Why a cycle produced zero torques.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CycleFault {
    /// Forward kinematics refused the measured angles.
    Kinematics(FkError),
    /// Gravity compensation could not be evaluated at the measured pose.
    Gravity,
    /// The control law refused its inputs.
    Law(tau_law::LawFault),
}

impl std::fmt::Display for CycleFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CycleFault::Kinematics(e) => write!(f, "{e}"),
            CycleFault::Gravity => f.write_str("gravity compensation failed at the measured pose"),
            CycleFault::Law(e) => write!(f, "control law: {e}"),
        }
    }
}

/// Everything one cycle computed (fixed size, `Copy`: it goes to telemetry as is).
#[derive(Clone, Copy, Debug)]
pub struct CycleOutput {
    /// The motor torques to send (N·m); zero on a fault.
    pub torques_nm: Vector6<f64>,
    /// Gravity compensation at the measured pose (N·m).
    pub gravity_nm: Vector6<f64>,
    /// Joint velocity estimate (rad/s).
    pub qd_rad_per_s: Vector6<f64>,
    /// The joint angles the law used (rad): the measured ones, or the observer's estimate.
    pub q_law_rad: Vector6<f64>,
    /// Forward kinematics of the measured angles.
    pub fk: Option<FkSolution>,
    /// The rendering (collision, contact, reference, force).
    pub render: Option<RenderOutput>,
    /// The law's output before it was sent.
    pub law: Option<Torques>,
    /// Set when the cycle could not compute torques.
    pub fault: Option<CycleFault>,
}

impl CycleOutput {
    /// Free or in contact.
    pub fn mode(&self) -> ContactMode {
        self.render.map_or(ContactMode::Free, |r| r.mode)
    }

    /// Deepest penetration into any plane (m, ≥ 0).
    pub fn penetration_m(&self) -> f64 {
        self.render.map_or(0.0, |r| r.collision.penetration_m().iter().fold(0.0_f64, |a, b| a.max(*b)))
    }
}

/// Why [`Cycle::build`] refused its parts.
#[derive(Clone, Debug, PartialEq)]
pub enum BuildError {
    /// The walls and the workspace box do not make an environment.
    Environment(EnvironmentError),
    /// The contact thresholds are invalid.
    Contact(ContactConfigError),
    /// The gains are unusable.
    Gains(GainsError),
}

impl std::fmt::Display for BuildError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BuildError::Environment(e) => write!(f, "environment: {e}"),
            BuildError::Contact(e) => write!(f, "contact thresholds: {e}"),
            BuildError::Gains(e) => write!(f, "gains: {e}"),
        }
    }
}

impl std::error::Error for BuildError {}

/// The cycle's state: everything carried from one cycle to the next.
#[derive(Clone, Debug)]
pub struct Cycle {
    kinematics: Kinematics,
    model: Dynamics,
    renderer: Renderer,
    law: ControlLaw,
    estimator: StateEstimator,
    last_pose: Pose,
    last_interaction_nm: Vector6<f64>,
    /// Gains over the workspace, blended at the measured TCP position each cycle.
    schedule: Option<Arc<Schedule>>,
}

impl Cycle {
    /// A cycle from its parts (all validated by their constructors).
    pub fn new(model: Dynamics, renderer: Renderer, law: ControlLaw, estimator: impl Into<StateEstimator>) -> Cycle {
        let kinematics = model.kinematics().clone();
        let last_pose = kinematics.geometry().home;
        let estimator = estimator.into();
        Cycle {
            kinematics,
            model,
            renderer,
            law,
            estimator,
            last_pose,
            last_interaction_nm: Vector6::zeros(),
            schedule: None,
        }
    }

    /// The wall-rendering cycle for `model`: `walls` (world frame) inside the model's workspace box, the contact
    /// thresholds, the law and observer of `tuning`, the state estimate `estimator`; reset to rest at `start`
    /// (joint angles `q0`, TCP pose `start_tcp`). The one constructor of the wall cycle for every caller that
    /// starts from configuration (the daemon, the co-simulator).
    ///
    /// # Errors
    /// [`BuildError`] naming the part that was refused.
    pub fn build(
        model: Dynamics,
        walls: &[Wall],
        contact: ContactConfig,
        tuning: &Tuning,
        estimator: EstimatorKind,
        q0: &Joints,
        start_tcp: &Pose,
    ) -> Result<Cycle, BuildError> {
        let environment =
            Environment::new(walls, &model.kinematics().geometry().workspace).map_err(BuildError::Environment)?;
        let renderer = Renderer::new(environment, contact).map_err(BuildError::Contact)?;
        let law = ControlLaw::new(&tuning.law).map_err(BuildError::Gains)?;
        let estimator: StateEstimator = match estimator {
            EstimatorKind::Observer => Observer::new(&tuning.observer).map_err(BuildError::Gains)?.into(),
            EstimatorKind::AlphaBeta { bandwidth_hz } => {
                VelocityEstimator::new(bandwidth_hz, tuning.law.period_s).into()
            }
        };
        let mut cycle = Cycle::new(model, renderer, law, estimator);
        cycle.schedule = tuning.schedule.clone();
        cycle.reset(q0, start_tcp);
        Ok(cycle)
    }

    /// Starts again from the present pose: integrator, reference, estimator and contact states reset (the bumpless
    /// re-enable after a fault, and the start).
    pub fn reset(&mut self, q: &Joints, pose: &Pose) {
        self.law.reset();
        self.renderer.reset();
        self.estimator.reset(q);
        self.last_pose = *pose;
        self.last_interaction_nm = Vector6::zeros();
    }

    /// The renderer (walls, thresholds), e.g. to move a wall at a cycle boundary.
    pub fn renderer_mut(&mut self) -> &mut Renderer {
        &mut self.renderer
    }

    /// The control law, e.g. to change its stiffness scale at a cycle boundary.
    pub fn law_mut(&mut self) -> &mut ControlLaw {
        &mut self.law
    }

    /// The control law (its stiffness scale, gains and limits).
    pub fn law(&self) -> &ControlLaw {
        &self.law
    }

    /// The renderer (walls, thresholds).
    pub fn renderer(&self) -> &Renderer {
        &self.renderer
    }

    /// The kinematic model.
    pub fn kinematics(&self) -> &Kinematics {
        &self.kinematics
    }

    /// The torque holding the tool against the hand, as the renderer's release decision reads it: with the
    /// observer, [`RELEASE_OBSERVER_WEIGHT`] of its disturbance estimate (negated: the torque that balances what
    /// the hand applies) and the rest the torque the law added last cycle; with the α–β estimate that torque alone.
    /// The law's own torque carries the count-level limit cycle (≈ ±3 N at the tool at 130 Hz), which a light
    /// hand's 0.2 N press cannot outweigh: read alone, it released the wall for a few cycles in 19 of the
    /// workspace matrix's 648 cases. The observer's estimate is smooth but lags (15 ms to release the `release`
    /// scenario's 2 N pull, against 6 ms); the blend keeps both the 6 ms and one entry per touch everywhere.
    fn holding_torque_estimate(&self) -> Vector6<f64> {
        match &self.estimator {
            StateEstimator::Observer(o) => {
                -o.disturbance_nm() * RELEASE_OBSERVER_WEIGHT
                    + self.last_interaction_nm * (1.0 - RELEASE_OBSERVER_WEIGHT)
            }
            StateEstimator::AlphaBeta(_) => self.last_interaction_nm,
        }
    }

    /// The common start of a cycle: velocity estimate and forward kinematics warm-started from the last pose.
    /// On an FK refusal the returned output already carries the fault and zero torques.
    #[allow(clippy::result_large_err)] // returned by value on purpose: the cycle must not allocate (no Box)
    fn measure(&mut self, q_measured: &Joints) -> Result<(CycleOutput, FkSolution), CycleOutput> {
        let (q_law, qd) = self.estimator.update(q_measured);
        let mut out = CycleOutput {
            torques_nm: Vector6::zeros(),
            gravity_nm: Vector6::zeros(),
            qd_rad_per_s: qd,
            q_law_rad: q_law,
            fk: None,
            render: None,
            law: None,
            fault: None,
        };
        match self.kinematics.forward(q_measured, &self.last_pose) {
            Ok(fk) => {
                self.last_pose = fk.tcp;
                out.fk = Some(fk);
                // Scheduled gains at the measured position: the law uses them this cycle, the observer from its
                // next prediction on (it has already predicted and corrected this one).
                if let Some(schedule) = &self.schedule {
                    let observer = match &mut self.estimator {
                        StateEstimator::Observer(o) => Some(o),
                        StateEstimator::AlphaBeta(_) => None,
                    };
                    schedule.apply(&fk.tcp.position_m, &mut self.law, observer);
                }
                Ok((out, fk))
            }
            Err(e) => {
                out.fault = Some(CycleFault::Kinematics(e));
                self.last_interaction_nm = Vector6::zeros();
                self.estimator.commanded(&Vector6::zeros());
                Err(out)
            }
        }
    }

    /// The common end of a cycle: gravity compensation at the measured pose, then the law and its clamp.
    fn control(
        &mut self,
        mut out: CycleOutput,
        fk: &FkSolution,
        reference: Option<&JointReference>,
        limit_scale: f64,
        projector: Option<&Matrix6<f64>>,
        surface_nm: Option<&Vector6<f64>>,
    ) -> CycleOutput {
        let Ok(gravity) = self.model.equilibrium_torques(&self.model.platform_pose(&fk.tcp)) else {
            out.fault = Some(CycleFault::Gravity);
            self.last_interaction_nm = Vector6::zeros();
            self.estimator.commanded(&Vector6::zeros());
            return out;
        };
        out.gravity_nm = gravity;
        let state = JointState { q_rad: out.q_law_rad, qd_rad_per_s: out.qd_rad_per_s };
        // A wall's surface friction is rendered as a feed-forward beside gravity (the law renders the wall).
        let feedforward = surface_nm.map_or(gravity, |f| gravity + f);
        let torques = self.law.update_projected(&state, reference, &feedforward, limit_scale, projector);
        out.law = Some(torques);
        match torques.fault {
            Some(f) => {
                out.fault = Some(CycleFault::Law(f));
                self.last_interaction_nm = Vector6::zeros();
                self.estimator.commanded(&Vector6::zeros());
            }
            None => {
                self.last_interaction_nm = torques.interaction_nm;
                self.estimator.commanded(&torques.interaction_nm);
                out.torques_nm = torques.command_nm;
            }
        }
        out
    }

    /// One servo cycle: hold the joint reference `reference` (no walls; the thesis's Table 2 case of a
    /// reference step at the operating point), with the same estimator, FK, gravity compensation and law.
    pub fn step_servo(&mut self, q_measured: &Joints, reference: &JointReference, limit_scale: f64) -> CycleOutput {
        match self.measure(q_measured) {
            Ok((out, fk)) => self.control(out, &fk, Some(reference), limit_scale, None, None),
            Err(out) => out,
        }
    }

    /// One cycle from measured joint angles; `limit_scale` ∈ [0, 1] scales the torque limits (soft start).
    pub fn step(&mut self, q_measured: &Joints, limit_scale: f64) -> CycleOutput {
        self.step_marked(q_measured, limit_scale, &mut |_| {})
    }

    /// [`Cycle::step`], calling `mark` as each stage ends (for the daemon's per-phase timing); the same numbers.
    pub fn step_marked(&mut self, q_measured: &Joints, limit_scale: f64, mark: &mut impl FnMut(Stage)) -> CycleOutput {
        let measured = self.measure(q_measured);
        mark(Stage::Kinematics);
        let (mut out, fk) = match measured {
            Ok(m) => m,
            Err(out) => return out,
        };
        let measurement = Measurement::from_fk(&fk, *q_measured, out.qd_rad_per_s);
        let holding_nm = self.holding_torque_estimate();
        let render = self.renderer.step(&self.kinematics, &measurement, &holding_nm);
        mark(Stage::Rendering);
        out.render = Some(render);
        if let Some(Err(e)) = render.integral_projector.map(|map| self.law.remap_integral(&map)) {
            out.fault = Some(CycleFault::Law(e));
            return out;
        }
        let reference = render.reference.map(|r| JointReference { q_rad: r.q_rad, qd_rad_per_s: r.qd_rad_per_s });
        // In contact the law pushes only along the active walls' normals (and holds the orientation): a joint-space
        // gain's Cartesian stiffness is anisotropic, so its unprojected force has a tangential part that slides
        // the tool along a frictionless wall (13.6 mm under a straight 10 N push in wall-push-10n; 0.33 mm now).
        self.control(
            out,
            &fk,
            reference.as_ref(),
            limit_scale,
            render.torque_projector.as_ref(),
            render.friction_torque_nm.as_ref(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn estimator_tracks_a_ramp_without_lag_in_steady_state() {
        let mut e = VelocityEstimator::new(100.0, 1e-3);
        let mut v = Vector6::zeros();
        for k in 0..2000 {
            let q = Joints::repeat(0.5 * k as f64 * 1e-3);
            v = e.update(&q).1;
        }
        assert!((v - Vector6::repeat(0.5)).amax() < 1e-9, "{v:?}");
    }

    #[test]
    fn estimator_smooths_quantization() {
        // Quantized ramp: raw differences jump by a whole count per ms; the estimate stays near the true speed.
        let count = 2.0 * std::f64::consts::PI / 81_920.0;
        let mut e = VelocityEstimator::new(50.0, 1e-3);
        let mut worst: f64 = 0.0;
        for k in 0..3000 {
            let q = Joints::repeat(((0.01 * k as f64 * 1e-3) / count).floor() * count);
            let v = e.update(&q).1[0];
            if k > 500 {
                worst = worst.max((v - 0.01).abs());
            }
        }
        let raw_quantum = count / 1e-3;
        assert!(worst < 0.25 * raw_quantum, "ripple {worst} vs raw {raw_quantum}");
    }
}
