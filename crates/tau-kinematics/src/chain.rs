//! One chain's kinematics: where its arm is for given joint angles, its two closure equations with their
//! derivatives, and its inverse (closed form where the geometry allows, else a bounded Newton solve).
//!
//! Residuals are scaled to metres: a distance constraint `|r|² − L² = 0` is evaluated as `(|r|² − L²)/(2L)`, which
//! is the length error to first order, so that one tolerance in metres serves every row.
//!
//! Not here: the coupling of the three chains through the platform (forward kinematics, `fk.rs`).

use nalgebra::{Matrix2, Matrix3, Rotation3, Unit, Vector2, Vector3};

use crate::geometry::{Chain, ElbowLink, Link, Rod};

/// Why one chain cannot reach a platform pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reach {
    /// The spherical joint is closer to the column axis than the chain's lateral offset; `short_m` is how much
    /// closer.
    InsideLateralOffset {
        /// Missing distance (m).
        short_m: f64,
    },
    /// The spherical joint is farther from the arm pivot than the stretched arm reaches, by `excess_m`.
    TooFar {
        /// Excess distance (m).
        excess_m: f64,
    },
    /// The spherical joint is closer to the arm pivot than the folded arm allows, by `excess_m`.
    TooClose {
        /// Excess distance (m).
        excess_m: f64,
    },
    /// The per-chain Newton solve did not converge within its iteration bound.
    NotConverged {
        /// Residual left after the last iteration (m).
        residual_m: f64,
    },
}

/// The arm of a chain placed at given joint angles, in world coordinates.
#[derive(Clone, Copy, Debug)]
pub struct ArmPlacement {
    /// Arm pivot O (m).
    pub pivot_m: Vector3<f64>,
    /// Arm joint axis w_a.
    pub arm_axis: Vector3<f64>,
    /// Orientation of the upper-arm frame.
    pub arm_rotation: Matrix3<f64>,
}

impl ArmPlacement {
    /// World position of a point fixed in the upper arm (m).
    pub fn point(&self, p_in_arm_m: &Vector3<f64>) -> Vector3<f64> {
        self.pivot_m + self.arm_rotation * p_in_arm_m
    }
}

impl ArmPlacement {
    /// Places `chain`'s arm at column angle `column_rad` and arm angle `arm_rad`.
    pub fn new(chain: &Chain, column_rad: f64, arm_rad: f64) -> ArmPlacement {
        let (s, c) = column_rad.sin_cos();
        let column = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        let arm_local = Rotation3::from_axis_angle(&chain.arm_axis_in_revolving, arm_rad);
        ArmPlacement {
            pivot_m: Vector3::new(0.0, 0.0, chain.pivot_z_m) + column * chain.pivot_in_revolving_m,
            arm_axis: column * chain.arm_axis_in_revolving.into_inner(),
            arm_rotation: column * arm_local.matrix(),
        }
    }
}

/// The two closure residuals of a chain and their derivatives.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ChainEquations {
    /// Residuals (m).
    pub residual_m: Vector2<f64>,
    /// Rows of A: derivative of each residual by the platform twist (v, ω) of the platform origin.
    pub a_rows: [[f64; 6]; 2],
    /// Derivative of each residual by (θc, θa): rows are residuals, columns joints.
    pub b_block: Matrix2<f64>,
}

const E_Z: Vector3<f64> = Vector3::new(0.0, 0.0, 1.0);

/// A point fixed in the upper arm: its world position and its derivatives by θc and θa.
#[inline]
fn arm_point(arm: &ArmPlacement, p_in_arm: &Vector3<f64>) -> (Vector3<f64>, [Vector3<f64>; 2]) {
    let e = arm.pivot_m + arm.arm_rotation * p_in_arm;
    (e, [E_Z.cross(&e), arm.arm_axis.cross(&(e - arm.pivot_m))])
}

/// Distance row, scaled: φ = (|r|² − L²)/(2L) with r = S − P, P fixed in the arm.
#[inline]
fn distance_row<const WITH_B: bool>(
    r: &Vector3<f64>,
    rho: &Vector3<f64>,
    length_m: f64,
    dp: &[Vector3<f64>; 2],
) -> (f64, [f64; 6], [f64; 2]) {
    let inv_l = 1.0 / length_m;
    let phi = (r.norm_squared() - length_m * length_m) * 0.5 * inv_l;
    let m = rho.cross(r);
    let row = [r.x * inv_l, r.y * inv_l, r.z * inv_l, m.x * inv_l, m.y * inv_l, m.z * inv_l];
    let b = if WITH_B { [-r.dot(&dp[0]) * inv_l, -r.dot(&dp[1]) * inv_l] } else { [0.0; 2] };
    (phi, row, b)
}

