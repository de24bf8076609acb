//! One rendering cycle: collision of the measured TCP with every plane, the per-wall contact state machines,
//! and, in contact, the reference the position controller holds.
//!
//! Per cycle ([`Renderer::step`]):
//! 1. penetration of the TCP against every plane;
//! 2. if any wall held the tool, the interaction force at the TCP from last cycle's controller torque,
//!    `w = J⁻ᵀ τ` (J the forward TCP Jacobian, `τ = Jᵀ w`), force = first three components;
//! 3. each wall's event (penetration, force · normal) and transition;
//! 4. with any wall in contact: the contact point, the closest point to the TCP on every wall in contact and
//!    outside every other plane ([`crate::project_onto`]), with the orientation the tool had when the contact
//!    began (held while any wall is in contact: a rigid tool on a rigid surface does not tip under the controller's
//!    lag, and the reference never follows an orientation drift); its inverse kinematics;
//!    the reference velocity: the measured TCP velocity with the components along the active normals removed
//!    (sliding is not damped) and no angular part, through the inverse Jacobian at the reference.
//!
//! Walls in contact are *equalities*: the reference stays on their surface even when the user pulls the tool
//! slightly off it, so the controller pulls back and that pull is what releases the wall. Other planes are
//! half-spaces: the reference never enters a wall or leaves the workspace box, so a second wall met while in
//! contact acts at once, and its later entry into contact changes nothing (no step).
//!
//! When a wall leaves the contact set while others stay, the output carries a joint-torque projector for the
//! control law's integral (`tau_law::ControlLaw::remap_integral`): it keeps only the part of the integral
//! torque whose TCP wrench is a force along the remaining active normals, so the integrator does not keep
//! pushing along a wall that was let go.
//!
//! Not here: the control law (`tau-law`), FK (the caller measures), time.

use nalgebra::{Matrix3, Matrix6, UnitQuaternion, Vector3, Vector6};
use tau_kinematics::{FkSolution, IkError, Joints, Kinematics, Pose};

use crate::contact::{ContactConfig, ContactConfigError, ContactState, classify, transition};
use crate::environment::{Collision, Environment, MAX_PLANES};
use crate::projection::{Projection, ProjectionError};
use crate::wall::WallSet;

/// What the renderer needs from a cycle's measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement {
    /// TCP pose from forward kinematics.
    pub tcp: Pose,
    /// Forward TCP Jacobian at that pose (q̇ → (v_tcp, ω)), e.g. [`FkSolution::jacobian`].
    pub forward_jacobian: Matrix6<f64>,
    /// Joint angles (rad).
    pub q_rad: Joints,
    /// Joint velocities (rad/s).
    pub qd_rad_per_s: Joints,
}

impl Measurement {
    /// The measurement from an FK solution and the encoder readings it was computed from.
    pub fn from_fk(fk: &FkSolution, q_rad: Joints, qd_rad_per_s: Joints) -> Measurement {
        Measurement { tcp: fk.tcp, forward_jacobian: fk.jacobian, q_rad, qd_rad_per_s }
    }
}

/// The position controller's reference while in contact.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference {
    /// Contact pose: the contact point with the measured orientation.
    pub tcp: Pose,
    /// Its inverse kinematics (rad).
    pub q_rad: Joints,
    /// Reference joint velocity (rad/s): the sliding part of the measured twist, through the inverse Jacobian.
    pub qd_rad_per_s: Joints,
    /// Planes whose constraint is active at the contact point.
    pub active: WallSet,
}

/// Whether any wall holds the tool.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ContactMode {
    /// No wall in contact: the controller compensates gravity only.
    Free,
    /// At least one wall in contact: the controller holds [`Reference`].
    Contact,
}

/// Why a cycle could not compute a fresh reference (the previous one is held, with zero velocity).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RenderError {
    /// The measured pose, Jacobian or joint state has a NaN or infinity; the contact states were not updated.
    NonFiniteMeasurement,
    /// The forward Jacobian or the inverse Jacobian at the reference is singular.
    SingularJacobian,
    /// No contact point (see [`ProjectionError`]).
    Projection(ProjectionError),
    /// The contact pose has no inverse kinematics.
    Ik(IkError),
}

