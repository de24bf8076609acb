//! The TAU's geometry as plain data: three chains of column joint, arm joint, passive link and platform joint.
//!
//! Every length is in metres, every axis a unit vector, every frame defined in `docs/kinematics.md`.
//! The default parameter set [`Geometry::g0`] is the "G0" of `shared/notes/tau-kinematics.md`
//! (thesis Table 1 lengths, reproducing Table 3 at the workspace centre).
//!
//! Not here: parsing of configuration files (that is `tau-config`), masses and inertias (`tau-dynamics`).

use nalgebra::{Unit, UnitQuaternion, Vector3};

use crate::pose::Pose;

/// Number of actuated joints (and of platform degrees of freedom).
pub const JOINTS: usize = 6;
/// Number of kinematic chains; chain `k` (0-based) owns joints `2k` (column) and `2k + 1` (arm).
pub const CHAINS: usize = 3;

/// The six actuated joint angles in thesis order: `[θc1, θa1, θc2, θa2, θc3, θa3]`, i.e. joints 1, 3, 5 turn the
/// revolving platforms about the column and joints 2, 4, 6 drive the upper arms (rad).
pub type Joints = nalgebra::Vector6<f64>;

/// Which of the two elbow configurations a chain with a passive revolute elbow is assembled in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ElbowBranch {
    /// Passive elbow angle φ > 0 (about the elbow axis).
    Positive,
    /// Passive elbow angle φ < 0; G0 uses this for all chains (lower arms hang below the upper arms).
    Negative,
}

impl ElbowBranch {
    /// The branch as the sign σ = ±1 used in the closed-form inverse kinematics.
    pub fn sign(self) -> f64 {
        match self {
            ElbowBranch::Positive => 1.0,
            ElbowBranch::Negative => -1.0,
        }
    }
}

/// A passive revolute elbow on the upper arm, a rigid lower arm, and a spherical joint on the platform
/// (the note's `rs` element): two scalar constraints.
///
/// Constraints, with `E` the elbow centre, `S` the spherical joint centre, `r = S − E` and `n_w` the elbow axis
/// in the world: `r·n_w = offset_m` (the lower arm stays at a fixed lateral offset along the elbow axis) and
/// `|r| = length_m`.
#[derive(Clone, Debug, PartialEq)]
pub struct ElbowLink {
    /// Elbow centre in the upper-arm frame (m).
    pub elbow_in_arm_m: Vector3<f64>,
    /// Elbow axis in the upper-arm frame.
    pub axis_in_arm: Unit<Vector3<f64>>,
    /// Spherical joint centre in the platform frame (m).
    pub s_in_platform_m: Vector3<f64>,
    /// Distance from the elbow centre to the spherical joint centre (m).
    pub length_m: f64,
    /// Signed distance of the spherical joint centre from the elbow centre along the elbow axis (m).
    pub offset_m: f64,
    /// Elbow assembly branch used by the closed-form inverse kinematics.
    pub branch: ElbowBranch,
}

/// A rod with a universal (or spherical) joint on the upper arm and a spherical joint on the platform:
/// one scalar constraint `|S − U| = length_m`.
#[derive(Clone, Debug, PartialEq)]
pub struct Rod {
    /// Joint centre on the upper arm, in the upper-arm frame (m).
    pub u_in_arm_m: Vector3<f64>,
    /// Spherical joint centre in the platform frame (m).
    pub s_in_platform_m: Vector3<f64>,
    /// Rod length between the joint centres (m).
    pub length_m: f64,
}

/// The passive part of a chain, between the upper arm and the moving platform. Each variant gives exactly the
/// two scalar constraints that a chain with two actuators must add.
#[derive(Clone, Debug, PartialEq)]
pub enum Link {
    /// Passive revolute elbow, lower arm, spherical joint (the TAU topology, note D1).
    Elbow(ElbowLink),
    /// Two rods from the upper arm to two platform points (note variant V2).
    TwoRods([Rod; 2]),
}

/// One kinematic chain: column joint (about world z), arm joint, passive link.
#[derive(Clone, Debug, PartialEq)]
pub struct Chain {
    /// Height of the arm pivot on the column, in the world frame (m).
    pub pivot_z_m: f64,
    /// Offset of the arm pivot from the column axis, in the revolving frame (m).
    pub pivot_in_revolving_m: Vector3<f64>,
    /// Arm joint axis in the revolving frame; G0 uses −y so that a positive arm angle lifts the arm tip.
    pub arm_axis_in_revolving: Unit<Vector3<f64>>,
    /// The passive link from the upper arm to the platform.
    pub link: Link,
}

/// The box the tool centre point must stay in (the thesis's 50 × 50 × 50 mm cube).
#[derive(Clone, Debug, PartialEq)]
pub struct Workspace {
    /// Centre of the box in the world frame (m).
    pub center_m: Vector3<f64>,
    /// Half the box's edge along x, y, z (m).
    pub half_extent_m: Vector3<f64>,
}

