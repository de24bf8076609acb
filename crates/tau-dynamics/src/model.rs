//! The equations of motion of the TAU in platform coordinates: mass matrix, Coriolis/centrifugal term, gravity,
//! friction and the maps from motor torques and from a TCP force to generalized forces.
//!
//! Generalized coordinates: the platform pose x = (p, R); generalized velocities: the platform twist
//! ν = (v, ω), v the velocity of the platform origin and ω the angular velocity, both in the world frame. The
//! active joints follow from closed-form IK, q = IK(x), and their rates from `q̇ = J⁻¹ ν`, `J⁻¹ = −B⁻¹A` (the
//! constraint Jacobians of `tau-kinematics`). With the Lagrange formulation (thesis eq. 2–4), written for the
//! quasi-velocities ν by the principle of virtual power, the model is
//!
//! ```text
//! M(x) ν̇ + h(x, ν) + G(x) = J⁻ᵀ (τ − τ_f(q̇)) + W(x) f
//! M = Σ_k J⁻¹_kᵀ M_k J⁻¹_k + M_P
//! h = Σ_k J⁻¹_kᵀ (h_k − M_k B_k⁻¹ γ_k) + h_P
//! G = Σ_k J⁻¹_kᵀ G_k + G_P,        W f = (f, (R t) × f)
//! ```
//!
//! with, per chain k, the serial 2-DOF arm in (θc, θa): the upper arm and the elbow share of the lower arm as one
//! rigid body (mass m, COM C, inertia I about C), plus the revolving platform's inertia about the column and the
//! reflected rotor inertias (O the arm pivot, w the arm axis, Ω = θ̇c e_z + θ̇a w):
//!
//! ```text
//! M_k = m J_Cᵀ J_C + J_Ωᵀ I_w J_Ω + diag(I_rev + J_rc, J_ra),  J_C = [e_z × C, w × (C − O)], J_Ω = [e_z, w]
//! h_k = m J_Cᵀ C̈_b + J_Ωᵀ (I_w Ω̇_b + Ω × I_w Ω),  Ω̇_b = θ̇c θ̇a e_z × w
//! G_k = m g J_Cᵀ e_z
//! ```
//!
//! and the platform (with the tool and the spherical-joint share of the lower arms) as one rigid body of mass
//! m_P, first moment m_P ρ_c and inertia I_O about the platform origin:
//!
//! ```text
//! M_P = [[m_P I, −m_P [ρ_c]×], [m_P [ρ_c]×, I_O]],  h_P = (m_P ω × (ω × ρ_c), ω × I_O ω),
//! G_P = m_P g (e_z, ρ_c × e_z)
//! ```
//!
//! `q̈ = J⁻¹ ν̇ − B⁻¹ γ`, where γ (the bias of the second derivative of the closure equations) is, with
//! r = S − E, ρ = R s and ṙ = v + ω × ρ − Ė:
//! plane rows `γ = n·(ω×(ω×ρ)) − n·Ë_b + 2 ṙ·ṅ + r·n̈_b`; distance rows (scaled by 1/L as in `tau-kinematics`)
//! `γ = (ṙ·ṙ + r·(ω×(ω×ρ)) − r·Ë_b)/L`.
//!
//! The kinetic energy is `T = ½ νᵀ M ν` and the potential `V = g Σ m_b z_b`; virtual power with the body
//! Jacobians gives the same equations as Lagrange's eq. 4 written in joint coordinates, which the tests check
//! (h against the Christoffel symbols of `M_q = Jᵀ M J`, M against kinetic energy by finite differences).
//!
//! Not here: time integration (`integrate.rs`), equilibrium (`equilibrium.rs`), linearization (`linearize.rs`).

use nalgebra::{Matrix2, Matrix2x6, Matrix3, Matrix3x2, Matrix6, Matrix6x3, Vector2, Vector3, Vector6};
use tau_kinematics::{ArmPlacement, Joints, Kinematics, Link, Pose};

use crate::linalg::cholesky_solve6;
use crate::params::{BodyParams, DynamicsParams, ParamsError};
use crate::so3::skew;
use crate::{DynamicsError, State};

const E_Z: Vector3<f64> = Vector3::new(0.0, 0.0, 1.0);

/// Below this |det B_k| (normalised by the squared size of the block) a chain counts as serially singular.
const SERIAL_SINGULAR_DET: f64 = 1e-12;

/// One closure equation of a chain, as the dynamics needs it.
#[derive(Clone, Copy, Debug)]
enum RowKind {
    /// `r·n_w − c = 0` (the elbow plane), `n` in the arm frame.
    Plane { axis_in_arm: Vector3<f64> },
    /// `(|r|² − L²)/(2L) = 0`.
    Distance { length_m: f64 },
}

#[derive(Clone, Copy, Debug)]
struct ConstraintRow {
    kind: RowKind,
    /// The arm-side point E (elbow centre, rod joint), in the arm frame (m).
    arm_point_m: Vector3<f64>,
    /// The platform-side point S, in the platform frame (m).
    platform_point_m: Vector3<f64>,
}

/// A rigid body's mass properties relative to a reference point of its frame.
#[derive(Clone, Copy, Debug)]
struct Composite {
    mass_kg: f64,
    /// Centre of mass in the body frame (m).
    com_m: Vector3<f64>,
    /// Inertia about the centre of mass, body frame (kg·m²).
    inertia_com_kg_m2: Matrix3<f64>,
}

impl Composite {
    fn empty() -> Composite {
        Composite { mass_kg: 0.0, com_m: Vector3::zeros(), inertia_com_kg_m2: Matrix3::zeros() }
    }

    fn of(body: &BodyParams) -> Composite {
        Composite { mass_kg: body.mass_kg, com_m: body.com_m, inertia_com_kg_m2: body.inertia_kg_m2 }
    }

