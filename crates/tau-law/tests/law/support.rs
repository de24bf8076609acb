//! Shared helpers: a TAU-like linear plant in joint coordinates, its LQI design by `tau_control::design_lqi`,
//! and a fixed-size simulator of the sampled plant.
//!
//! Not here: assertions; each feature module owns its checks.

use nalgebra::{DMatrix, DVector, SMatrix, SVector, Vector6};
use tau_control::{LqiDesign, design_lqi, zoh};
use tau_law::{ControlLaw, Gains, JOINTS, JointState, STATES};

/// Control period of the TAU (1 kHz).
pub const PERIOD_S: f64 = 1e-3;

/// A deterministic orthogonal 6 × 6 matrix: the product of Givens rotations over every pair of axes.
fn rotation() -> DMatrix<f64> {
    let mut v = DMatrix::<f64>::identity(JOINTS, JOINTS);
    for i in 0..JOINTS {
        for j in i + 1..JOINTS {
            let angle = 0.3 + 0.1 * (i + 2 * j) as f64;
            let mut g = DMatrix::<f64>::identity(JOINTS, JOINTS);
            g[(i, i)] = angle.cos();
            g[(j, j)] = angle.cos();
            g[(i, j)] = -angle.sin();
            g[(j, i)] = angle.sin();
            v = g * v;
        }
    }
    v
}

/// Continuous TAU-like plant `M q̈ = τ − D q̇` in `x̃ = [q̇; q]`: an SPD inertia with eigenvalues
/// 2.5e-3 … 7.9e-3 kg·m² and light viscous damping, coupled between joints by a fixed rotation.
pub fn continuous_plant() -> (DMatrix<f64>, DMatrix<f64>) {
    let n = JOINTS;
    let v = rotation();
    let inertia = DVector::from_fn(n, |i, _| 2.5e-3 + 5.4e-3 * i as f64 / (n - 1) as f64);
    let damping = DVector::from_fn(n, |i, _| 1e-3 * (1.0 + 0.2 * i as f64));
    let m = &v * DMatrix::from_diagonal(&inertia) * v.transpose();
    let d = &v * DMatrix::from_diagonal(&damping) * v.transpose();
    let m_inv = m.try_inverse().expect("SPD inertia");
    let mut a = DMatrix::zeros(2 * n, 2 * n);
    a.view_mut((0, 0), (n, n)).copy_from(&(-&m_inv * d));
    a.view_mut((n, 0), (n, n)).fill_with_identity();
    let mut b = DMatrix::zeros(2 * n, n);
    b.view_mut((0, 0), (n, n)).copy_from(&m_inv);
    (a, b)
}

/// The sampled plant `x̃_{t+1} = Φ x̃_t + Γ u_t` with fixed-size matrices.
pub struct Plant {
    /// `Φ` (12 × 12).
    pub phi: SMatrix<f64, STATES, STATES>,
    /// `Γ` (12 × 6).
    pub gamma: SMatrix<f64, STATES, JOINTS>,
    /// State `[q̇; q]`.
    pub x: SVector<f64, STATES>,
}

impl Plant {
    /// One period with torque `u_nm` on the joints.
    pub fn step(&mut self, u_nm: &Vector6<f64>) {
        self.x = self.phi * self.x + self.gamma * u_nm;
    }

    /// Joint angles.
    pub fn q(&self) -> Vector6<f64> {
        self.x.fixed_rows::<JOINTS>(JOINTS).into_owned()
    }

    /// Joint velocities.
    pub fn qd(&self) -> Vector6<f64> {
        self.x.fixed_rows::<JOINTS>(0).into_owned()
    }

    /// The state as the law's measurement.
    pub fn measured(&self) -> JointState {
        JointState { q_rad: self.q(), qd_rad_per_s: self.qd() }
    }
}

/// The ZOH plant and its LQI design with the thesis weights `Q = blockdiag(I, 10⁶ I, 10⁸ I)`, `R = I`.
pub fn designed() -> (Plant, LqiDesign) {
    let (a, b) = continuous_plant();
    let sampled = zoh(&a, &b, PERIOD_S).expect("ZOH");
    let mut q = DMatrix::zeros(3 * JOINTS, 3 * JOINTS);
    for k in 0..3 * JOINTS {
        q[(k, k)] = [1.0, 1e6, 1e8][k / JOINTS];
    }
    let mut c_q = DMatrix::zeros(JOINTS, STATES);
    c_q.view_mut((0, JOINTS), (JOINTS, JOINTS)).fill_with_identity();
    let design = design_lqi(&sampled.phi, &sampled.gamma, &c_q, PERIOD_S, &q, &DMatrix::identity(JOINTS, JOINTS))
        .expect("LQI design");
    let plant = Plant {
        phi: SMatrix::from_fn(|r, c| sampled.phi[(r, c)]),
        gamma: SMatrix::from_fn(|r, c| sampled.gamma[(r, c)]),
        x: SVector::zeros(),
    };
    (plant, design)
}

/// The design's gains with the same torque limit on every joint.
pub fn gains(design: &LqiDesign, torque_nm_max: f64) -> Gains {
    Gains::from_matrices(&design.l, &design.l_i, &design.l_u, design.period_s, [torque_nm_max; JOINTS])
        .expect("valid gains")
}

/// A law built from the design with the same torque limit on every joint.
pub fn law(design: &LqiDesign, torque_nm_max: f64) -> ControlLaw {
    ControlLaw::new(&gains(design, torque_nm_max)).expect("valid gains")
}

/// Small hand-made gains (diagonal PD + I per joint) for tests that do not need a plant.
pub fn simple_gains(torque_nm_max: f64) -> Gains {
    let mut l = [[0.0; STATES]; JOINTS];
    let mut l_i = [[0.0; JOINTS]; JOINTS];
    for j in 0..JOINTS {
        l[j][j] = 2.0;
        l[j][JOINTS + j] = 300.0;
        l_i[j][j] = -5000.0;
    }
    Gains { l, l_i, l_u: [[0.0; JOINTS]; JOINTS], period_s: PERIOD_S, torque_nm_max: [torque_nm_max; JOINTS] }
}
