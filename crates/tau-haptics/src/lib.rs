//! The virtual environment of the TAU haptic device and its position-control rendering (thesis §2.1.3, after
//! Wang et al.): instead of computing a force from the penetration, the contact point on the surface becomes the
//! reference of a stiff position controller, whose torques are the rendered interaction.
//!
//! - [`Wall`]: a half-space (point on the surface, outward unit normal). [`Environment`]: up to [`MAX_WALLS`]
//!   walls plus the workspace box as six inward-facing walls, in fixed-capacity arrays; [`Environment::collide`]
//!   gives the penetration against every plane.
//! - [`project_onto`]: the closest point on the walls in contact and outside every other wall, exact, by a
//!   bounded dual active-set method (corners of two or three walls, a wall and the boundary).
//! - [`contact`]: per wall, the state machine Free ⇄ Contact with hysteresis: enter on penetration, release on
//!   the controller having to pull the tool into the wall for a number of consecutive cycles.
//! - [`Renderer`]: one cycle: collision, contact states, and in contact the [`Reference`] (contact pose, its
//!   inverse kinematics, the sliding reference velocity).
//!
//! The per-cycle API ([`Renderer::step`], [`Environment::collide`], [`project_onto`]) does not allocate, has a
//! bound on every loop and reports numerical failure as a value. Units are SI.
//!
//! One cycle of the loop, with the control law of `tau-law` (read → FK → render → control → write):
//!
//! ```
//! use nalgebra::{UnitQuaternion, Vector3, Vector6};
//! use tau_haptics::{ContactConfig, Environment, Measurement, ContactMode, Renderer, Wall};
//! use tau_kinematics::{Geometry, Kinematics, Pose};
//! use tau_law::{ControlLaw, Gains, JointReference, JointState};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let kin = Kinematics::new(Geometry::g0())?;
//! let ws = Geometry::g0().workspace;
//! // A floor 10 mm below the workspace centre, free space above it.
//! let floor = Wall::new(ws.center_m - Vector3::new(0.0, 0.0, 0.01), Vector3::z())?;
//! let mut renderer = Renderer::new(Environment::new(&[floor], &ws)?, ContactConfig::default())?;
//! let mut gains = Gains { l: [[0.0; 12]; 6], l_i: [[0.0; 6]; 6], l_u: [[0.0; 6]; 6], period_s: 1e-3, torque_nm_max: [1.5; 6] };
//! for j in 0..6 {
//!     (gains.l[j][j], gains.l[j][6 + j], gains.l_i[j][j]) = (2.0, 800.0, -2e4);
//! }
//! let mut law = ControlLaw::new(&gains)?;
//! let mut interaction_nm = Vector6::zeros(); // last cycle's `Torques::interaction_nm`
//! let gravity_nm = Vector6::zeros();
//!
//! // This cycle's encoders and FK (here: the tool 0.2 mm into the floor, at rest).
//! let tool = Pose::new(ws.center_m - Vector3::new(0.0, 0.0, 0.0102), UnitQuaternion::identity());
//! let q = kin.inverse(&tool, &kin.home_joints())?;
//! let fk = kin.forward(&q, &kin.geometry().home)?;
//! let qd = Vector6::zeros();
//!
//! let out = renderer.step(&kin, &Measurement::from_fk(&fk, q, qd), &interaction_nm);
//! if let Some(map) = out.integral_projector {
//!     law.remap_integral(&map)?; // a wall was let go while another still holds the tool
//! }
//! let reference = out.reference.map(|r| JointReference { q_rad: r.q_rad, qd_rad_per_s: r.qd_rad_per_s });
//! let torques = law.update(&JointState { q_rad: q, qd_rad_per_s: qd }, reference.as_ref(), &gravity_nm, 1.0);
//! interaction_nm = torques.interaction_nm; // feeds the next cycle's release decision
//! assert_eq!(out.mode, ContactMode::Contact);
//! assert!(torques.command_nm.amax() > 0.0 && torques.fault.is_none());
//! # let _ = interaction_nm;
//! # Ok(())
//! # }
//! ```
//!
//! Not here: the control law (`tau-law`), forward kinematics (the caller measures and passes the result), time,
//! I/O, configuration files.

pub mod contact;
mod environment;
mod projection;
mod render;
mod wall;

pub use contact::{ContactConfig, ContactConfigError, ContactState, WallEvent};
pub use environment::{BOUNDARY_WALLS, Collision, Environment, EnvironmentError, MAX_PLANES, MAX_WALLS};
pub use projection::{MAX_PROJECTION_DISTANCE_M, PROJECTION_TOLERANCE_M, Projection, ProjectionError, project_onto};
pub use render::{
    ContactMode, FrictionState, Measurement, Reference, RenderError, RenderOutput, Renderer, STICK_SPEED_M_PER_S,
};
pub use wall::{FRICTION_COEFFICIENT_MAX, Friction, FrictionError, Wall, WallError, WallSet};
