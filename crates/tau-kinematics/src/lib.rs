//! Kinematics of the TAU haptic device: a 6-DOF asymmetric parallel robot with three chains of
//! column joint – arm joint – passive link – spherical joint.
//!
//! [`Kinematics`] validates a [`Geometry`] once and then answers, without allocating:
//! - inverse kinematics ([`Kinematics::inverse`]): TCP pose → six joint angles, in closed form per chain where the
//!   geometry allows it, else by a bounded per-chain Newton solve;
//! - forward kinematics ([`Kinematics::forward`]): six joint angles → TCP pose, by Newton–Raphson on the closure
//!   equations with a fixed iteration bound, reporting iterations, residual, condition and singularity measures,
//!   and refusing (as a value) when it does not converge, meets a singularity or lands on another assembly;
//! - Jacobians ([`Kinematics::jacobians`]): the analytic constraint Jacobians A and B, the forward Jacobian
//!   (q̇ → TCP twist) and the inverse one (TCP twist → q̇).
//!
//! Units are SI (m, rad). Frames, equations and conventions: `docs/kinematics.md`.
//!
//! Not here: time, devices, files, masses (this crate knows nothing of any of them).

mod chain;
mod fk;
pub mod geometry;
mod jacobian;
pub mod pose;

use nalgebra::{Matrix3, Vector3};

pub use chain::{ArmPlacement, Reach};
pub use fk::{FkError, FkSolution};
pub use geometry::{
    CHAINS, Chain, ElbowBranch, ElbowLink, Geometry, JOINTS, Joints, Link, Rod, SolverSettings, Workspace,
};
pub use jacobian::{Jacobians, SingularityKind, condition_number};
pub use pose::Pose;

use chain::ClosedForm;

/// Why a TCP pose has no inverse kinematics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkError {
    /// Chain number, 1-based as in the thesis (chain 1 has joints 1 and 2).
    pub chain: usize,
    /// What went wrong, with the distance by which the pose is out of reach.
    pub reach: Reach,
}

impl std::fmt::Display for IkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let c = self.chain;
        match self.reach {
            Reach::InsideLateralOffset { short_m } => write!(
                f,
                "pose unreachable: chain {c}'s spherical joint is {:.3} mm too close to the column axis",
                short_m * 1e3
            ),
            Reach::TooFar { excess_m } => write!(
                f,
                "pose unreachable: chain {c} would have to stretch {:.3} mm beyond its full reach",
                excess_m * 1e3
            ),
            Reach::TooClose { excess_m } => write!(
                f,
                "pose unreachable: chain {c}'s spherical joint is {:.3} mm inside its folded reach",
                excess_m * 1e3
            ),
            Reach::NotConverged { residual_m } => write!(
                f,
                "inverse kinematics of chain {c} did not converge (residual {:.3e} m): pose out of reach or seed too far",
                residual_m
            ),
        }
    }
}

impl std::error::Error for IkError {}

/// Why a geometry was rejected by [`Kinematics::new`].
#[derive(Clone, Debug, PartialEq)]
pub struct GeometryError {
    /// Where in the geometry (e.g. `chain 2: link.length_m`).
    pub location: String,
    /// What is wrong and what is allowed.
    pub message: String,
}

impl std::fmt::Display for GeometryError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.location, self.message)
    }
}

impl std::error::Error for GeometryError {}

/// A validated geometry with the precomputed data its solvers need.
#[derive(Clone, Debug)]
pub struct Kinematics {
    geometry: Geometry,
    closed_form: [Option<ClosedForm>; CHAINS],
    home_joints: Joints,
}

impl Kinematics {
    /// Validates `geometry` and precomputes its solvers. For chains without a closed-form inverse,
    /// `home_joints_hint` seeds the iterative inverse at the operating point (required for such chains).
    pub fn new(geometry: Geometry) -> Result<Kinematics, GeometryError> {
        Self::with_home_hint(geometry, None)
    }

    /// As [`Kinematics::new`], with a seed for the iterative inverse of chains that have no closed form.
    pub fn with_home_hint(geometry: Geometry, home_joints_hint: Option<Joints>) -> Result<Kinematics, GeometryError> {
        validate(&geometry)?;
        let closed_form = [0, 1, 2].map(|k| ClosedForm::of(&geometry.chains[k]));
        let needs_hint = closed_form.iter().any(Option::is_none);
        let seed = match (needs_hint, home_joints_hint) {
            (_, Some(hint)) => hint,
            (false, None) => Joints::zeros(),
            (true, None) => {
                return Err(GeometryError {
                    location: "geometry".into(),
                    message: "a chain has no closed-form inverse (arm or elbow axis not along y); \
                              give the joint angles at the operating point as a seed"
                        .into(),
                });
            }
        };
        let mut kin = Kinematics { geometry, closed_form, home_joints: seed };
        let home = kin.geometry.home;
        kin.home_joints = kin.inverse(&home, &seed).map_err(|e| GeometryError {
            location: "geometry.home".into(),
            message: format!("the operating point is not reachable: {e}"),
        })?;
        Ok(kin)
    }