impl Workspace {
    /// Whether a point lies inside the box, with `margin_m` of slack on every side.
    pub fn contains(&self, point_m: &Vector3<f64>, margin_m: f64) -> bool {
        let d = point_m - self.center_m;
        (0..3).all(|i| d[i].abs() <= self.half_extent_m[i] + margin_m)
    }
}

/// Settings of the numerical solvers and of the singularity guard.
#[derive(Clone, Debug, PartialEq)]
pub struct SolverSettings {
    /// Newton iterations allowed per forward-kinematics call (the loop's bound).
    pub fk_max_iterations: u32,
    /// Convergence threshold on the largest closure residual (m).
    pub fk_tolerance_m: f64,
    /// Largest Newton step accepted per iteration, translation part (m); longer steps are scaled down.
    pub fk_max_step_m: f64,
    /// Largest Newton step accepted per iteration, rotation part (rad).
    pub fk_max_step_rad: f64,
    /// Newton iterations allowed per chain for chains without a closed-form inverse.
    pub ik_max_iterations: u32,
    /// Convergence threshold of the per-chain Newton inverse (m).
    pub ik_tolerance_m: f64,
    /// Characteristic length L_c that makes translations and rotations comparable in the condition number (m).
    pub characteristic_length_m: f64,
    /// Below this normalised σ_min/σ_max of A or B the configuration counts as near-singular (warning level).
    pub singularity_warn_ratio: f64,
    /// Below this ratio forward kinematics refuses the configuration.
    pub singularity_refuse_ratio: f64,
    /// Largest disagreement between the joints and IK(FK(joints)) before FK reports a different assembly (rad).
    pub assembly_tolerance_rad: f64,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            fk_max_iterations: 12,
            fk_tolerance_m: 1e-13,
            fk_max_step_m: 0.05,
            fk_max_step_rad: 0.5,
            ik_max_iterations: 20,
            ik_tolerance_m: 1e-13,
            characteristic_length_m: 0.055,
            singularity_warn_ratio: 0.05,
            singularity_refuse_ratio: 0.02,
            assembly_tolerance_rad: 1e-6,
        }
    }
}

/// The complete kinematic description of a TAU device.
#[derive(Clone, Debug, PartialEq)]
pub struct Geometry {
    /// The three chains, in thesis order (chain k has joints 2k−1 and 2k, 1-based).
    pub chains: [Chain; CHAINS],
    /// Tool centre point in the platform frame (m).
    pub tcp_in_platform_m: Vector3<f64>,
    /// The operating point: the TCP pose at the workspace centre with the platform level (thesis Table 3).
    pub home: Pose,
    /// The workspace box.
    pub workspace: Workspace,
    /// Solver bounds, tolerances and singularity thresholds.
    pub solver: SolverSettings,
}

impl Geometry {
    /// The default parameter set G0 (note section 5), converted to metres.
    pub fn g0() -> Geometry {
        const MM: f64 = 1e-3;
        let s_radius_m = 55.0 * MM;
        let s_at = |azimuth_deg: f64| {
            let a = azimuth_deg.to_radians();
            Vector3::new(s_radius_m * a.cos(), s_radius_m * a.sin(), 0.0)
        };
        let elbow_chain = |pivot_z_mm: f64, offset_mm: f64, s_azimuth_deg: f64| Chain {
            pivot_z_m: pivot_z_mm * MM,
            pivot_in_revolving_m: Vector3::zeros(),
            arm_axis_in_revolving: Unit::new_normalize(Vector3::new(0.0, -1.0, 0.0)),
            link: Link::Elbow(ElbowLink {
                elbow_in_arm_m: Vector3::new(138.0 * MM, 0.0, 0.0),
                axis_in_arm: Unit::new_normalize(Vector3::new(0.0, 1.0, 0.0)),
                s_in_platform_m: s_at(s_azimuth_deg),
                length_m: 180.0 * MM,
                offset_m: offset_mm * MM,
                branch: ElbowBranch::Negative,
            }),
        };
        let center_m = Vector3::new(143.045_206_389_101_7 * MM, 0.0, 0.0);
        Geometry {
            chains: [
                elbow_chain(150.0, 99.114_720_331_109_98, -60.0),
                elbow_chain(150.0, -99.114_720_331_109_98, 60.0),
                elbow_chain(119.808_316_264_799_09, 0.0, 180.0),
            ],
            tcp_in_platform_m: Vector3::zeros(),
            home: Pose::new(center_m, UnitQuaternion::identity()),
            workspace: Workspace { center_m, half_extent_m: Vector3::repeat(25.0 * MM) },
            solver: SolverSettings::default(),
        }
    }

    /// The joint angles of thesis Table 3 (the operating point of G0), in radians.
    pub fn table3_joints() -> Joints {
        Joints::from_column_slice(&[-49.6425, 0.0, 49.6425, 0.0, 0.0, 24.0]).map(f64::to_radians)
    }
}
