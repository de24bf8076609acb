//! Forward kinematics: Newton–Raphson on the closure equations Φ(x, q) = 0 over the platform pose, with the
//! analytic Jacobian A, a fixed iteration bound and a tolerance, warm-started from a given pose.
//!
//! One iteration: `Δx = −A⁻¹ Φ` (LU of the 6 × 6 A), `p ← p + Δv`, `R ← exp([Δω]×) R` (a unit quaternion, so R
//! stays orthonormal), the step scaled down if longer than the configured bounds. After convergence the
//! configuration is checked: normalised distance to the parallel and serial singularities, and, for chains with
//! a closed-form inverse, that the solution lies on the configured assembly branch (IK of the result gives the
//! encoder angles back).
//!
//! Not here: the choice of seed (the caller passes the previous cycle's pose, or the operating point).

use nalgebra::{Matrix6, UnitQuaternion, Vector3};

use crate::{Joints, Kinematics, Pose, SingularityKind, condition_number};

/// A converged forward-kinematics solution and its health.
#[derive(Clone, Copy, Debug)]
pub struct FkSolution {
    /// The TCP pose (position of the tool centre point, orientation of the platform).
    pub tcp: Pose,
    /// Newton iterations taken (0 if the seed already satisfied the tolerance).
    pub iterations: u32,
    /// Largest closure residual at the solution (m).
    pub residual_m: f64,
    /// Distance to a parallel singularity: 1/κ_F of the normalised A, a lower bound of its σ_min/σ_max
    /// (see [`crate::Jacobians::parallel_ratio`]); 0 is singular.
    pub parallel_ratio: f64,
    /// Distance to a serial singularity: σ_min/σ_max of the normalised B; 0 is singular.
    pub serial_ratio: f64,
    /// Forward Jacobian at the solution: q̇ → TCP twist (v_tcp, ω).
    pub jacobian: Matrix6<f64>,
    /// True when a ratio is below the warning threshold (but above the refusal threshold).
    pub near_singular: bool,
}

/// Why forward kinematics refused to give a pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FkError {
    /// A joint angle or the seed was NaN or infinite.
    NonFinite,
    /// The residual did not fall below the tolerance within the iteration bound.
    NotConverged {
        /// Iterations taken (the bound).
        iterations: u32,
        /// Residual left (m).
        residual_m: f64,
    },
    /// A became singular during the iteration: no Newton step exists.
    SingularStep {
        /// Iteration at which the solve failed.
        iteration: u32,
    },
    /// The configuration is too close to a singularity.
    NearSingular {
        /// Which singularity.
        kind: SingularityKind,
        /// The measured normalised σ_min/σ_max.
        ratio: f64,
        /// The configured refusal threshold.
        threshold: f64,
    },
    /// Newton converged to a pose of another assembly mode: IK of it disagrees with the encoders.
    OtherAssembly {
        /// Joint (1-based) with the largest disagreement.
        joint: usize,
        /// The disagreement (rad).
        deviation_rad: f64,
    },
}

impl std::fmt::Display for FkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            FkError::NonFinite => {
                f.write_str("forward kinematics refused: a joint angle or the seed pose is not finite")
            }
            FkError::NotConverged { iterations, residual_m } => write!(
                f,
                "forward kinematics did not converge in {iterations} iterations (residual {residual_m:.3e} m); \
                 the joint angles may be inconsistent or the seed too far"
            ),
            FkError::SingularStep { iteration } => {
                write!(f, "forward kinematics hit a singular Jacobian at iteration {iteration}")
            }
            FkError::NearSingular { kind, ratio, threshold } => write!(
                f,
                "forward kinematics refused: {kind} singularity near (normalised sigma ratio {ratio:.4} < {threshold})"
            ),
            FkError::OtherAssembly { joint, deviation_rad } => write!(
                f,
                "forward kinematics converged to another assembly mode: joint {joint} differs by {deviation_rad:.3e} rad"
            ),
        }
    }
}

impl std::error::Error for FkError {}