    /// The geometry this was built from.
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// Joint angles at the operating point (thesis Table 3 for G0).
    pub fn home_joints(&self) -> Joints {
        self.home_joints
    }

    /// Whether chain `k` (0-based) is inverted in closed form.
    pub fn has_closed_form(&self, k: usize) -> bool {
        self.closed_form.get(k).is_some_and(Option::is_some)
    }

    /// Platform origin for a TCP pose.
    pub(crate) fn platform_origin(&self, tcp: &Pose) -> Vector3<f64> {
        tcp.position_m - tcp.orientation * self.geometry.tcp_in_platform_m
    }

    /// Inverse kinematics: the six joint angles that put the TCP at `tcp`. Closed-form chains ignore `seed`;
    /// iterative chains start from it (use the previous solution, or [`Kinematics::home_joints`]).
    pub fn inverse(&self, tcp: &Pose, seed: &Joints) -> Result<Joints, IkError> {
        let p = self.platform_origin(tcp);
        let rot: Matrix3<f64> = *tcp.orientation.to_rotation_matrix().matrix();
        let mut q = Joints::zeros();
        for (k, chain) in self.geometry.chains.iter().enumerate() {
            let s = p + rot * chain_s_point(chain);
            let solved = match &self.closed_form[k] {
                Some(cf) => cf.solve(&s),
                None => chain::solve_iterative(
                    chain,
                    &p,
                    &rot,
                    (seed[2 * k], seed[2 * k + 1]),
                    self.geometry.solver.ik_max_iterations,
                    self.geometry.solver.ik_tolerance_m,
                ),
            };
            let (column, arm) = solved.map_err(|reach| IkError { chain: k + 1, reach })?;
            q[2 * k] = column;
            q[2 * k + 1] = arm;
        }
        Ok(q)
    }
}

/// The platform point whose position the closed form solves for (the spherical joint; for rods the first rod's).
fn chain_s_point(chain: &Chain) -> Vector3<f64> {
    match &chain.link {
        Link::Elbow(e) => e.s_in_platform_m,
        Link::TwoRods(r) => r[0].s_in_platform_m,
    }
}

fn validate(g: &Geometry) -> Result<(), GeometryError> {
    let err = |location: String, message: &str| Err(GeometryError { location, message: message.into() });
    let finite3 = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
    for (k, c) in g.chains.iter().enumerate() {
        let at = |key: &str| format!("chain {}: {key}", k + 1);
        if !c.pivot_z_m.is_finite() || !finite3(&c.pivot_in_revolving_m) {
            return err(at("pivot"), "must be finite");
        }
        match &c.link {
            Link::Elbow(e) => {
                if !(e.length_m > 0.0 && e.length_m.is_finite()) {
                    return err(at("elbow.length_m"), "must be a positive length");
                }
                if !(e.offset_m.abs() < e.length_m) {
                    return err(at("elbow.offset_m"), "the lateral offset must be shorter than the lower arm");
                }
                if !finite3(&e.elbow_in_arm_m) || !finite3(&e.s_in_platform_m) {
                    return err(at("elbow"), "points must be finite");
                }
            }
            Link::TwoRods(rods) => {
                for (i, r) in rods.iter().enumerate() {
                    if !(r.length_m > 0.0 && r.length_m.is_finite()) {
                        return err(at(&format!("rods[{i}].length_m")), "must be a positive length");
                    }
                }
            }
        }
    }
    let s = &g.solver;
    if s.fk_max_iterations == 0 || s.ik_max_iterations == 0 {
        return err("solver".into(), "iteration bounds must be at least 1");
    }
    if !(s.fk_tolerance_m > 0.0 && s.ik_tolerance_m > 0.0) {
        return err("solver".into(), "tolerances must be positive");
    }
    if !(s.characteristic_length_m > 0.0) {
        return err("solver.characteristic_length_m".into(), "must be a positive length");
    }
    if !(0.0 <= s.singularity_refuse_ratio
        && s.singularity_refuse_ratio <= s.singularity_warn_ratio
        && s.singularity_warn_ratio < 1.0)
    {
        return err("solver".into(), "need 0 <= singularity_refuse_ratio <= singularity_warn_ratio < 1");
    }
    if g.workspace.half_extent_m.iter().any(|h| !(*h > 0.0)) {
        return err("workspace.half_extent_m".into(), "must be positive");
    }
    Ok(())
}
