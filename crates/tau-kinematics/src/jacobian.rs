//! The analytic Jacobians of the closure equations Φ(x, q) = 0 and the measures of distance to singularity.
//!
//! Differentiating Φ with the platform twist ẋ = (v, ω) of the platform origin gives `A ẋ + B q̇ = 0`, hence
//! the forward Jacobian `ẋ = −A⁻¹ B q̇` and the inverse `q̇ = −B⁻¹ A ẋ`. B is block diagonal (each chain's
//! equations depend on its own two joints only). The TCP twist (v_tcp, ω) relates to the platform-origin twist
//! by `v = v_tcp + [R t]× ω` with `t` the TCP in the platform frame.
//!
//! Not here: the Newton iteration that uses A (`fk.rs`).

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

use crate::chain::{ArmPlacement, equations};
use crate::{Joints, Kinematics, Pose};

/// Which singularity a configuration is close to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SingularityKind {
    /// det A → 0: the platform can move with the motors locked (forward, or parallel, singularity).
    Parallel,
    /// det B → 0: a motor loses its influence on the platform (inverse, or serial, singularity).
    Serial,
}

impl std::fmt::Display for SingularityKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            SingularityKind::Parallel => "parallel (platform uncontrolled, det A → 0)",
            SingularityKind::Serial => "serial (a motor loses influence, det B → 0)",
        })
    }
}

/// Constraint Jacobians and derived quantities at one configuration.
#[derive(Clone, Copy, Debug)]
pub struct Jacobians {
    /// Closure residuals Φ (m), two per chain.
    pub residual_m: Vector6<f64>,
    /// ∂Φ/∂x for the platform-origin twist (v, ω).
    pub a: Matrix6<f64>,
    /// ∂Φ/∂q (block diagonal, 2 × 2 per chain).
    pub b: Matrix6<f64>,
}

impl Jacobians {
    /// Forward Jacobian of the platform origin, `ẋ = −A⁻¹ B q̇`, or `None` at a parallel singularity.
    pub fn forward_platform(&self) -> Option<Matrix6<f64>> {
        self.a.lu().solve(&(-self.b))
    }

    /// The transfer matrix platform-origin twist → TCP twist for a lever `R t` (m): `[[I, −[R t]×], [0, I]]`;
    /// its inverse is the same with `+[R t]×`.
    pub fn lever_transfer(lever_m: &Vector3<f64>, sign: f64) -> Matrix6<f64> {
        let mut t = Matrix6::identity();
        t.fixed_view_mut::<3, 3>(0, 3).copy_from(&(skew(lever_m) * (-sign)));
        t
    }

    /// Inverse Jacobian of the platform origin, `q̇ = −B⁻¹ A ẋ`, or `None` at a serial singularity.
    /// Solved block by block (B is block diagonal).
    pub fn inverse_platform(&self) -> Option<Matrix6<f64>> {
        let mut out = Matrix6::zeros();
        for k in 0..3 {
            let block = self.b.fixed_view::<2, 2>(2 * k, 2 * k).into_owned();
            let inv = block.try_inverse()?;
            let rows = self.a.fixed_rows::<2>(2 * k);
            out.fixed_rows_mut::<2>(2 * k).copy_from(&(-(inv * rows)));
        }
        Some(out)
    }

    /// Distance to a parallel singularity: 1/κ_F of the normalised A (distance rows are already scaled by 1/L;
    /// rotational columns are divided by `characteristic_length_m`), given `a_inverse` = A⁻¹. A lower bound of the
    /// normalised σ_min/σ_max (which is at most 6 times larger); 0 is singular. Cheap enough for every cycle.
    pub fn parallel_ratio(&self, a_inverse: &Matrix6<f64>, characteristic_length_m: f64) -> f64 {
        let mut a = self.a;
        for mut col in a.fixed_columns_mut::<3>(3).column_iter_mut() {
            col /= characteristic_length_m;
        }
        let mut a_inv = *a_inverse;
        for mut row in a_inv.fixed_rows_mut::<3>(3).row_iter_mut() {
            row *= characteristic_length_m;
        }
        frobenius_ratio(&a, &a_inv)
    }

    /// Distance to a serial singularity: the exact σ_min/σ_max of B (block diagonal, so in closed form), each
    /// chain's entries divided by its upper-arm length `upper_arm_m[k]`; 0 is singular.
    pub fn serial_ratio(&self, upper_arm_m: &[f64; 3]) -> f64 {
        let (mut lo, mut hi) = (f64::INFINITY, 0.0_f64);
        for (k, l) in upper_arm_m.iter().enumerate() {
            let block = self.b.fixed_view::<2, 2>(2 * k, 2 * k) / *l;
            let (s_min, s_max) = singular_values_2x2(block[(0, 0)], block[(0, 1)], block[(1, 0)], block[(1, 1)]);
            lo = lo.min(s_min);
            hi = hi.max(s_max);
        }
        if hi > 0.0 { lo / hi } else { 0.0 }
    }
}