impl std::fmt::Display for RenderError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RenderError::NonFiniteMeasurement => {
                f.write_str("haptic rendering: the measurement is not finite; contact states kept, reference held")
            }
            RenderError::SingularJacobian => {
                f.write_str("haptic rendering: singular Jacobian; interaction force or reference velocity unknown")
            }
            RenderError::Projection(e) => write!(f, "haptic rendering: {e}; reference held"),
            RenderError::Ik(e) => write!(f, "haptic rendering: contact point: {e}; reference held"),
        }
    }
}

impl std::error::Error for RenderError {}

/// One cycle's result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOutput {
    /// Free or contact.
    pub mode: ContactMode,
    /// The reference for the position controller (`None` in free space).
    pub reference: Option<Reference>,
    /// Penetration against every plane.
    pub collision: Collision,
    /// Walls in contact after this cycle.
    pub contact: WallSet,
    /// Walls that entered contact this cycle.
    pub entered: WallSet,
    /// Walls that were released this cycle.
    pub released: WallSet,
    /// Interaction force at the TCP estimated from the controller torque (N); zero when no wall held the tool.
    pub force_n: Vector3<f64>,
    /// When walls were released while others stay in contact: apply to the control law's integral torque
    /// before this cycle's update (`ControlLaw::remap_integral`).
    pub integral_projector: Option<Matrix6<f64>>,
    /// In contact: the joint-torque projector `Jᵀ · diag(I − Z, I) · J⁻ᵀ` (Z the tangent projector of the active
    /// walls) that keeps, of a torque's TCP wrench, the force along the active normals and every moment. The
    /// control law applies it to what it adds to gravity compensation, so the device pushes only along the
    /// walls' normals (a frictionless wall pushes nothing sideways) while still holding the orientation.
    pub torque_projector: Option<Matrix6<f64>>,
    /// Set when the reference could not be computed fresh.
    pub error: Option<RenderError>,
    /// Stick or slip on a wall with friction.
    pub friction: FrictionState,
    /// In slip: the joint torque `Jᵀ (f, 0)` of the kinetic friction force, to add to the feed-forward (it is not
    /// the law's: the law renders the wall, this renders its surface).
    pub friction_torque_nm: Option<Vector6<f64>>,
}

/// The haptic renderer: environment, thresholds and one contact state per plane. Allocation-free per cycle.
#[derive(Clone, Debug)]
pub struct Renderer {
    environment: Environment,
    config: ContactConfig,
    states: [ContactState; MAX_PLANES],
    last: Option<Reference>,
    /// The tool's orientation when the contact began, held for as long as any wall is in contact.
    held_orientation: Option<UnitQuaternion<f64>>,
    /// Stick or slip on a wall with friction, between cycles.
    friction_memory: FrictionMemory,
}

/// What the stick–slip model remembers between cycles.
#[derive(Clone, Copy, Debug, PartialEq)]
enum FrictionMemory {
    /// No wall with friction holds the tool alone.
    None,
    /// Stuck at this surface point.
    Stuck(Vector3<f64>),
    /// Sliding; `moved` once it has been faster than the stick speed since it broke away (it sticks again only
    /// after that, so a break-away does not stick again at once before the tool has gathered speed).
    Sliding {
        /// Faster than [`STICK_SPEED_M_PER_S`] since the break-away.
        moved: bool,
    },
}

/// Below this tangential speed a sliding tool sticks again on a wall with friction (m/s). Above the velocity
/// noise of the count-level limit cycle along the surface, well below a deliberate stroke (the slide scenario
/// moves at 25 mm/s).
pub const STICK_SPEED_M_PER_S: f64 = 5e-3;

/// The friction state of the contact, for the telemetry and the tests.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FrictionState {
    /// No wall with friction holds the tool alone (frictionless, or a corner of several walls).
    None,
    /// The tool sticks at this surface point: the reference holds it there, tangential force allowed.
    Stick {
        /// The anchor (m).
        at_m: Vector3<f64>,
    },
    /// The tool slides: the reference follows it and the device adds the kinetic friction force.
    Slip {
        /// The friction force on the tool (N), against the sliding velocity.
        force_n: Vector3<f64>,
    },
}