    /// Adds a body (parallel-axis theorem).
    fn add(self, other: Composite) -> Composite {
        let mass_kg = self.mass_kg + other.mass_kg;
        if mass_kg <= 0.0 {
            return Composite { inertia_com_kg_m2: self.inertia_com_kg_m2 + other.inertia_com_kg_m2, ..self };
        }
        let com_m = (self.com_m * self.mass_kg + other.com_m * other.mass_kg) / mass_kg;
        let shift = |b: &Composite| parallel_axis(b.mass_kg, &(b.com_m - com_m));
        let inertia_com_kg_m2 = self.inertia_com_kg_m2 + shift(&self) + other.inertia_com_kg_m2 + shift(&other);
        Composite { mass_kg, com_m, inertia_com_kg_m2 }
    }

    fn point(mass_kg: f64, at_m: Vector3<f64>) -> Composite {
        Composite { mass_kg, com_m: at_m, inertia_com_kg_m2: Matrix3::zeros() }
    }

    /// Inertia about the frame origin.
    fn inertia_origin_kg_m2(&self) -> Matrix3<f64> {
        self.inertia_com_kg_m2 + parallel_axis(self.mass_kg, &self.com_m)
    }
}

/// `m (|d|² I − d dᵀ)`.
fn parallel_axis(mass_kg: f64, d: &Vector3<f64>) -> Matrix3<f64> {
    (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * mass_kg
}

/// The serial part of one chain.
#[derive(Clone, Copy, Debug)]
struct ChainModel {
    rows: [ConstraintRow; 2],
    /// Both rows use the same arm and platform points (the elbow link): their point kinematics is shared.
    rows_share_points: bool,
    /// Height of the arm pivot on the column (m).
    pivot_z_m: f64,
    /// Arm pivot in the revolving frame (m).
    pivot_in_revolving_m: Vector3<f64>,
    /// Arm joint axis a in the revolving frame; it is also the arm axis in the arm frame (the arm turns about it).
    axis: Vector3<f64>,
    /// `[a]×` and `[a]×²` for Rodrigues' formula.
    axis_skew: Matrix3<f64>,
    axis_skew_sq: Matrix3<f64>,
    /// Upper arm plus the arm-side share of the lower arm.
    arm: Composite,
    /// `I a` and `aᵀ I a` of the arm body (arm frame, about its COM).
    inertia_axis: Vector3<f64>,
    axis_inertia_kg_m2: f64,
    /// Revolving platform about the column axis plus the column motor's reflected rotor (kg·m²).
    column_inertia_kg_m2: f64,
    /// The arm motor's reflected rotor (kg·m²).
    arm_rotor_kg_m2: f64,
}

/// The platform with the tool and the platform-side shares of the lower arms, about the platform origin.
#[derive(Clone, Copy, Debug)]
struct PlatformModel {
    mass_kg: f64,
    /// m·c in the platform frame (kg·m).
    first_moment_kg_m: Vector3<f64>,
    /// Inertia about the platform origin, platform frame (kg·m²).
    inertia_origin_kg_m2: Matrix3<f64>,
}

/// The rigid-body model of a TAU device: a validated geometry and parameter set with the composite bodies
/// precomputed. Every evaluation is allocation-free.
#[derive(Clone, Debug)]
pub struct Dynamics {
    kin: Kinematics,
    params: DynamicsParams,
    chains: [ChainModel; 3],
    platform: PlatformModel,
    viscous_nm_s_per_rad: Vector6<f64>,
    coulomb_nm: Vector6<f64>,
}

/// Everything the equations of motion need at one state, in platform coordinates (see the module docs).
/// Rows and columns of the 6-vectors and 6 × 6 matrices are (v_x, v_y, v_z, ω_x, ω_y, ω_z); force rows are
/// in N, moment rows in N·m.
#[derive(Clone, Copy, Debug)]
pub struct EquationsOfMotion {
    /// Active joint angles q = IK(x) (rad).
    pub joints_rad: Joints,
    /// Active joint rates q̇ = J⁻¹ ν (rad/s).
    pub joint_rates_rad_per_s: Vector6<f64>,
    /// Generalized mass matrix M(x) (kg, kg·m, kg·m²), symmetric positive definite.
    pub mass_matrix: Matrix6<f64>,
    /// Coriolis/centrifugal term h(x, ν) (N, N·m).
    pub coriolis: Vector6<f64>,
    /// Gravity term G(x) = ∂V/∂x (N, N·m).
    pub gravity: Vector6<f64>,
    /// Joint friction torques τ_f(q̇) (N·m, joint space; they enter as `−J⁻ᵀ τ_f`).
    pub friction_nm: Vector6<f64>,
    /// Inverse Jacobian J⁻¹ = −B⁻¹A: platform twist → joint rates. Its transpose maps motor torques to
    /// generalized forces.
    pub inverse_jacobian: Matrix6<f64>,
    /// Map from a force at the TCP (N, world frame) to generalized forces: `W = [I; [R t]×]`.
    pub tcp_force_map: Matrix6x3<f64>,
    /// `−B⁻¹γ`: the joint accelerations at zero platform acceleration, `q̈ = J⁻¹ ν̇ − B⁻¹γ` (rad/s²).
    pub joint_acceleration_bias: Vector6<f64>,
}

/// The static part of the equations of motion at a pose (what holding, gravity compensation and a measured
/// force need), without the mass matrix and the velocity terms: [`Dynamics::statics`].
#[derive(Clone, Copy, Debug)]
pub struct Statics {
    /// Active joint angles q = IK(x) (rad).
    pub joints_rad: Joints,
    /// Gravity term G(x) = ∂V/∂x (N, N·m), as [`EquationsOfMotion::gravity`].
    pub gravity: Vector6<f64>,
    /// Inverse Jacobian J⁻¹, as [`EquationsOfMotion::inverse_jacobian`].
    pub inverse_jacobian: Matrix6<f64>,
    /// Map from a TCP force to generalized forces, as [`EquationsOfMotion::tcp_force_map`].
    pub tcp_force_map: Matrix6x3<f64>,
}

impl EquationsOfMotion {
    /// The generalized force of motor torques (N·m) and a TCP force (N): `J⁻ᵀ τ + W f`.
    pub fn generalized_force(&self, torques_nm: &Vector6<f64>, tcp_force_n: &Vector3<f64>) -> Vector6<f64> {
        self.inverse_jacobian.tr_mul(torques_nm) + self.tcp_force_map * tcp_force_n
    }

    /// Solves `M ν̇ = J⁻ᵀ (τ − τ_f) + W f − h − G` for the twist rate ν̇ = (a, α) (m/s², rad/s²).
    pub fn twist_rate(
        &self,
        torques_nm: &Vector6<f64>,
        tcp_force_n: &Vector3<f64>,
    ) -> Result<Vector6<f64>, DynamicsError> {
        let rhs = self.generalized_force(&(torques_nm - self.friction_nm), tcp_force_n) - self.coriolis - self.gravity;
        let a = cholesky_solve6(&self.mass_matrix, &rhs).ok_or(DynamicsError::MassMatrixNotPositiveDefinite)?;
        if a.iter().all(|x| x.is_finite()) { Ok(a) } else { Err(DynamicsError::NonFinite { what: "acceleration" }) }
    }

    /// Joint accelerations for a twist rate: `q̈ = J⁻¹ ν̇ − B⁻¹γ` (rad/s²).
    pub fn joint_accelerations(&self, twist_rate: &Vector6<f64>) -> Vector6<f64> {
        self.inverse_jacobian * twist_rate + self.joint_acceleration_bias
    }
}

/// Kinetic and potential energy of a state (J).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Energy {
    /// ½ νᵀ M ν (J).
    pub kinetic_j: f64,
    /// Gravitational potential g Σ m_b z_b, zero at z = 0 of the world frame (J).
    pub potential_j: f64,
}

