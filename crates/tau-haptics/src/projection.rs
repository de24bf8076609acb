//! The contact point: the closest point to the tool that lies on the held walls' surfaces and outside every
//! other wall, by an exact dual active-set method (Goldfarb–Idnani) specialised to 3-D with identity Hessian.
//!
//! Problem: `min ½‖y − x‖²` subject to `n_i · y = n_i · p_i` for the held walls and `n_i · y ≥ n_i · p_i` for
//! all others. The method starts from `x` (the unconstrained minimum), first moves onto the held planes
//! (equality constraints, least-norm), then repeatedly adds the most violated half-space, taking partial steps
//! that drop an active half-space whose multiplier would turn negative. In 3-D at most three independent
//! normals are active, so the small linear systems are at most 3 × 3. It is exact (not an approximation like
//! alternating projections) and finite; a fixed iteration bound still turns any pathological case into a
//! value ([`ProjectionError::NotConverged`]).
//!
//! Not here: which walls are held (`contact.rs`, `render.rs`).

use nalgebra::{Matrix3, Vector3};

use crate::wall::{Wall, WallSet};

/// A half-space counts as violated when the point is more than this inside it (m).
pub const PROJECTION_TOLERANCE_M: f64 = 1e-12;
/// The farthest a contact point may lie from the tool (m). The TAU's workspace is a 50 mm cube, so no wall set
/// that leaves free space near the tool has its closest point a metre away; such an answer comes only from
/// walls meeting at a nearly degenerate vertex (three normals almost coplanar: a CI case had its vertex 110 m
/// away). It is refused ([`ProjectionError::TooFar`]) rather than returned, and the renderer holds its last
/// reference. The dual method's distance from the tool never decreases, so the search stops as soon as it
/// passes this bound.
pub const MAX_PROJECTION_DISTANCE_M: f64 = 1.0;
/// A new normal whose component orthogonal to the active normals has squared length below this is treated as
/// dependent on them (unit normals: an angle of about 3e-5 rad).
const DEPENDENT_SQ: f64 = 1e-9;

/// Result of [`project_onto`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Projection {
    /// The closest admissible point (m).
    pub point_m: Vector3<f64>,
    /// The planes whose constraint is active at the point: every held plane, plus the half-spaces the point
    /// was pushed onto.
    pub active: WallSet,
    /// Projector onto the directions the active planes leave free (`I − N (NᵀN)⁻¹ Nᵀ`): a velocity mapped through
    /// it slides along every active surface.
    pub tangent_projector: Matrix3<f64>,
}

/// Why no contact point was found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ProjectionError {
    /// More planes than a [`WallSet`] can index.
    TooManyPlanes {
        /// Planes given.
        count: usize,
    },
    /// The held surfaces and the other half-spaces have no common point.
    Infeasible,
    /// The closest admissible point is farther than [`MAX_PROJECTION_DISTANCE_M`] from the tool (walls meeting at
    /// a nearly degenerate vertex).
    TooFar {
        /// Distance from the tool at which the search stopped (m), beyond the bound.
        distance_m: f64,
    },
    /// The iteration bound was reached (not expected for non-degenerate planes).
    NotConverged {
        /// Iterations taken.
        iterations: usize,
    },
}

impl std::fmt::Display for ProjectionError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ProjectionError::TooManyPlanes { count } => {
                write!(f, "contact projection: {count} planes, at most {} supported", WallSet::CAPACITY)
            }
            ProjectionError::Infeasible => {
                f.write_str("contact projection: the held walls and the other walls have no common admissible point")
            }
            ProjectionError::TooFar { distance_m } => write!(
                f,
                "contact projection: the closest admissible point is at least {distance_m:.3e} m from the tool, beyond \
                 the {MAX_PROJECTION_DISTANCE_M} m bound (walls meeting at a nearly degenerate vertex)"
            ),
            ProjectionError::NotConverged { iterations } => {
                write!(f, "contact projection did not converge in {iterations} iterations")
            }
        }
    }
}

impl std::error::Error for ProjectionError {}