impl Renderer {
    /// A renderer with every wall free.
    ///
    /// # Errors
    /// As [`ContactConfig::validate`].
    pub fn new(environment: Environment, config: ContactConfig) -> Result<Renderer, ContactConfigError> {
        config.validate()?;
        Ok(Renderer {
            environment,
            config,
            states: [ContactState::Free; MAX_PLANES],
            last: None,
            held_orientation: None,
            friction_memory: FrictionMemory::None,
        })
    }

    /// The environment.
    pub fn environment(&self) -> &Environment {
        &self.environment
    }

    /// Replaces the environment (walls moved, added or removed at a cycle boundary) and starts every plane free,
    /// as [`Renderer::reset`] (plane indices may have changed). No allocation.
    pub fn set_environment(&mut self, environment: Environment) {
        self.environment = environment;
        self.reset();
    }

    /// Replaces the environment keeping the contact states: `states[i]` becomes plane `i`'s state (the caller maps
    /// them when planes were inserted or removed; planes beyond `states` start free). A wall moved in place keeps
    /// holding the tool, so a command does not drop the contact torque. No allocation.
    pub fn set_environment_keeping(&mut self, environment: Environment, states: &[ContactState]) {
        self.environment = environment;
        let n = self.environment.planes().len();
        self.states = [ContactState::Free; MAX_PLANES];
        for (i, s) in states.iter().take(n).enumerate() {
            self.states[i] = *s;
        }
        if self.contact().is_empty() {
            self.last = None;
            self.held_orientation = None;
            self.friction_memory = FrictionMemory::None;
        }
    }

    /// Puts plane `index` into contact now (the tool on its surface: a wall placed through the tool's present
    /// position holds it from there, with no entry step). Ignored for an index beyond the planes.
    pub fn hold(&mut self, index: usize) {
        if index < self.environment.planes().len() {
            self.states[index] = ContactState::Contact { pulled_cycles: 0 };
        }
    }

    /// The thresholds.
    pub fn config(&self) -> &ContactConfig {
        &self.config
    }

    /// Contact state of every plane, in [`Environment::planes`] order.
    pub fn states(&self) -> &[ContactState] {
        &self.states[..self.environment.planes().len()]
    }

    /// Walls currently in contact.
    pub fn contact(&self) -> WallSet {
        self.states().iter().enumerate().filter(|(_, s)| s.is_contact()).fold(WallSet::EMPTY, |set, (i, _)| set.with(i))
    }

    /// Every wall free, no reference held.
    pub fn reset(&mut self) {
        self.states = [ContactState::Free; MAX_PLANES];
        self.last = None;
        self.held_orientation = None;
        self.friction_memory = FrictionMemory::None;
    }