impl Energy {
    /// Kinetic plus potential energy (J).
    pub fn total_j(&self) -> f64 {
        self.kinetic_j + self.potential_j
    }
}

/// Per-chain results of one evaluation.
struct ChainTerms {
    jinv: Matrix2x6<f64>,
    qdot: Vector2<f64>,
    qdd_bias: Vector2<f64>,
    mass: Matrix2<f64>,
    coriolis: Vector2<f64>,
    gravity: Vector2<f64>,
}

/// Kinematics of points and vectors fixed in an upper arm moving at joint rates (θ̇c, θ̇a).
struct ArmMotion<'a> {
    arm: &'a ArmPlacement,
    col_rate: f64,
    /// Ω = θ̇c e_z + θ̇a w.
    omega: Vector3<f64>,
    /// Ȯ = θ̇c e_z × O.
    pivot_velocity: Vector3<f64>,
    /// Ω̇ at zero joint accelerations: θ̇c θ̇a e_z × w.
    omega_dot_bias: Vector3<f64>,
}

impl<'a> ArmMotion<'a> {
    fn new(arm: &'a ArmPlacement, col_rate: f64, arm_rate: f64) -> Self {
        ArmMotion {
            arm,
            col_rate,
            omega: E_Z * col_rate + arm.arm_axis * arm_rate,
            pivot_velocity: E_Z.cross(&arm.pivot_m) * col_rate,
            omega_dot_bias: E_Z.cross(&arm.arm_axis) * (col_rate * arm_rate),
        }
    }

    /// Velocity and bias acceleration (joint accelerations zero) of a world point X fixed in the arm.
    #[inline]
    fn point(&self, x: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let d = x - self.arm.pivot_m;
        let vel = self.pivot_velocity + self.omega.cross(&d);
        let acc = E_Z.cross(&self.pivot_velocity) * self.col_rate
            + self.omega_dot_bias.cross(&d)
            + self.omega.cross(&(vel - self.pivot_velocity));
        (vel, acc)
    }

    /// Rate and bias second derivative of a world vector fixed in the arm.
    #[inline]
    fn vector(&self, n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let rate = self.omega.cross(n);
        (rate, self.omega_dot_bias.cross(n) + self.omega.cross(&rate))
    }
}

/// World position of a point given in the arm frame (`ArmPlacement::point`, inlined here: it sits on the hot path).
#[inline(always)]
fn arm_point(arm: &ArmPlacement, p_in_arm_m: &Vector3<f64>) -> Vector3<f64> {
    arm.pivot_m + arm.arm_rotation * p_in_arm_m
}

/// Derivatives of a world point fixed in the arm by (θc, θa).
#[inline]
fn point_jacobian(arm: &ArmPlacement, x: &Vector3<f64>) -> Matrix3x2<f64> {
    Matrix3x2::from_columns(&[E_Z.cross(x), arm.arm_axis.cross(&(x - arm.pivot_m))])
}