/// Up to three linearly independent active constraints with their multipliers.
struct ActiveSet {
    index: [usize; 3],
    normal: [Vector3<f64>; 3],
    multiplier: [f64; 3],
    equality: [bool; 3],
    len: usize,
}

impl ActiveSet {
    fn new() -> ActiveSet {
        ActiveSet { index: [0; 3], normal: [Vector3::zeros(); 3], multiplier: [0.0; 3], equality: [false; 3], len: 0 }
    }

    /// `(NᵀN)⁻¹` padded with the identity beyond `len`, or `None` if the Gram matrix is singular.
    fn gram_inverse(&self) -> Option<Matrix3<f64>> {
        let gram = Matrix3::from_fn(|a, b| match (a < self.len, b < self.len) {
            (true, true) => self.normal[a].dot(&self.normal[b]),
            _ if a == b => 1.0,
            _ => 0.0,
        });
        gram.try_inverse()
    }

    /// Primal direction `z = (I − N (NᵀN)⁻¹ Nᵀ) n` and dual direction `r = (NᵀN)⁻¹ Nᵀ n` for adding `n`.
    fn directions(&self, n: &Vector3<f64>) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let nt_n = Vector3::from_fn(|k, _| if k < self.len { self.normal[k].dot(n) } else { 0.0 });
        let r = self.gram_inverse()? * nt_n;
        let mut z = *n;
        for k in 0..self.len {
            z -= self.normal[k] * r[k];
        }
        Some((z, r))
    }

    /// `I − Σ q_k q_kᵀ` over an orthonormal basis of the active normals (Gram–Schmidt, better conditioned than
    /// forming `N (NᵀN)⁻¹ Nᵀ`); zero when three independent normals are active.
    fn tangent_projector(&self) -> Option<Matrix3<f64>> {
        if self.len == 3 {
            return Some(Matrix3::zeros());
        }
        let mut p = Matrix3::identity();
        let mut basis = [Vector3::zeros(); 2];
        for k in 0..self.len {
            let mut q = self.normal[k];
            for b in &basis[..k] {
                q -= b * b.dot(&q);
            }
            let q = q.try_normalize(1e-12)?;
            basis[k] = q;
            p -= q * q.transpose();
        }
        Some(p)
    }

    fn set(&self) -> WallSet {
        self.index[..self.len].iter().fold(WallSet::EMPTY, |s, &i| s.with(i))
    }

    fn contains(&self, i: usize) -> bool {
        self.index[..self.len].contains(&i)
    }

    /// Multipliers move by `−t r` when the new constraint's multiplier grows by `t`.
    fn step_multipliers(&mut self, t: f64, r: &Vector3<f64>) {
        for k in 0..self.len {
            self.multiplier[k] -= t * r[k];
        }
    }

    fn push(&mut self, index: usize, normal: Vector3<f64>, multiplier: f64, equality: bool) -> bool {
        if self.len == 3 {
            return false;
        }
        let k = self.len;
        (self.index[k], self.normal[k], self.multiplier[k], self.equality[k]) = (index, normal, multiplier, equality);
        self.len += 1;
        true
    }

    fn remove(&mut self, k: usize) {
        let last = self.len - 1;
        self.index.swap(k, last);
        self.normal.swap(k, last);
        self.multiplier.swap(k, last);
        self.equality.swap(k, last);
        self.len = last;
    }
}

