//! Linearization at a static equilibrium, as ADAMS/Linear does it (thesis §3.3): inputs u = the six motor
//! torques about their equilibrium values (N·m), outputs y = [q̇; q] (rad/s, rad; thesis order), internal state
//! x = [δp, δθ, v, ω] (platform translation, left rotation vector `R = exp([δθ]×) R₀`, twist), by central
//! differences; then the change of state to x̃ = y (thesis eq. 9–10): `Ã = C A C⁻¹`, `B̃ = C B`.
//!
//! Every Jacobian is computed at two step sizes (h and h/2); the returned matrices use h, and their agreement,
//! `max|X(h) − X(h/2)| / max|X(h)|` per matrix, is reported (the truncation error of X(h) is about 4/3 of it).
//!
//! Not here: discretization and controller design (`tau-control`), validation against the nonlinear model
//! (`validate.rs`).

use nalgebra::{SMatrix, SVector, Vector3, Vector6};
use tau_kinematics::{Joints, Pose};

use crate::so3::{dexp_inv, exp};
use crate::{Dynamics, DynamicsError, State};

/// 12 × 12 matrix.
pub type Matrix12 = SMatrix<f64, 12, 12>;
/// 12 × 6 matrix.
pub type Matrix12x6 = SMatrix<f64, 12, 6>;
type Vector12 = SVector<f64, 12>;

/// Step sizes of the central differences, per kind of variable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearizeOptions {
    /// Platform translation step (m).
    pub step_m: f64,
    /// Platform rotation step (rad).
    pub step_rad: f64,
    /// Platform velocity step (m/s).
    pub step_m_per_s: f64,
    /// Platform angular velocity step (rad/s).
    pub step_rad_per_s: f64,
    /// Motor torque step (N·m).
    pub step_nm: f64,
}

impl Default for LinearizeOptions {
    /// Steps chosen where the h-versus-h/2 agreement is best at the G0 operating point (a sweep over decades in
    /// the crate tests: truncation error falls as h², rounding grows as 1/h).
    fn default() -> Self {
        LinearizeOptions { step_m: 1e-6, step_rad: 1e-5, step_m_per_s: 1e-4, step_rad_per_s: 1e-3, step_nm: 1e-3 }
    }
}

impl LinearizeOptions {
    fn halved(&self) -> LinearizeOptions {
        LinearizeOptions {
            step_m: self.step_m * 0.5,
            step_rad: self.step_rad * 0.5,
            step_m_per_s: self.step_m_per_s * 0.5,
            step_rad_per_s: self.step_rad_per_s * 0.5,
            step_nm: self.step_nm * 0.5,
        }
    }

    fn state_step(&self, i: usize) -> f64 {
        match i {
            0..3 => self.step_m,
            3..6 => self.step_rad,
            6..9 => self.step_m_per_s,
            _ => self.step_rad_per_s,
        }
    }

    fn validate(&self) -> Result<(), DynamicsError> {
        let all = [self.step_m, self.step_rad, self.step_m_per_s, self.step_rad_per_s, self.step_nm];
        if all.iter().all(|h| h.is_finite() && *h > 0.0) {
            Ok(())
        } else {
            Err(DynamicsError::InvalidArgument {
                what: "linearization step",
                requirement: "every step must be positive and finite",
            })
        }
    }
}

/// Agreement of the Jacobians at steps h and h/2: `max|X(h) − X(h/2)| / max|X(h)|` for each matrix (0 where
/// X is zero).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepAgreement {
    /// Of A.
    pub a: f64,
    /// Of B.
    pub b: f64,
    /// Of C.
    pub c: f64,
    /// Of Ã.
    pub a_tilde: f64,
    /// Of B̃.
    pub b_tilde: f64,
}

impl StepAgreement {
    /// The largest of the five.
    pub fn max(&self) -> f64 {
        [self.a, self.b, self.c, self.a_tilde, self.b_tilde].into_iter().fold(0.0, f64::max)
    }
}