impl Dynamics {
    /// Builds the model of the device with geometry `kin` and parameters `params` (validated here).
    pub fn new(kin: Kinematics, params: DynamicsParams) -> Result<Dynamics, ParamsError> {
        params.validate()?;
        let geometry = kin.geometry();
        let mut platform = Composite::of(&params.platform);
        let mut chains = [ChainModel {
            rows: [ConstraintRow {
                kind: RowKind::Distance { length_m: 1.0 },
                arm_point_m: Vector3::zeros(),
                platform_point_m: Vector3::zeros(),
            }; 2],
            rows_share_points: false,
            pivot_z_m: 0.0,
            pivot_in_revolving_m: Vector3::zeros(),
            axis: Vector3::zeros(),
            axis_skew: Matrix3::zeros(),
            axis_skew_sq: Matrix3::zeros(),
            arm: Composite::empty(),
            inertia_axis: Vector3::zeros(),
            axis_inertia_kg_m2: 0.0,
            column_inertia_kg_m2: 0.0,
            arm_rotor_kg_m2: 0.0,
        }; 3];
        for (k, (chain, cp)) in geometry.chains.iter().zip(&params.chains).enumerate() {
            let rows = match &chain.link {
                Link::Elbow(e) => [
                    ConstraintRow {
                        kind: RowKind::Plane { axis_in_arm: e.axis_in_arm.into_inner() },
                        arm_point_m: e.elbow_in_arm_m,
                        platform_point_m: e.s_in_platform_m,
                    },
                    ConstraintRow {
                        kind: RowKind::Distance { length_m: e.length_m },
                        arm_point_m: e.elbow_in_arm_m,
                        platform_point_m: e.s_in_platform_m,
                    },
                ],
                Link::TwoRods(r) => r.each_ref().map(|rod| ConstraintRow {
                    kind: RowKind::Distance { length_m: rod.length_m },
                    arm_point_m: rod.u_in_arm_m,
                    platform_point_m: rod.s_in_platform_m,
                }),
            };
            // The lower arm's ends: one pair of arm-side and platform-side points (elbow: both rows share it) or
            // two (rods, the lower-arm mass split equally between them).
            let ends: &[ConstraintRow] = match &chain.link {
                Link::Elbow(_) => &rows[1..],
                Link::TwoRods(_) => &rows[..],
            };
            let share = cp.lower_arm_mass_kg / ends.len() as f64;
            let mut arm = Composite::of(&cp.upper_arm);
            for end in ends {
                arm = arm.add(Composite::point(share * cp.lower_arm_elbow_fraction, end.arm_point_m));
                platform =
                    platform.add(Composite::point(share * (1.0 - cp.lower_arm_elbow_fraction), end.platform_point_m));
            }
            let axis = chain.arm_axis_in_revolving.into_inner();
            let axis_skew = skew(&axis);
            let inertia_axis = arm.inertia_com_kg_m2 * axis;
            chains[k] = ChainModel {
                rows,
                rows_share_points: matches!(chain.link, Link::Elbow(_)),
                pivot_z_m: chain.pivot_z_m,
                pivot_in_revolving_m: chain.pivot_in_revolving_m,
                axis,
                axis_skew,
                axis_skew_sq: axis_skew * axis_skew,
                arm,
                inertia_axis,
                axis_inertia_kg_m2: axis.dot(&inertia_axis),
                column_inertia_kg_m2: cp.revolving_inertia_kg_m2 + params.joints[2 * k].rotor_inertia_kg_m2,
                arm_rotor_kg_m2: params.joints[2 * k + 1].rotor_inertia_kg_m2,
            };
        }
        let platform = PlatformModel {
            mass_kg: platform.mass_kg,
            first_moment_kg_m: platform.com_m * platform.mass_kg,
            inertia_origin_kg_m2: platform.inertia_origin_kg_m2(),
        };
        let viscous_nm_s_per_rad = Vector6::from_fn(|j, _| params.joints[j].viscous_nm_s_per_rad);
        let coulomb_nm = Vector6::from_fn(|j, _| params.joints[j].coulomb_nm);
        Ok(Dynamics { kin, params, chains, platform, viscous_nm_s_per_rad, coulomb_nm })
    }

    /// The kinematics this model was built on.
    pub fn kinematics(&self) -> &Kinematics {
        &self.kin
    }

    /// The parameters this model was built from.
    pub fn params(&self) -> &DynamicsParams {
        &self.params
    }

    /// The platform-origin pose of a TCP pose (the kinematics crate speaks in TCP poses).
    pub fn platform_pose(&self, tcp: &Pose) -> Pose {
        Pose::new(tcp.position_m - tcp.orientation * self.kin.geometry().tcp_in_platform_m, tcp.orientation)
    }

    /// The TCP pose of a platform-origin pose.
    pub fn tcp_pose(&self, platform: &Pose) -> Pose {
        Pose::new(
            platform.position_m + platform.orientation * self.kin.geometry().tcp_in_platform_m,
            platform.orientation,
        )
    }

    /// The operating point (thesis Table 3) as a platform-origin pose.
    pub fn home(&self) -> Pose {
        self.platform_pose(&self.kin.geometry().home)
    }

    /// Joint angles at a platform pose, by the kinematics' inverse (closed form for G0).
    pub fn joints(&self, platform: &Pose) -> Result<Joints, DynamicsError> {
        let tcp = self.tcp_pose(platform);
        self.kin.inverse(&tcp, &self.kin.home_joints()).map_err(DynamicsError::OutOfReach)
    }

    /// Joint angles and rates (q, q̇) of a state.
    pub fn joint_state(&self, state: &State) -> Result<(Joints, Vector6<f64>), DynamicsError> {
        if !state.twist.iter().all(|x| x.is_finite()) {
            return Err(DynamicsError::NonFinite { what: "state" });
        }
        let q = self.joints(&state.platform)?;
        let rot = *state.platform.orientation.to_rotation_matrix().matrix();
        let jinv = self.chain_jacobians(&state.platform.position_m, &rot, &self.arm_placements(&q))?;
        Ok((q, jinv * state.twist))
    }

    /// The state with joint angles `q` and rates `qdot`, by forward kinematics seeded at the TCP pose `seed`
    /// (use the previous pose, or the geometry's home).
    pub fn state_from_joints(&self, q: &Joints, qdot: &Vector6<f64>, seed: &Pose) -> Result<State, DynamicsError> {
        let fk = self.kin.forward(q, seed).map_err(DynamicsError::Forward)?;
        let platform = self.platform_pose(&fk.tcp);
        let rot = *platform.orientation.to_rotation_matrix().matrix();
        let jac = self.chain_jacobians(&platform.position_m, &rot, &self.arm_placements(q))?;
        let lu = jac.lu();
        let twist = lu.solve(qdot).ok_or(DynamicsError::ParallelSingular)?;
        Ok(State { platform, twist })
    }