impl FkSolution {
    /// Condition number κ₂ of the normalised forward Jacobian (1 is isotropic), by SVD (about 3 µs; the loop
    /// leaves it to the non-real-time side). `characteristic_length_m` as in [`crate::SolverSettings`].
    pub fn condition(&self, characteristic_length_m: f64) -> f64 {
        condition_number(&self.jacobian, characteristic_length_m)
    }
}

impl Kinematics {
    /// Forward kinematics from joint angles `q`, starting the Newton iteration at the TCP pose `seed`.
    pub fn forward(&self, q: &Joints, seed: &Pose) -> Result<FkSolution, FkError> {
        let s = &self.geometry.solver;
        if !q.iter().all(|x| x.is_finite()) || !seed.position_m.iter().all(|x| x.is_finite()) {
            return Err(FkError::NonFinite);
        }
        let arms = self.arm_placements(q);
        let mut p = self.platform_origin(seed);
        let mut orientation = seed.orientation;
        let mut iterations = 0;
        let jac = loop {
            let rot = *orientation.to_rotation_matrix().matrix();
            let jac = self.jacobians_with_arms::<false>(&arms, &p, &rot);
            let residual_m = jac.residual_m.amax();
            if !residual_m.is_finite() {
                return Err(FkError::NonFinite);
            }
            if residual_m <= s.fk_tolerance_m {
                break self.jacobians_with_arms::<true>(&arms, &p, &rot);
            }
            if iterations == s.fk_max_iterations {
                return Err(FkError::NotConverged { iterations, residual_m });
            }
            let step = jac.a.lu().solve(&(-jac.residual_m)).ok_or(FkError::SingularStep { iteration: iterations })?;
            let dv = Vector3::new(step[0], step[1], step[2]);
            let dw = Vector3::new(step[3], step[4], step[5]);
            let scale = (s.fk_max_step_m / dv.norm()).min(s.fk_max_step_rad / dw.norm()).min(1.0);
            p += dv * scale;
            orientation = UnitQuaternion::from_scaled_axis(dw * scale) * orientation;
            iterations += 1;
        };
        let lu = jac.a.lu();
        let a_inverse = lu.try_inverse().ok_or(FkError::SingularStep { iteration: iterations })?;
        let parallel_ratio = jac.parallel_ratio(&a_inverse, s.characteristic_length_m);
        let serial_ratio = jac.serial_ratio(&self.upper_arm_lengths_m());
        for (kind, ratio) in [(SingularityKind::Parallel, parallel_ratio), (SingularityKind::Serial, serial_ratio)] {
            if !(ratio >= s.singularity_refuse_ratio) {
                return Err(FkError::NearSingular { kind, ratio, threshold: s.singularity_refuse_ratio });
            }
        }
        let tcp = Pose::new(p + orientation * self.geometry.tcp_in_platform_m, orientation);
        self.check_assembly(q, &tcp)?;
        let jacobian = self.tcp_transfer(&tcp, 1.0) * (a_inverse * (-jac.b));
        Ok(FkSolution {
            tcp,
            iterations,
            residual_m: jac.residual_m.amax(),
            parallel_ratio,
            serial_ratio,
            jacobian,
            near_singular: parallel_ratio < s.singularity_warn_ratio || serial_ratio < s.singularity_warn_ratio,
        })
    }

    /// For closed-form chains, IK of the solution must give the joints back: otherwise Newton found another
    /// assembly mode (elbow flipped, arm pointing away).
    fn check_assembly(&self, q: &Joints, tcp: &Pose) -> Result<(), FkError> {
        let back = match self.inverse(tcp, q) {
            Ok(back) => back,
            Err(e) => {
                return Err(FkError::OtherAssembly { joint: 2 * e.chain - 1, deviation_rad: f64::INFINITY });
            }
        };
        let mut worst = (0, 0.0_f64);
        for k in 0..3 {
            if !self.has_closed_form(k) {
                continue;
            }
            for j in [2 * k, 2 * k + 1] {
                let d = crate::chain::wrap_angle(back[j] - q[j]).abs();
                if d > worst.1 {
                    worst = (j, d);
                }
            }
        }
        if worst.1 > self.geometry.solver.assembly_tolerance_rad {
            return Err(FkError::OtherAssembly { joint: worst.0 + 1, deviation_rad: worst.1 });
        }
        Ok(())
    }
}