/// The closest point to `point_m` on every plane in `held` and in the free half-space of every other plane.
///
/// With `held` empty this is the Euclidean projection onto the free region (the intersection of all free
/// half-spaces). Indices in `held` at or beyond `planes.len()` are ignored. Held planes that are parallel to
/// earlier held ones are skipped when they coincide with them.
///
/// # Errors
/// [`ProjectionError::TooManyPlanes`] beyond [`WallSet::CAPACITY`]; [`ProjectionError::Infeasible`] when the
/// constraints have no common point (e.g. two distinct parallel held planes, or held planes inside another wall
/// everywhere); [`ProjectionError::TooFar`] when the closest point is farther than [`MAX_PROJECTION_DISTANCE_M`];
/// [`ProjectionError::NotConverged`] at the iteration bound `2 · planes + 4`.
pub fn project_onto(planes: &[Wall], held: WallSet, point_m: &Vector3<f64>) -> Result<Projection, ProjectionError> {
    if planes.len() > WallSet::CAPACITY {
        return Err(ProjectionError::TooManyPlanes { count: planes.len() });
    }
    let mut y = *point_m;
    let mut active = ActiveSet::new();
    let too_far = |y: &Vector3<f64>| {
        let distance_m = (y - point_m).norm();
        // NaN (an overflowed step) counts as too far.
        (distance_m.is_nan() || distance_m > MAX_PROJECTION_DISTANCE_M)
            .then_some(ProjectionError::TooFar { distance_m })
    };

    // Held planes: equality constraints, least-norm moves onto each in turn (exact on the affine flat).
    for p in held.iter().filter(|&p| p < planes.len()) {
        let n = planes[p].normal().into_inner();
        let s = planes[p].signed_distance_m(&y);
        let (z, r) = active.directions(&n).ok_or(ProjectionError::Infeasible)?;
        let zz = z.dot(&n);
        if zz <= DEPENDENT_SQ {
            if s.abs() <= PROJECTION_TOLERANCE_M {
                continue;
            }
            return Err(ProjectionError::Infeasible);
        }
        let t = -s / zz;
        y += z * t;
        if let Some(e) = too_far(&y) {
            return Err(e);
        }
        active.step_multipliers(t, &r);
        if !active.push(p, n, t, true) {
            return Err(ProjectionError::Infeasible);
        }
    }

    // Other planes: inequality constraints by the dual active-set method.
    let max_iterations = 2 * planes.len() + 4;
    for iteration in 0..max_iterations {
        let mut violated: Option<(usize, f64)> = None;
        for (i, wall) in planes.iter().enumerate() {
            if held.contains(i) || active.contains(i) {
                continue;
            }
            let s = wall.signed_distance_m(&y);
            if s < -PROJECTION_TOLERANCE_M && violated.is_none_or(|(_, worst)| s < worst) {
                violated = Some((i, s));
            }
        }
        let Some((p, _)) = violated else {
            let tangent_projector = active.tangent_projector().ok_or(ProjectionError::Infeasible)?;
            return Ok(Projection { point_m: y, active: active.set(), tangent_projector });
        };
        let n = planes[p].normal().into_inner();
        let mut multiplier = 0.0;
        let mut added = false;
        // Each pass either adds `p` or drops one of at most three active constraints.
        for _ in 0..4 {
            let (z, r) = active.directions(&n).ok_or(ProjectionError::Infeasible)?;
            let zz = z.dot(&n);
            let mut partial = (f64::INFINITY, None);
            for k in 0..active.len {
                if !active.equality[k] && r[k] > 1e-12 {
                    let t = active.multiplier[k] / r[k];
                    if t < partial.0 {
                        partial = (t, Some(k));
                    }
                }
            }
            let full = if zz > DEPENDENT_SQ { (-planes[p].signed_distance_m(&y) / zz).max(0.0) } else { f64::INFINITY };
            let (partial_t, drop) = partial;
            if full <= partial_t && full.is_finite() {
                y += z * full;
                if let Some(e) = too_far(&y) {
                    return Err(e);
                }
                active.step_multipliers(full, &r);
                multiplier += full;
                if !active.push(p, n, multiplier, false) {
                    return Err(ProjectionError::Infeasible);
                }
                added = true;
                break;
            }
            // A partial step: an active half-space's multiplier reaches zero first; drop it.
            let Some(k) = drop else {
                return Err(ProjectionError::Infeasible);
            };
            if zz > DEPENDENT_SQ {
                y += z * partial_t;
                if let Some(e) = too_far(&y) {
                    return Err(e);
                }
            }
            active.step_multipliers(partial_t, &r);
            multiplier += partial_t;
            active.remove(k);
        }
        if !added {
            return Err(ProjectionError::NotConverged { iterations: iteration + 1 });
        }
    }
    Err(ProjectionError::NotConverged { iterations: max_iterations })
}