    /// Where the three upper arms are for joints `q` (what `Kinematics::arm_placements` gives, by Rodrigues'
    /// formula with precomputed axis matrices).
    fn arm_placements(&self, q: &Joints) -> [ArmPlacement; 3] {
        std::array::from_fn(|k| {
            let ch = &self.chains[k];
            let (s, c) = q[2 * k].sin_cos();
            let (sa, ca) = q[2 * k + 1].sin_cos();
            let local = Matrix3::identity() + ch.axis_skew * sa + ch.axis_skew_sq * (1.0 - ca);
            let rz = |v: &Vector3<f64>| Vector3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z);
            let mut arm_rotation = local;
            for col in 0..3 {
                let rotated = rz(&Vector3::new(local[(0, col)], local[(1, col)], local[(2, col)]));
                arm_rotation.set_column(col, &rotated);
            }
            ArmPlacement {
                pivot_m: Vector3::new(0.0, 0.0, ch.pivot_z_m) + rz(&ch.pivot_in_revolving_m),
                arm_axis: rz(&ch.axis),
                arm_rotation,
            }
        })
    }

    /// J⁻¹ = −B⁻¹A at a configuration.
    fn chain_jacobians(
        &self,
        p: &Vector3<f64>,
        rot: &Matrix3<f64>,
        arms: &[ArmPlacement; 3],
    ) -> Result<Matrix6<f64>, DynamicsError> {
        let mut jinv = Matrix6::zeros();
        for (k, (chain, arm)) in self.chains.iter().zip(arms).enumerate() {
            let (a, b, _) = constraint_rows(chain, arm, p, rot);
            let b_inv = invert_block(&b).ok_or(DynamicsError::SerialSingular { chain: k + 1 })?;
            jinv.fixed_rows_mut::<2>(2 * k).copy_from(&(-(b_inv * a)));
        }
        Ok(jinv)
    }

    /// The map from a TCP force (N, world frame) to generalized forces at a platform pose: `W = [I; [R t]×]`.
    fn tcp_force_map(&self, platform: &Pose) -> Matrix6x3<f64> {
        let lever = platform.orientation * self.kin.geometry().tcp_in_platform_m;
        let mut w = Matrix6x3::zeros();
        w.fixed_view_mut::<3, 3>(0, 0).fill_diagonal(1.0);
        w.fixed_view_mut::<3, 3>(3, 0).copy_from(&skew(&lever));
        w
    }

    /// The static terms at a platform pose (G, J⁻¹, the TCP force map): the same numbers as
    /// [`Dynamics::equations_of_motion`] at rest, computed without the mass matrix and the velocity terms.
    pub fn statics(&self, platform: &Pose) -> Result<Statics, DynamicsError> {
        if !platform.position_m.iter().all(|x| x.is_finite()) {
            return Err(DynamicsError::NonFinite { what: "state" });
        }
        let q = self.joints(platform)?;
        let rot = *platform.orientation.to_rotation_matrix().matrix();
        let p = platform.position_m;
        let arms = self.arm_placements(&q);
        let g = self.params.gravity_m_per_s2;
        let mut out = Statics {
            joints_rad: q,
            gravity: Vector6::zeros(),
            inverse_jacobian: Matrix6::zeros(),
            tcp_force_map: Matrix6x3::zeros(),
        };
        for (k, (chain, arm)) in self.chains.iter().zip(&arms).enumerate() {
            let (a, b, _) = constraint_rows(chain, arm, &p, &rot);
            let jinv = -(invert_block(&b).ok_or(DynamicsError::SerialSingular { chain: k + 1 })? * a);
            out.gravity += jinv.tr_mul(&arm_gravity(chain, arm, g));
            out.inverse_jacobian.fixed_rows_mut::<2>(2 * k).copy_from(&jinv);
        }
        let pl = &self.platform;
        let g_m = (rot * pl.first_moment_kg_m).cross(&E_Z) * g;
        for i in 0..3 {
            out.gravity[3 + i] += g_m[i];
        }
        out.gravity[2] += pl.mass_kg * g;
        out.tcp_force_map = self.tcp_force_map(platform);
        Ok(out)
    }

    /// Evaluates the equations of motion at `state` (M, h, G, friction, maps). About 1 µs (see the bench).
    pub fn equations_of_motion(&self, state: &State) -> Result<EquationsOfMotion, DynamicsError> {
        let nu = &state.twist;
        if !nu.iter().all(|x| x.is_finite()) || !state.platform.position_m.iter().all(|x| x.is_finite()) {
            return Err(DynamicsError::NonFinite { what: "state" });
        }
        let q = self.joints(&state.platform)?;
        let rot = *state.platform.orientation.to_rotation_matrix().matrix();
        let p = state.platform.position_m;
        let arms = self.arm_placements(&q);
        let v = nu.fixed_rows::<3>(0).into_owned();
        let w = nu.fixed_rows::<3>(3).into_owned();
        let g = self.params.gravity_m_per_s2;

        let mut out = EquationsOfMotion {
            joints_rad: q,
            joint_rates_rad_per_s: Vector6::zeros(),
            mass_matrix: Matrix6::zeros(),
            coriolis: Vector6::zeros(),
            gravity: Vector6::zeros(),
            friction_nm: Vector6::zeros(),
            inverse_jacobian: Matrix6::zeros(),
            tcp_force_map: Matrix6x3::zeros(),
            joint_acceleration_bias: Vector6::zeros(),
        };
        for (k, (chain, arm)) in self.chains.iter().zip(&arms).enumerate() {
            let t = chain_terms(chain, arm, &p, &rot, nu, &v, &w, g)
                .ok_or(DynamicsError::SerialSingular { chain: k + 1 })?;
            add_congruence_upper(&mut out.mass_matrix, &t.jinv, &t.mass);
            out.coriolis += t.jinv.tr_mul(&(t.coriolis + t.mass * t.qdd_bias));
            out.gravity += t.jinv.tr_mul(&t.gravity);
            out.inverse_jacobian.fixed_rows_mut::<2>(2 * k).copy_from(&t.jinv);
            out.joint_rates_rad_per_s.fixed_rows_mut::<2>(2 * k).copy_from(&t.qdot);
            out.joint_acceleration_bias.fixed_rows_mut::<2>(2 * k).copy_from(&t.qdd_bias);
        }

        // The platform body.
        let pl = &self.platform;
        let mc = rot * pl.first_moment_kg_m;
        let i_o = rot * pl.inertia_origin_kg_m2 * rot.transpose();
        let mc_x = skew(&mc);
        let mut m_p = Matrix6::zeros();
        m_p.fixed_view_mut::<3, 3>(0, 0).fill_diagonal(pl.mass_kg);
        m_p.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-mc_x));
        m_p.fixed_view_mut::<3, 3>(3, 0).copy_from(&mc_x);
        m_p.fixed_view_mut::<3, 3>(3, 3).copy_from(&i_o);
        out.mass_matrix += m_p;
        // The chains filled the upper triangle only: mirror it (this also makes M exactly symmetric).
        for c in 0..6 {
            for r in c + 1..6 {
                out.mass_matrix[(r, c)] = out.mass_matrix[(c, r)];
            }
        }
        let h_f = w.cross(&w.cross(&mc));
        let h_m = w.cross(&(i_o * w));
        let g_m = mc.cross(&E_Z) * g;
        for i in 0..3 {
            out.coriolis[i] += h_f[i];
            out.coriolis[3 + i] += h_m[i];
            out.gravity[3 + i] += g_m[i];
        }
        out.gravity[2] += pl.mass_kg * g;

        out.tcp_force_map = self.tcp_force_map(&state.platform);

        out.friction_nm = self.friction(&out.joint_rates_rad_per_s);
        Ok(out)
    }

    /// Joint friction torques at joint rates `qdot` (N·m): viscous plus smoothed Coulomb.
    pub fn friction(&self, qdot: &Vector6<f64>) -> Vector6<f64> {
        let vs = self.params.coulomb_smoothing_rad_per_s;
        Vector6::from_fn(|j, _| {
            let c = self.coulomb_nm[j];
            self.viscous_nm_s_per_rad[j] * qdot[j] + if c > 0.0 { c * (qdot[j] / vs).tanh() } else { 0.0 }
        })
    }

    /// The twist rate ν̇ = (a, α) (m/s², rad/s²) under motor torques (N·m) and a TCP force (N, world frame).
    pub fn accelerations(
        &self,
        state: &State,
        torques_nm: &Vector6<f64>,
        tcp_force_n: &Vector3<f64>,
    ) -> Result<Vector6<f64>, DynamicsError> {
        self.equations_of_motion(state)?.twist_rate(torques_nm, tcp_force_n)
    }

    /// The joint accelerations q̈ (rad/s²) under motor torques and a TCP force.
    pub fn joint_accelerations(
        &self,
        state: &State,
        torques_nm: &Vector6<f64>,
        tcp_force_n: &Vector3<f64>,
    ) -> Result<Vector6<f64>, DynamicsError> {
        let eom = self.equations_of_motion(state)?;
        Ok(eom.joint_accelerations(&eom.twist_rate(torques_nm, tcp_force_n)?))
    }

    /// The generalized mass matrix M(x) at a platform pose (platform coordinates, see [`EquationsOfMotion`]).
    pub fn mass_matrix(&self, platform: &Pose) -> Result<Matrix6<f64>, DynamicsError> {
        Ok(self.equations_of_motion(&State::at_rest(*platform))?.mass_matrix)
    }

    /// The joint-space mass matrix `M_q = Jᵀ M J` (kg·m²), J = (J⁻¹)⁻¹ the forward Jacobian, at a platform pose:
    /// the kinetic energy is ½ q̇ᵀ M_q q̇.
    pub fn joint_mass_matrix(&self, platform: &Pose) -> Result<Matrix6<f64>, DynamicsError> {
        let eom = self.equations_of_motion(&State::at_rest(*platform))?;
        let j = eom.inverse_jacobian.try_inverse().ok_or(DynamicsError::ParallelSingular)?;
        let m = j.tr_mul(&(eom.mass_matrix * j));
        Ok((m + m.transpose()) * 0.5)
    }

    /// The gravity term G(x) = ∂V/∂x in platform coordinates (N, N·m).
    pub fn gravity_wrench(&self, platform: &Pose) -> Result<Vector6<f64>, DynamicsError> {
        Ok(self.statics(platform)?.gravity)
    }

    /// The gravity torques ∂V/∂q in joint space (N·m), i.e. `Jᵀ G`: the motor torques that hold the device still
    /// against gravity (Table 4's quantity).
    pub fn gravity_torques(&self, platform: &Pose) -> Result<Vector6<f64>, DynamicsError> {
        let s = self.statics(platform)?;
        // J⁻ᵀ τ = G.
        s.inverse_jacobian.transpose().lu().solve(&s.gravity).ok_or(DynamicsError::ParallelSingular)
    }

    /// Kinetic and potential energy of a state.
    pub fn energy(&self, state: &State) -> Result<Energy, DynamicsError> {
        let eom = self.equations_of_motion(state)?;
        let kinetic_j = 0.5 * state.twist.dot(&(eom.mass_matrix * state.twist));
        let g = self.params.gravity_m_per_s2;
        let arms = self.arm_placements(&eom.joints_rad);
        let mut potential_j = 0.0;
        for (chain, arm) in self.chains.iter().zip(&arms) {
            potential_j += g * chain.arm.mass_kg * arm_point(arm, &chain.arm.com_m).z;
        }
        let pl = &self.platform;
        potential_j +=
            g * (pl.mass_kg * state.platform.position_m.z + (state.platform.orientation * pl.first_moment_kg_m).z);
        Ok(Energy { kinetic_j, potential_j })
    }
}