/// Condition number κ₂ = σ_max/σ_min of a forward TCP Jacobian with its translational rows divided by the
/// characteristic length (the isotropy measure of the note, section 4.3), by a full SVD. Infinite at a
/// singularity. About 3 µs: the loop does not call it (it publishes the Jacobian; the non-real-time side
/// computes this).
pub fn condition_number(forward_tcp: &Matrix6<f64>, characteristic_length_m: f64) -> f64 {
    let mut j = *forward_tcp;
    for mut row in j.fixed_rows_mut::<3>(0).row_iter_mut() {
        row /= characteristic_length_m;
    }
    let sv = j.singular_values();
    let (lo, hi) = (sv.min(), sv.max());
    if lo > 0.0 { hi / lo } else { f64::INFINITY }
}

/// 1/κ_F = 1/(‖M‖_F ‖M⁻¹‖_F): a cheap lower bound of σ_min/σ_max, within a factor n = 6 of it
/// (σ_min/σ_max ∈ [1/κ_F, 6/κ_F]). A guard on it is conservative.
fn frobenius_ratio(m: &Matrix6<f64>, m_inverse: &Matrix6<f64>) -> f64 {
    let product = m.norm() * m_inverse.norm();
    if product.is_finite() && product > 0.0 { (1.0 / product).min(1.0) } else { 0.0 }
}

/// Singular values (min, max) of [[a, b], [c, d]] in closed form.
fn singular_values_2x2(a: f64, b: f64, c: f64, d: f64) -> (f64, f64) {
    let s1 = a * a + b * b + c * c + d * d;
    let det = a * d - b * c;
    let disc = (s1 * s1 - 4.0 * det * det).max(0.0).sqrt();
    let hi = ((s1 + disc) * 0.5).sqrt();
    let lo = if hi > 0.0 { det.abs() / hi } else { 0.0 };
    (lo, hi)
}

/// `[v]×`, the cross-product matrix.
fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

impl Kinematics {
    /// Constraint Jacobians at platform origin `p_m`, rotation `rot` and joints `q`.
    pub(crate) fn jacobians_at(&self, p_m: &Vector3<f64>, rot: &Matrix3<f64>, q: &Joints) -> Jacobians {
        self.jacobians_with_arms::<true>(&self.arm_placements(q), p_m, rot)
    }

    /// Where the three arms are for joints `q`.
    pub fn arm_placements(&self, q: &Joints) -> [ArmPlacement; 3] {
        let c = &self.geometry.chains;
        [0, 1, 2].map(|k| ArmPlacement::new(&c[k], q[2 * k], q[2 * k + 1]))
    }

    /// Constraint Jacobians with the arms already placed; B is left zero unless `WITH_B`.
    pub(crate) fn jacobians_with_arms<const WITH_B: bool>(
        &self,
        arms: &[ArmPlacement; 3],
        p_m: &Vector3<f64>,
        rot: &Matrix3<f64>,
    ) -> Jacobians {
        let mut out = Jacobians { residual_m: Vector6::zeros(), a: Matrix6::zeros(), b: Matrix6::zeros() };
        for (k, (chain, arm)) in self.geometry.chains.iter().zip(arms).enumerate() {
            let eq = equations::<WITH_B>(chain, arm, p_m, rot);
            for i in 0..2 {
                let row = 2 * k + i;
                out.residual_m[row] = eq.residual_m[i];
                for c in 0..6 {
                    out.a[(row, c)] = eq.a_rows[i][c];
                }
                out.b[(row, 2 * k)] = eq.b_block[(i, 0)];
                out.b[(row, 2 * k + 1)] = eq.b_block[(i, 1)];
            }
        }
        out
    }

    /// Constraint Jacobians at a TCP pose and joint angles (which should satisfy the closure equations:
    /// see [`Jacobians::residual_m`]).
    pub fn jacobians(&self, tcp: &Pose, q: &Joints) -> Jacobians {
        let rot = *tcp.orientation.to_rotation_matrix().matrix();
        self.jacobians_at(&self.platform_origin(tcp), &rot, q)
    }

    /// Platform-origin twist → TCP twist (`sign` = 1) or back (`sign` = −1).
    pub(crate) fn tcp_transfer(&self, tcp: &Pose, sign: f64) -> Matrix6<f64> {
        Jacobians::lever_transfer(&(tcp.orientation * self.geometry.tcp_in_platform_m), sign)
    }

    /// Forward Jacobian: q̇ → TCP twist (v_tcp [m/s], ω [rad/s], both in the world frame).
    /// `None` at a parallel singularity.
    pub fn forward_jacobian(&self, tcp: &Pose, q: &Joints) -> Option<Matrix6<f64>> {
        let j = self.jacobians(tcp, q).forward_platform()?;
        Some(self.tcp_transfer(tcp, 1.0) * j)
    }

    /// Inverse Jacobian: TCP twist (v_tcp, ω) → q̇. `None` at a serial singularity.
    pub fn inverse_jacobian(&self, tcp: &Pose, q: &Joints) -> Option<Matrix6<f64>> {
        let j = self.jacobians(tcp, q).inverse_platform()?;
        Some(j * self.tcp_transfer(tcp, -1.0))
    }

    /// Upper-arm lengths used to normalise B (distance from pivot to the elbow or first rod joint).
    pub(crate) fn upper_arm_lengths_m(&self) -> [f64; 3] {
        self.geometry.chains.each_ref().map(|c| match &c.link {
            crate::Link::Elbow(e) => e.elbow_in_arm_m.norm(),
            crate::Link::TwoRods(r) => r[0].u_in_arm_m.norm(),
        })
    }
}