/// Evaluates a chain's closure equations at a platform pose (origin `p_m`, rotation `rot`); B only if `WITH_B`
/// (the Newton iteration needs only Φ and A).
pub(crate) fn equations<const WITH_B: bool>(
    chain: &Chain,
    arm: &ArmPlacement,
    p_m: &Vector3<f64>,
    rot: &Matrix3<f64>,
) -> ChainEquations {
    match &chain.link {
        Link::Elbow(elbow) => elbow_equations::<WITH_B>(elbow, arm, p_m, rot),
        Link::TwoRods(rods) => {
            let one = |rod: &Rod| {
                let (u, du) = arm_point(arm, &rod.u_in_arm_m);
                let rho = rot * rod.s_in_platform_m;
                let r = p_m + rho - u;
                distance_row::<WITH_B>(&r, &rho, rod.length_m, &du)
            };
            let (p0, a0, b0) = one(&rods[0]);
            let (p1, a1, b1) = one(&rods[1]);
            ChainEquations {
                residual_m: Vector2::new(p0, p1),
                a_rows: [a0, a1],
                b_block: Matrix2::new(b0[0], b0[1], b1[0], b1[1]),
            }
        }
    }
}

fn elbow_equations<const WITH_B: bool>(
    elbow: &ElbowLink,
    arm: &ArmPlacement,
    p_m: &Vector3<f64>,
    rot: &Matrix3<f64>,
) -> ChainEquations {
    let (e, de) = arm_point(arm, &elbow.elbow_in_arm_m);
    let rho = rot * elbow.s_in_platform_m;
    let r = p_m + rho - e;
    let n = arm.arm_rotation * elbow.axis_in_arm.into_inner();

    // Plane row: φ = r·n − c.
    let plane = r.dot(&n) - elbow.offset_m;
    let m = rho.cross(&n);
    let plane_row = [n.x, n.y, n.z, m.x, m.y, m.z];
    let plane_b = if WITH_B {
        let dn = [E_Z.cross(&n), arm.arm_axis.cross(&n)];
        [-n.dot(&de[0]) + r.dot(&dn[0]), -n.dot(&de[1]) + r.dot(&dn[1])]
    } else {
        [0.0; 2]
    };
    let (dist, dist_row, dist_b) = distance_row::<WITH_B>(&r, &rho, elbow.length_m, &de);
    ChainEquations {
        residual_m: Vector2::new(plane, dist),
        a_rows: [plane_row, dist_row],
        b_block: Matrix2::new(plane_b[0], plane_b[1], dist_b[0], dist_b[1]),
    }
}

/// Precomputed data of a chain whose inverse kinematics has a closed form: arm axis along ±y of the revolving frame,
/// elbow axis along ±y of the arm frame (note section 4.4, generalised to pivot offsets and elbow positions off the
/// arm's x axis).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct ClosedForm {
    /// +1 if the arm axis is −y_r (positive arm angle turns the arm counter-clockwise in the (x, z) arm plane).
    arm_sense: f64,
    /// Angle of the elbow centre in the arm plane at θa = 0 (rad).
    elbow_angle_rad: f64,
    /// Distance from the pivot to the elbow centre in the arm plane (m).
    upper_m: f64,
    /// Lower arm projected on the arm plane, √(L² − c²) (m).
    lower_m: f64,
    /// Lateral coordinate of the spherical joint in the revolving frame that the plane constraint demands (m).
    lateral_m: f64,
    /// Pivot offset in the revolving frame: radial and vertical parts (m).
    pivot_radial_m: f64,
    pivot_vertical_m: f64,
    /// Height of the pivot on the column (m).
    pivot_z_m: f64,
    /// Elbow branch sign σ.
    branch: f64,
}

fn along_y(axis: &Unit<Vector3<f64>>) -> Option<f64> {
    const TOL: f64 = 1e-12;
    (axis.x.abs() < TOL && axis.z.abs() < TOL).then_some(axis.y.signum())
}