/// Per-row geometry at a configuration: arm point E, lever ρ = R s, r = S − E, elbow axis n_w (zero for
/// distance rows).
type RowGeometry = (Vector3<f64>, Vector3<f64>, Vector3<f64>, Vector3<f64>);

/// The two rows of A and the 2 × 2 block of B of a chain (the formulas of `tau-kinematics`), with the per-row
/// geometry that γ needs.
#[inline(always)]
fn constraint_rows(
    chain: &ChainModel,
    arm: &ArmPlacement,
    p: &Vector3<f64>,
    rot: &Matrix3<f64>,
) -> (Matrix2x6<f64>, Matrix2<f64>, [RowGeometry; 2]) {
    let mut a = Matrix2x6::zeros();
    let mut b = Matrix2::zeros();
    let mut geo = [(Vector3::zeros(), Vector3::zeros(), Vector3::zeros(), Vector3::zeros()); 2];
    let points = |row: &ConstraintRow| {
        let e = arm_point(arm, &row.arm_point_m);
        let de = point_jacobian(arm, &e);
        let rho = rot * row.platform_point_m;
        (e, de, rho, p + rho - e)
    };
    let first = points(&chain.rows[0]);
    for (i, row) in chain.rows.iter().enumerate() {
        let (e, de, rho, r) = if i == 0 || chain.rows_share_points { first } else { points(row) };
        match row.kind {
            RowKind::Plane { axis_in_arm } => {
                let n = arm.arm_rotation * axis_in_arm;
                set_row(&mut a, i, &n, &rho.cross(&n));
                b[(i, 0)] = -n.dot(&de.column(0)) + r.dot(&E_Z.cross(&n));
                b[(i, 1)] = -n.dot(&de.column(1)) + r.dot(&arm.arm_axis.cross(&n));
                geo[i] = (e, rho, r, n);
            }
            RowKind::Distance { length_m } => {
                let inv_l = 1.0 / length_m;
                set_row(&mut a, i, &(r * inv_l), &(rho.cross(&r) * inv_l));
                b[(i, 0)] = -r.dot(&de.column(0)) * inv_l;
                b[(i, 1)] = -r.dot(&de.column(1)) * inv_l;
                geo[i] = (e, rho, r, Vector3::zeros());
            }
        }
    }
    (a, b, geo)
}