    /// One cycle. `interaction_nm` is the torque the controller added to gravity compensation in the previous
    /// cycle (`tau_law::Torques::interaction_nm`; zero in free space).
    pub fn step(&mut self, kin: &Kinematics, m: &Measurement, interaction_nm: &Vector6<f64>) -> RenderOutput {
        let collision = self.environment.collide(&m.tcp.position_m);
        let previous = self.contact();
        let mut out = RenderOutput {
            mode: if previous.is_empty() { ContactMode::Free } else { ContactMode::Contact },
            reference: None,
            collision,
            contact: previous,
            entered: WallSet::EMPTY,
            released: WallSet::EMPTY,
            force_n: Vector3::zeros(),
            integral_projector: None,
            torque_projector: None,
            error: None,
            friction: FrictionState::None,
            friction_torque_nm: None,
        };
        if !measurement_is_finite(m, interaction_nm) {
            out.reference = self.held(previous);
            out.error = Some(RenderError::NonFiniteMeasurement);
            return out;
        }

        // J⁻ᵀ, factored once per cycle: the holding force and the torque projectors share it. The force only
        // matters to walls in contact; free space skips the 6 × 6 inverse.
        let mut inverse_transpose = None;
        if !previous.is_empty() {
            inverse_transpose = m.forward_jacobian.transpose().try_inverse();
            match inverse_transpose.map(|inv| inv * interaction_nm) {
                Some(w) => out.force_n = Vector3::new(w[0], w[1], w[2]),
                None => out.error = Some(RenderError::SingularJacobian),
            }
        }
        let planes = self.environment.planes();
        for (i, wall) in planes.iter().enumerate() {
            let event = classify(collision.penetration_m()[i], wall.normal().dot(&out.force_n), &self.config);
            self.states[i] = transition(self.states[i], event, &self.config);
        }
        let contact = self.contact();
        out.contact = contact;
        out.entered = contact.difference(previous);
        out.released = previous.difference(contact);
        if contact.is_empty() {
            out.mode = ContactMode::Free;
            self.last = None;
            self.held_orientation = None;
            self.friction_memory = FrictionMemory::None;
            return out;
        }
        out.mode = ContactMode::Contact;
        let orientation = *self.held_orientation.get_or_insert(m.tcp.orientation);

        match self.reference(kin, m, contact, &orientation, &out.force_n) {
            Ok((reference, projection, friction)) => {
                // Entering from free space, J⁻ᵀ was not needed for the force.
                let inverse_transpose = inverse_transpose.or_else(|| m.forward_jacobian.transpose().try_inverse());
                let project = |moments: &Matrix3<f64>| {
                    inverse_transpose.and_then(|inv| {
                        wrench_projector(&m.forward_jacobian, &inv, &projection.tangent_projector, moments)
                    })
                };
                if !out.released.is_empty() {
                    // The integral keeps only the force along the walls still held: no moments.
                    out.integral_projector = project(&Matrix3::zeros());
                }
                // Sticking, the wall holds the tool in every direction (its tangential force is the static
                // friction); otherwise only along the normals.
                out.torque_projector = match friction {
                    FrictionState::Stick { .. } => None,
                    _ => project(&Matrix3::identity()),
                };
                if let FrictionState::Slip { force_n } = friction {
                    let w = Vector6::new(force_n.x, force_n.y, force_n.z, 0.0, 0.0, 0.0);
                    out.friction_torque_nm = Some(m.forward_jacobian.transpose() * w);
                }
                out.friction = friction;
                self.last = Some(reference);
                out.reference = Some(reference);
            }
            Err(e) => {
                out.reference = self.held(contact);
                out.error = Some(e);
            }
        }
        out
    }

    /// The contact reference for the walls in `contact`, and the friction state. `force_n` is the holding force
    /// at the TCP (what the device pushes the tool with).
    fn reference(
        &mut self,
        kin: &Kinematics,
        m: &Measurement,
        contact: WallSet,
        orientation: &UnitQuaternion<f64>,
        force_n: &Vector3<f64>,
    ) -> Result<(Reference, Projection, FrictionState), RenderError> {
        let x = m.tcp.position_m;
        let projection = match self.environment.project(&x, contact) {
            // Held surfaces that cannot all be met (redundant or contradictory walls): the closest free point.
            Err(ProjectionError::Infeasible) => self.environment.project(&x, WallSet::EMPTY),
            other => other,
        }
        .map_err(RenderError::Projection)?;
        let twist = m.forward_jacobian * m.qd_rad_per_s;
        let v = Vector3::new(twist[0], twist[1], twist[2]);
        let friction = self.friction_state(&projection, contact, &v, force_n);
        let (point_m, v_ref) = match friction {
            FrictionState::Stick { at_m } => (at_m, Vector3::zeros()),
            _ => (projection.point_m, projection.tangent_projector * v),
        };
        let tcp = Pose::new(point_m, *orientation);
        let q_rad = kin.inverse(&tcp, &m.q_rad).map_err(RenderError::Ik)?;
        // The orientation is held: no angular reference velocity.
        let twist_ref = Vector6::new(v_ref.x, v_ref.y, v_ref.z, 0.0, 0.0, 0.0);
        let inverse = kin.inverse_jacobian(&tcp, &q_rad).ok_or(RenderError::SingularJacobian)?;
        let qd_rad_per_s = inverse * twist_ref;
        if !(q_rad.iter().chain(qd_rad_per_s.iter()).all(|v| v.is_finite())) {
            return Err(RenderError::SingularJacobian);
        }
        Ok((Reference { tcp, q_rad, qd_rad_per_s, active: projection.active }, projection, friction))
    }