impl ClosedForm {
    /// The closed-form data of a chain, or `None` if its geometry needs the iterative inverse.
    pub(crate) fn of(chain: &Chain) -> Option<ClosedForm> {
        let Link::Elbow(elbow) = &chain.link else { return None };
        let arm_y = along_y(&chain.arm_axis_in_revolving)?;
        let elbow_y = along_y(&elbow.axis_in_arm)?;
        let e = elbow.elbow_in_arm_m;
        let upper_m = e.x.hypot(e.z);
        let lower_sq = elbow.length_m * elbow.length_m - elbow.offset_m * elbow.offset_m;
        if upper_m <= 0.0 || lower_sq <= 0.0 {
            return None;
        }
        // Rotation about −y by θ turns (x, z) counter-clockwise by θ; about +y, clockwise.
        let arm_sense = -arm_y;
        Some(ClosedForm {
            arm_sense,
            elbow_angle_rad: e.z.atan2(e.x),
            upper_m,
            lower_m: lower_sq.sqrt(),
            lateral_m: chain.pivot_in_revolving_m.y + e.y + elbow_y * elbow.offset_m,
            pivot_radial_m: chain.pivot_in_revolving_m.x,
            pivot_vertical_m: chain.pivot_in_revolving_m.z,
            pivot_z_m: chain.pivot_z_m,
            branch: elbow.branch.sign(),
        })
    }

    /// (θc, θa) that place the chain's spherical joint at `s_m` (world), on the configured branch.
    pub(crate) fn solve(&self, s_m: &Vector3<f64>) -> Result<(f64, f64), Reach> {
        let rho_sq = s_m.x * s_m.x + s_m.y * s_m.y;
        let lateral_sq = self.lateral_m * self.lateral_m;
        if rho_sq <= lateral_sq {
            return Err(Reach::InsideLateralOffset { short_m: self.lateral_m.abs() - rho_sq.sqrt() });
        }
        // θc = atan2(S_y, S_x) − atan2(c′, radial), as one atan2 of the angle difference.
        let radial = (rho_sq - lateral_sq).sqrt();
        let column = (s_m.y * radial - s_m.x * self.lateral_m).atan2(s_m.x * radial + s_m.y * self.lateral_m);
        let x = radial - self.pivot_radial_m;
        let z = s_m.z - self.pivot_z_m - self.pivot_vertical_m;
        let (a, l) = (self.upper_m, self.lower_m);
        let d_sq = x * x + z * z;
        let cos_elbow = (d_sq - a * a - l * l) / (2.0 * a * l);
        if cos_elbow > 1.0 {
            return Err(Reach::TooFar { excess_m: d_sq.sqrt() - (a + l) });
        }
        if cos_elbow < -1.0 {
            return Err(Reach::TooClose { excess_m: (a - l).abs() - d_sq.sqrt() });
        }
        // Elbow angle φ = σ·acos(D): sin φ = σ√(1 − D²), cos φ = D.
        let sin_elbow = self.branch * (1.0 - cos_elbow * cos_elbow).sqrt();
        // β = atan2(z, x) − atan2(l sin φ, a + l cos φ), as one atan2.
        let (ny, nx) = (l * sin_elbow, a + l * cos_elbow);
        let beta = (z * nx - x * ny).atan2(x * nx + z * ny);
        let arm = wrap_angle(self.arm_sense * (beta - self.elbow_angle_rad));
        Ok((column, arm))
    }
}

/// Angle wrapped into (−π, π].
pub(crate) fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let w = a - two_pi * (a / two_pi).round();
    if w <= -std::f64::consts::PI { w + two_pi } else { w }
}

/// Newton solve of one chain's two equations for (θc, θa), from `seed`, with at most `max_iterations` steps
/// of at most 0.2 rad each.
pub(crate) fn solve_iterative(
    chain: &Chain,
    p_m: &Vector3<f64>,
    rot: &Matrix3<f64>,
    seed: (f64, f64),
    max_iterations: u32,
    tolerance_m: f64,
) -> Result<(f64, f64), Reach> {
    const MAX_STEP_RAD: f64 = 0.2;
    let (mut column, mut arm) = seed;
    let mut residual_m = f64::INFINITY;
    for _ in 0..=max_iterations {
        let placement = ArmPlacement::new(chain, column, arm);
        let eq = equations::<true>(chain, &placement, p_m, rot);
        residual_m = eq.residual_m.amax();
        if residual_m <= tolerance_m {
            return Ok((wrap_angle(column), wrap_angle(arm)));
        }
        let Some(step) = eq.b_block.lu().solve(&(-eq.residual_m)) else { break };
        let scale = (MAX_STEP_RAD / step.amax()).min(1.0);
        column += scale * step.x;
        arm += scale * step.y;
    }
    Err(Reach::NotConverged { residual_m })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_stays_in_half_open_interval() {
        for (a, w) in [
            (0.0, 0.0),
            (std::f64::consts::PI, std::f64::consts::PI),
            (-std::f64::consts::PI, std::f64::consts::PI),
            (7.0, 7.0 - std::f64::consts::TAU),
        ] {
            assert!((wrap_angle(a) - w).abs() < 1e-15, "{a} -> {}", wrap_angle(a));
        }
    }
}