/// Adds `jᵀ k j` to the upper triangle of `m` (k symmetric 2 × 2).
#[inline]
fn add_congruence_upper(m: &mut Matrix6<f64>, j: &Matrix2x6<f64>, k: &Matrix2<f64>) {
    let t = k * j;
    for c in 0..6 {
        for r in 0..=c {
            m[(r, c)] += j[(0, r)] * t[(0, c)] + j[(1, r)] * t[(1, c)];
        }
    }
}

#[inline]
fn set_row(a: &mut Matrix2x6<f64>, i: usize, lin: &Vector3<f64>, ang: &Vector3<f64>) {
    for c in 0..3 {
        a[(i, c)] = lin[c];
        a[(i, 3 + c)] = ang[c];
    }
}

/// Inverse of a 2 × 2 block, `None` when it is singular relative to its size.
#[inline]
fn invert_block(b: &Matrix2<f64>) -> Option<Matrix2<f64>> {
    let det = b[(0, 0)] * b[(1, 1)] - b[(0, 1)] * b[(1, 0)];
    let size = b.norm_squared();
    // Also refuses NaN.
    (det.abs() > SERIAL_SINGULAR_DET * size).then(|| Matrix2::new(b[(1, 1)], -b[(0, 1)], -b[(1, 0)], b[(0, 0)]) / det)
}

/// The serial arm and the constraint terms of one chain. `None` at a serial singularity.
#[inline(always)]
fn chain_terms(
    chain: &ChainModel,
    arm: &ArmPlacement,
    p: &Vector3<f64>,
    rot: &Matrix3<f64>,
    nu: &Vector6<f64>,
    v: &Vector3<f64>,
    w: &Vector3<f64>,
    g: f64,
) -> Option<ChainTerms> {
    let (a, b, geo) = constraint_rows(chain, arm, p, rot);
    let b_inv = invert_block(&b)?;
    let jinv = -(b_inv * a);
    let qdot = jinv * nu;
    let motion = ArmMotion::new(arm, qdot.x, qdot.y);

    // γ: the second derivative of the closure equations at zero accelerations.
    let mut gamma = Vector2::zeros();
    // Relative velocity ṙ and the bias of r̈ (without the arm's share) of a row's point pair.
    let point_rates = |e: &Vector3<f64>, rho: &Vector3<f64>| {
        let (e_dot, e_acc) = motion.point(e);
        let w_rho = w.cross(rho);
        (v + w_rho - e_dot, w.cross(&w_rho) - e_acc)
    };
    let first = point_rates(&geo[0].0, &geo[0].1);
    for (i, row) in chain.rows.iter().enumerate() {
        let (_, rho, r, n) = &geo[i];
        let (r_dot, r_acc) = if i == 0 || chain.rows_share_points { first } else { point_rates(&geo[i].0, rho) };
        gamma[i] = match row.kind {
            RowKind::Plane { .. } => {
                let (n_dot, n_acc) = motion.vector(n);
                n.dot(&r_acc) + 2.0 * r_dot.dot(&n_dot) + r.dot(&n_acc)
            }
            RowKind::Distance { length_m } => (r_dot.norm_squared() + r.dot(&r_acc)) / length_m,
        };
    }
    let qdd_bias = -(b_inv * gamma);

    // The serial arm body.
    let body = &chain.arm;
    let c = arm_point(arm, &body.com_m);
    let jc = point_jacobian(arm, &c);
    // Rotational terms in the arm frame: e_z and the arm axis there are Raᵀ e_z (the third row of Ra) and a.
    let ra = &arm.arm_rotation;
    let ez_b = Vector3::new(ra[(2, 0)], ra[(2, 1)], ra[(2, 2)]);
    let a_b = &chain.axis;
    let i = &body.inertia_com_kg_m2;
    let i_ez = i * ez_b;
    let i_a = &chain.inertia_axis;
    let (col_rate, arm_rate) = (qdot.x, qdot.y);
    let omega_b = ez_b * col_rate + a_b * arm_rate;
    let i_omega = i_ez * col_rate + i_a * arm_rate;
    let spin = i * ez_b.cross(a_b) * (col_rate * arm_rate) + omega_b.cross(&i_omega);
    let m_ca = ez_b.dot(i_a);
    let mut mass = jc.tr_mul(&jc) * body.mass_kg + Matrix2::new(ez_b.dot(&i_ez), m_ca, m_ca, chain.axis_inertia_kg_m2);
    mass[(0, 0)] += chain.column_inertia_kg_m2;
    mass[(1, 1)] += chain.arm_rotor_kg_m2;
    let (_, c_acc) = motion.point(&c);
    let coriolis = jc.tr_mul(&c_acc) * body.mass_kg + Vector2::new(ez_b.dot(&spin), a_b.dot(&spin));
    let gravity = Vector2::new(jc[(2, 0)], jc[(2, 1)]) * (body.mass_kg * g);
    Some(ChainTerms { jinv, qdot, qdd_bias, mass, coriolis, gravity })
}