    /// Stick–slip on the one wall with friction that holds the tool alone (a corner of several walls, or a wall
    /// without friction: [`FrictionState::None`]). Sticking, the anchor stays until the tangential holding
    /// force exceeds μ_s × the normal one; sliding, the friction force is μ_k × the normal force against the
    /// tangential velocity, until the tool slows below [`STICK_SPEED_M_PER_S`] and sticks where it is.
    fn friction_state(
        &mut self,
        projection: &Projection,
        contact: WallSet,
        v_m_per_s: &Vector3<f64>,
        force_n: &Vector3<f64>,
    ) -> FrictionState {
        let planes = self.environment.planes();
        let single = projection.active.len() == 1 && projection.active.intersection(contact) == projection.active;
        let wall = projection.active.iter().next().filter(|_| single).map(|i| planes[i]);
        let Some((wall, friction)) = wall.and_then(|w| w.friction().map(|f| (w, f))) else {
            self.friction_memory = FrictionMemory::None;
            return FrictionState::None;
        };
        let n = wall.normal().into_inner();
        let normal_n = n.dot(force_n).max(0.0);
        let tangential = force_n - n * n.dot(force_n);
        let v_t = v_m_per_s - n * n.dot(v_m_per_s);
        let slow = v_t.norm() < STICK_SPEED_M_PER_S;
        let (memory, stick) = match self.friction_memory {
            FrictionMemory::Stuck(anchor) if tangential.norm() <= friction.static_coefficient * normal_n => {
                // Kept on the surface if the wall has moved under it.
                let at_m = anchor - n * wall.signed_distance_m(&anchor);
                (FrictionMemory::Stuck(at_m), Some(FrictionState::Stick { at_m }))
            }
            FrictionMemory::Stuck(_) => (FrictionMemory::Sliding { moved: false }, None),
            FrictionMemory::Sliding { moved: true } if slow => {
                (FrictionMemory::Stuck(projection.point_m), Some(FrictionState::Stick { at_m: projection.point_m }))
            }
            FrictionMemory::Sliding { moved } => (FrictionMemory::Sliding { moved: moved || !slow }, None),
            FrictionMemory::None if slow => {
                (FrictionMemory::Stuck(projection.point_m), Some(FrictionState::Stick { at_m: projection.point_m }))
            }
            FrictionMemory::None => (FrictionMemory::Sliding { moved: true }, None),
        };
        self.friction_memory = memory;
        stick.unwrap_or_else(|| {
            // Against the sliding velocity; at the break-away, before it has one, against the way the hand pushes
            // (opposite the tangential force that held the tool).
            let direction = v_t.try_normalize(1e-12).or_else(|| (-tangential).try_normalize(1e-12)).unwrap_or_default();
            FrictionState::Slip { force_n: -direction * friction.kinetic_coefficient * normal_n }
        })
    }

    /// The last reference with zero velocity, while some wall is in contact.
    fn held(&self, contact: WallSet) -> Option<Reference> {
        if contact.is_empty() {
            return None;
        }
        self.last.map(|r| Reference { qd_rad_per_s: Joints::zeros(), ..r })
    }
}

/// `Jᵀ · diag(I − Z, moments) · J⁻ᵀ` (`Z` the tangent projector): a joint torque's TCP wrench reduced to its
/// force along the constrained directions (and the moments kept by `moments`: `I` for the contact torque, `0` for
/// the integral at a release), back to joint torque. `inverse_transpose` is `J⁻ᵀ`. `None` if not finite.
fn wrench_projector(
    forward_jacobian: &Matrix6<f64>,
    inverse_transpose: &Matrix6<f64>,
    tangent_projector: &Matrix3<f64>,
    moments: &Matrix3<f64>,
) -> Option<Matrix6<f64>> {
    let mut keep = Matrix6::zeros();
    keep.fixed_view_mut::<3, 3>(0, 0).copy_from(&(Matrix3::identity() - tangent_projector));
    keep.fixed_view_mut::<3, 3>(3, 3).copy_from(moments);
    let map = forward_jacobian.transpose() * keep * inverse_transpose;
    map.iter().all(|v| v.is_finite()).then_some(map)
}

fn measurement_is_finite(m: &Measurement, interaction_nm: &Vector6<f64>) -> bool {
    let finite = |s: &[f64]| s.iter().all(|v| v.is_finite());
    finite(m.tcp.position_m.as_slice())
        && finite(m.tcp.orientation.as_vector().as_slice())
        && finite(m.forward_jacobian.as_slice())
        && finite(m.q_rad.as_slice())
        && finite(m.qd_rad_per_s.as_slice())
        && finite(interaction_nm.as_slice())
}