/// A linear model `ẋ = A x + B u, y = C x + D u` and its form in joint coordinates `x̃̇ = Ã x̃ + B̃ u`, x̃ = y.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearModel {
    /// State matrix (internal state, see [`LinearModel::state_names`]).
    pub a: Matrix12,
    /// Input matrix (inputs in N·m).
    pub b: Matrix12x6,
    /// Output matrix: y = [q̇; q] from the internal state.
    pub c: Matrix12,
    /// Feed-through: zero, since the outputs (joint angles and rates) are functions of the state alone.
    pub d: Matrix12x6,
    /// `C A C⁻¹`: state matrix for x̃ = [q̇; q].
    pub a_tilde: Matrix12,
    /// `C B`: input matrix for x̃ = [q̇; q].
    pub b_tilde: Matrix12x6,
    /// The operating point (platform-origin pose).
    pub operating_point: Pose,
    /// Joint angles at the operating point (rad).
    pub joints_rad: Joints,
    /// Equilibrium torques u_eq (N·m); the model's input is the deviation from them.
    pub equilibrium_torques_nm: Vector6<f64>,
    /// Largest |ν̇| at the operating point under u_eq (should be ≈ 0: a static equilibrium).
    pub equilibrium_residual: f64,
    /// Names of the internal states (unit in brackets).
    pub state_names: [&'static str; 12],
    /// Names of the inputs.
    pub input_names: [&'static str; 6],
    /// Names of the outputs (= the states of x̃).
    pub output_names: [&'static str; 12],
    /// The step sizes used for the returned matrices (the comparison ran at half of each).
    pub step_sizes: LinearizeOptions,
    /// Agreement between steps h and h/2.
    pub step_agreement: StepAgreement,
}

/// Names of the internal states.
pub const STATE_NAMES: [&str; 12] = [
    "dp_x [m]",
    "dp_y [m]",
    "dp_z [m]",
    "dtheta_x [rad]",
    "dtheta_y [rad]",
    "dtheta_z [rad]",
    "v_x [m/s]",
    "v_y [m/s]",
    "v_z [m/s]",
    "w_x [rad/s]",
    "w_y [rad/s]",
    "w_z [rad/s]",
];
/// Names of the inputs.
pub const INPUT_NAMES: [&str; 6] = ["tau1 [N*m]", "tau2 [N*m]", "tau3 [N*m]", "tau4 [N*m]", "tau5 [N*m]", "tau6 [N*m]"];
/// Names of the outputs.
pub const OUTPUT_NAMES: [&str; 12] = [
    "qd1 [rad/s]",
    "qd2 [rad/s]",
    "qd3 [rad/s]",
    "qd4 [rad/s]",
    "qd5 [rad/s]",
    "qd6 [rad/s]",
    "q1 [rad]",
    "q2 [rad]",
    "q3 [rad]",
    "q4 [rad]",
    "q5 [rad]",
    "q6 [rad]",
];

/// The change of state to x̃ = y = C x (thesis eq. 10): `(Ã, B̃) = (C A C⁻¹, C B)`. Fails if C is singular.
pub fn to_joint_coordinates(
    a: &Matrix12,
    b: &Matrix12x6,
    c: &Matrix12,
) -> Result<(Matrix12, Matrix12x6), DynamicsError> {
    let c_inv = c.lu().try_inverse().ok_or(DynamicsError::ParallelSingular)?;
    Ok((c * a * c_inv, c * b))
}

/// Linearizes `model` at the static equilibrium at `operating_point` (a platform-origin pose).
pub fn linearize(
    model: &Dynamics,
    operating_point: &Pose,
    opts: &LinearizeOptions,
) -> Result<LinearModel, DynamicsError> {
    opts.validate()?;
    let u_eq = model.equilibrium_torques(operating_point)?;
    let q0 = model.joints(operating_point)?;
    let origin = Vector12::zeros();
    let residual = rates(model, operating_point, &origin, &u_eq)?.amax();
    let coarse = jacobians(model, operating_point, &u_eq, &q0, opts)?;
    let fine = jacobians(model, operating_point, &u_eq, &q0, &opts.halved())?;
    let (a_tilde, b_tilde) = to_joint_coordinates(&coarse.0, &coarse.1, &coarse.2)?;
    let (a_tilde_fine, b_tilde_fine) = to_joint_coordinates(&fine.0, &fine.1, &fine.2)?;
    let step_agreement = StepAgreement {
        a: relative_difference(coarse.0.as_slice(), fine.0.as_slice()),
        b: relative_difference(coarse.1.as_slice(), fine.1.as_slice()),
        c: relative_difference(coarse.2.as_slice(), fine.2.as_slice()),
        a_tilde: relative_difference(a_tilde.as_slice(), a_tilde_fine.as_slice()),
        b_tilde: relative_difference(b_tilde.as_slice(), b_tilde_fine.as_slice()),
    };
    Ok(LinearModel {
        a: coarse.0,
        b: coarse.1,
        c: coarse.2,
        d: coarse.3,
        a_tilde,
        b_tilde,
        operating_point: *operating_point,
        joints_rad: q0,
        equilibrium_torques_nm: u_eq,
        equilibrium_residual: residual,
        state_names: STATE_NAMES,
        input_names: INPUT_NAMES,
        output_names: OUTPUT_NAMES,
        step_sizes: *opts,
        step_agreement,
    })
}

/// `max|x − y| / max|x|` (0 if both are zero).
fn relative_difference(x: &[f64], y: &[f64]) -> f64 {
    let scale = x.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let diff = x.iter().zip(y).fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
    if scale > 0.0 { diff / scale } else { diff }
}

/// The state at internal coordinates x about the operating point.
fn state_at(operating_point: &Pose, x: &Vector12) -> State {
    let dp = Vector3::new(x[0], x[1], x[2]);
    let dtheta = Vector3::new(x[3], x[4], x[5]);
    State {
        platform: Pose::new(operating_point.position_m + dp, exp(&dtheta) * operating_point.orientation),
        twist: Vector6::from_fn(|i, _| x[6 + i]),
    }
}

/// ẋ = f(x, u_eq + u) in internal coordinates.
fn rates(model: &Dynamics, op: &Pose, x: &Vector12, torques: &Vector6<f64>) -> Result<Vector12, DynamicsError> {
    let state = state_at(op, x);
    let nu_dot = model.accelerations(&state, torques, &Vector3::zeros())?;
    let dtheta = Vector3::new(x[3], x[4], x[5]);
    let omega = Vector3::new(x[9], x[10], x[11]);
    let xi_dot = dexp_inv(&dtheta, &omega);
    Ok(Vector12::from_fn(|i, _| match i {
        0..3 => x[6 + i],
        3..6 => xi_dot[i - 3],
        _ => nu_dot[i - 6],
    }))
}

/// y = [q̇; q − q0] at internal coordinates x.
fn outputs(model: &Dynamics, op: &Pose, x: &Vector12, q0: &Joints) -> Result<Vector12, DynamicsError> {
    let (q, qdot) = model.joint_state(&state_at(op, x))?;
    Ok(Vector12::from_fn(|i, _| if i < 6 { qdot[i] } else { q[i - 6] - q0[i - 6] }))
}

/// (A, B, C, D) by central differences with steps `opts`.
fn jacobians(
    model: &Dynamics,
    op: &Pose,
    u_eq: &Vector6<f64>,
    q0: &Joints,
    opts: &LinearizeOptions,
) -> Result<(Matrix12, Matrix12x6, Matrix12, Matrix12x6), DynamicsError> {
    let mut a = Matrix12::zeros();
    let mut c = Matrix12::zeros();
    for j in 0..12 {
        let h = opts.state_step(j);
        let mut plus = Vector12::zeros();
        plus[j] = h;
        let minus = -plus;
        let fa = (rates(model, op, &plus, u_eq)? - rates(model, op, &minus, u_eq)?) / (2.0 * h);
        let fc = (outputs(model, op, &plus, q0)? - outputs(model, op, &minus, q0)?) / (2.0 * h);
        a.set_column(j, &fa);
        c.set_column(j, &fc);
    }
    let mut b = Matrix12x6::zeros();
    let d = Matrix12x6::zeros();
    let origin = Vector12::zeros();
    for j in 0..6 {
        let h = opts.step_nm;
        let mut du = Vector6::zeros();
        du[j] = h;
        let fb = (rates(model, op, &origin, &(u_eq + du))? - rates(model, op, &origin, &(u_eq - du))?) / (2.0 * h);
        b.set_column(j, &fb);
        // y does not depend on u: D = 0 identically (outputs are joint angles and rates).
    }
    Ok((a, b, c, d))
}