/// The gravity torques of a chain's serial arm on its two joints (N·m): `J_cᵀ m g e_z`, as in [`chain_terms`].
#[inline(always)]
fn arm_gravity(chain: &ChainModel, arm: &ArmPlacement, g: f64) -> Vector2<f64> {
    let body = &chain.arm;
    let jc = point_jacobian(arm, &arm_point(arm, &body.com_m));
    Vector2::new(jc[(2, 0)], jc[(2, 1)]) * (body.mass_kg * g)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tau_kinematics::Geometry;

    /// The static evaluation gives the numbers of the full one (at rest or moving: G and J⁻¹ do not depend on
    /// the twist), bit for bit, at poses across the workspace.
    #[test]
    fn statics_are_the_full_equations_static_terms() {
        let kin = Kinematics::new(Geometry::g0()).expect("G0");
        let model = Dynamics::new(kin.clone(), DynamicsParams::default()).expect("defaults");
        let home = kin.geometry().home;
        for (d, rpy) in [
            ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
            ([0.02, -0.02, 0.015], [0.1, -0.05, 0.2]),
            ([-0.025, 0.02, -0.02], [-0.2, 0.15, -0.1]),
        ] {
            let tcp = Pose::from_rpy(home.position_m + Vector3::from(d), Vector3::from(rpy));
            let platform = model.platform_pose(&tcp);
            let s = model.statics(&platform).expect("reachable");
            let moving = State { platform, twist: Vector6::new(0.05, -0.04, 0.03, 0.2, -0.1, 0.15) };
            let eom = model.equations_of_motion(&moving).expect("reachable");
            assert_eq!(s.joints_rad, eom.joints_rad);
            assert_eq!(s.gravity, eom.gravity, "at {d:?}");
            assert_eq!(s.inverse_jacobian, eom.inverse_jacobian);
            assert_eq!(s.tcp_force_map, eom.tcp_force_map);
            assert!(s.gravity.amax() > 0.1, "a gravity worth comparing: {}", s.gravity);
        }
    }

    #[test]
    fn constraint_jacobians_match_the_kinematics_crate() {
        let kin = Kinematics::new(Geometry::g0()).expect("G0");
        let model = Dynamics::new(kin.clone(), DynamicsParams::default()).expect("defaults");
        let tcp = Pose::from_rpy(
            kin.geometry().home.position_m + Vector3::new(0.01, -0.02, 0.015),
            Vector3::new(0.1, -0.05, 0.2),
        );
        let q = kin.inverse(&tcp, &kin.home_joints()).expect("reachable");
        let jac = kin.jacobians(&tcp, &q);
        let rot = *tcp.orientation.to_rotation_matrix().matrix();
        let arms = kin.arm_placements(&q);
        for (k, chain) in model.chains.iter().enumerate() {
            let (a, b, _) = constraint_rows(chain, &arms[k], &tcp.position_m, &rot);
            let da = (a - jac.a.fixed_rows::<2>(2 * k)).amax();
            let db = (b - jac.b.fixed_view::<2, 2>(2 * k, 2 * k)).amax();
            assert!(da < 1e-14 && db < 1e-14, "chain {k}: {da:e} {db:e}");
        }
        let jinv = model.chain_jacobians(&tcp.position_m, &rot, &arms).expect("regular");
        let reference = jac.inverse_platform().expect("regular");
        assert!((jinv - reference).amax() < 1e-12);
    }

    #[test]
    fn arm_placements_match_the_kinematics_crate() {
        let kin = Kinematics::new(Geometry::g0()).expect("G0");
        let model = Dynamics::new(kin.clone(), DynamicsParams::default()).expect("defaults");
        let q = Joints::from_column_slice(&[-0.7, 0.2, 0.9, -0.3, 0.1, 0.5]);
        let ours = model.arm_placements(&q);
        let theirs = kin.arm_placements(&q);
        for k in 0..3 {
            assert!((ours[k].pivot_m - theirs[k].pivot_m).amax() < 1e-15);
            assert!((ours[k].arm_axis - theirs[k].arm_axis).amax() < 1e-15);
            assert!((ours[k].arm_rotation - theirs[k].arm_rotation).amax() < 1e-15);
        }
    }

    #[test]
    fn composite_keeps_mass_com_and_origin_inertia() {
        let a = Composite::point(1.0, Vector3::new(1.0, 0.0, 0.0));
        let b = Composite::point(3.0, Vector3::new(-1.0, 2.0, 0.0));
        let c = a.add(b);
        assert!((c.com_m - Vector3::new(-0.5, 1.5, 0.0)).amax() < 1e-15);
        let direct = parallel_axis(1.0, &a.com_m) + parallel_axis(3.0, &b.com_m);
        assert!((c.inertia_origin_kg_m2() - direct).amax() < 1e-14);
    }
}
