//! Static equilibrium: the motor torques that hold the device still at a pose, alone or against a TCP force, and
//! their comparison with the thesis's Table 4 at the operating point.
//!
//! At rest (ν = 0, ν̇ = 0) the equations of motion reduce to `J⁻ᵀ τ = G(x) − W f`, so `τ = Jᵀ (G − W f)`: for
//! f = 0 these are the gravity torques ∂V/∂q. Viscous friction vanishes at rest; Coulomb friction (smoothed) does
//! too, so the result is the unique holding torque of the frictionless model.
//!
//! Not here: the linearization about the equilibrium (`linearize.rs`).

use nalgebra::{Vector3, Vector6};
use tau_kinematics::Pose;

use crate::{Dynamics, DynamicsError};

/// Thesis Table 4: the motor torques at the operating point computed by ADAMS (N·mm), motors 1…6.
pub const TABLE4_NMM: [f64; 6] = [329.2573, -196.7850, -329.2573, -0.4797, 0.0000, 849.9554];

/// One joint of the comparison with Table 4.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Table4Row {
    /// Joint (motor) number, 1-based.
    pub joint: usize,
    /// This model's holding torque (N·mm, the thesis's unit).
    pub ours_nmm: f64,
    /// Table 4's value (N·mm).
    pub table4_nmm: f64,
    /// `ours / table4`; `None` where Table 4 gives 0 (motor 5).
    pub ratio: Option<f64>,
}

impl Dynamics {
    /// The motor torques (N·m) that hold the device at rest at a platform pose against gravity: `τ = Jᵀ G`.
    pub fn equilibrium_torques(&self, platform: &Pose) -> Result<Vector6<f64>, DynamicsError> {
        self.holding_torques(platform, &Vector3::zeros())
    }

    /// The motor torques (N·m) that hold the device at rest at a platform pose against gravity and a constant
    /// world-frame force at the TCP (N): `J⁻ᵀ τ = G − W f`.
    pub fn holding_torques(&self, platform: &Pose, tcp_force_n: &Vector3<f64>) -> Result<Vector6<f64>, DynamicsError> {
        let s = self.statics(platform)?;
        let rhs = s.gravity - s.tcp_force_map * tcp_force_n;
        s.inverse_jacobian.transpose().lu().solve(&rhs).ok_or(DynamicsError::ParallelSingular)
    }

    /// The holding torques at the operating point beside thesis Table 4, with the ratio per joint.
    pub fn table4_comparison(&self) -> Result<[Table4Row; 6], DynamicsError> {
        let tau = self.equilibrium_torques(&self.home())?;
        Ok(std::array::from_fn(|j| {
            let ours_nmm = tau[j] * 1e3;
            let table4_nmm = TABLE4_NMM[j];
            Table4Row { joint: j + 1, ours_nmm, table4_nmm, ratio: (table4_nmm != 0.0).then(|| ours_nmm / table4_nmm) }
        }))
    }
}
