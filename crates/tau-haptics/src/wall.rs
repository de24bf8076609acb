//! A wall is a half-space: a point on its surface and an outward unit normal pointing into free space, and
//! optionally a Coulomb friction on its surface ([`Friction`]; frictionless by default).
//! [`WallSet`] is a fixed-capacity set of wall indices (a bit mask), the currency of the contact logic.
//!
//! Not here: the collection of walls and the workspace boundary (`environment.rs`), projection (`projection.rs`).

use nalgebra::{Unit, Vector3};

/// A planar virtual wall. Free space is `n · (x − p) ≥ 0`; a point with `n · (x − p) < 0` is inside the wall,
/// by the penetration depth `n · (p − x)` (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wall {
    point_m: Vector3<f64>,
    normal: Unit<Vector3<f64>>,
    friction: Option<Friction>,
}

/// Coulomb friction on a wall's surface with a stick–slip model (`Renderer`): the tool sticks while the
/// tangential force holding it stays within `static_coefficient` × the normal force, and slides against
/// `kinetic_coefficient` × the normal force once it exceeds it, until it slows below the stick speed again.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Friction {
    /// μ_s: the stick limit, tangential over normal force.
    pub static_coefficient: f64,
    /// μ_k: the sliding friction, tangential over normal force (at most μ_s).
    pub kinetic_coefficient: f64,
}

/// The largest friction coefficient accepted (a wall that holds the tool against twice its normal force is
/// already glue; more is a typo).
pub const FRICTION_COEFFICIENT_MAX: f64 = 2.0;

/// Why a friction was refused.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum FrictionError {
    /// A coefficient outside `[0, FRICTION_COEFFICIENT_MAX]` or not finite.
    #[error(
        "friction coefficients must lie in [0, {FRICTION_COEFFICIENT_MAX}], got static {static_coefficient}, kinetic {kinetic_coefficient}"
    )]
    Range {
        /// μ_s given.
        static_coefficient: f64,
        /// μ_k given.
        kinetic_coefficient: f64,
    },
    /// μ_k above μ_s (sliding would need more force than breaking away).
    #[error(
        "the kinetic friction coefficient ({kinetic_coefficient}) must not exceed the static one ({static_coefficient})"
    )]
    KineticAboveStatic {
        /// μ_s given.
        static_coefficient: f64,
        /// μ_k given.
        kinetic_coefficient: f64,
    },
}

impl Friction {
    /// Checked coefficients.
    ///
    /// # Errors
    /// [`FrictionError`].
    pub fn new(static_coefficient: f64, kinetic_coefficient: f64) -> Result<Friction, FrictionError> {
        let ok = |c: f64| (0.0..=FRICTION_COEFFICIENT_MAX).contains(&c);
        if !(ok(static_coefficient) && ok(kinetic_coefficient)) {
            return Err(FrictionError::Range { static_coefficient, kinetic_coefficient });
        }
        if kinetic_coefficient > static_coefficient {
            return Err(FrictionError::KineticAboveStatic { static_coefficient, kinetic_coefficient });
        }
        Ok(Friction { static_coefficient, kinetic_coefficient })
    }
}

/// Why a wall could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum WallError {
    /// The point or the normal has a NaN or infinite component.
    #[error("a wall's point and normal must be finite")]
    NonFinite,
    /// The normal is (numerically) zero, so it has no direction.
    #[error("a wall's normal must not be zero (it is normalised, so any length above 1e-9 will do)")]
    ZeroNormal,
}

impl Wall {
    /// A wall through `point_m` (m, world frame) with outward normal `normal` (normalised here; any length).
    ///
    /// # Errors
    /// [`WallError::NonFinite`], [`WallError::ZeroNormal`].
    pub fn new(point_m: Vector3<f64>, normal: Vector3<f64>) -> Result<Wall, WallError> {
        if !(point_m.iter().all(|v| v.is_finite()) && normal.iter().all(|v| v.is_finite())) {
            return Err(WallError::NonFinite);
        }
        let normal = Unit::try_new(normal, 1e-9).ok_or(WallError::ZeroNormal)?;
        Ok(Wall { point_m, normal, friction: None })
    }

    /// The same wall with friction on its surface (`None`: frictionless).
    #[must_use]
    pub fn with_friction(self, friction: Option<Friction>) -> Wall {
        Wall { friction, ..self }
    }

    /// Its surface friction, if any.
    pub fn friction(&self) -> Option<Friction> {
        self.friction
    }

    /// A point on the surface (m).
    pub fn point_m(&self) -> Vector3<f64> {
        self.point_m
    }

    /// The outward unit normal (into free space).
    pub fn normal(&self) -> Unit<Vector3<f64>> {
        self.normal
    }

    /// Signed distance of `x_m` from the surface (m): positive in free space, negative inside the wall.
    pub fn signed_distance_m(&self, x_m: &Vector3<f64>) -> f64 {
        self.normal.dot(&(x_m - self.point_m))
    }

    /// Penetration depth of `x_m` (m): positive inside the wall, negative in free space.
    pub fn penetration_m(&self, x_m: &Vector3<f64>) -> f64 {
        -self.signed_distance_m(x_m)
    }
}

/// A set of wall indices below [`WallSet::CAPACITY`], stored as a bit mask: `Copy`, no allocation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct WallSet(u32);

impl WallSet {
    /// Largest number of distinct indices (0 ..= 31).
    pub const CAPACITY: usize = 32;
    /// The empty set.
    pub const EMPTY: WallSet = WallSet(0);

    /// The set of the given indices; indices at or above [`WallSet::CAPACITY`] are ignored.
    pub fn of(indices: &[usize]) -> WallSet {
        indices.iter().fold(WallSet::EMPTY, |s, &i| s.with(i))
    }

    /// This set plus `index` (unchanged if `index` ≥ [`WallSet::CAPACITY`]).
    #[must_use]
    pub fn with(self, index: usize) -> WallSet {
        if index < Self::CAPACITY { WallSet(self.0 | (1 << index)) } else { self }
    }

    /// This set without `index`.
    #[must_use]
    pub fn without(self, index: usize) -> WallSet {
        if index < Self::CAPACITY { WallSet(self.0 & !(1 << index)) } else { self }
    }

    /// Whether `index` is in the set.
    pub fn contains(self, index: usize) -> bool {
        index < Self::CAPACITY && self.0 & (1 << index) != 0
    }

    /// Number of indices in the set.
    pub fn len(self) -> usize {
        self.0.count_ones() as usize
    }

    /// Whether the set is empty.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Indices in either set.
    #[must_use]
    pub fn union(self, other: WallSet) -> WallSet {
        WallSet(self.0 | other.0)
    }

    /// Indices in this set and not in `other`.
    #[must_use]
    pub fn difference(self, other: WallSet) -> WallSet {
        WallSet(self.0 & !other.0)
    }

    /// Indices in both sets.
    #[must_use]
    pub fn intersection(self, other: WallSet) -> WallSet {
        WallSet(self.0 & other.0)
    }

    /// The raw bit mask (bit `i` set for index `i`), e.g. for telemetry.
    pub fn bits(self) -> u32 {
        self.0
    }

    /// The indices in increasing order (at most [`WallSet::CAPACITY`] of them).
    pub fn iter(self) -> impl Iterator<Item = usize> {
        let mut rest = self.0;
        std::iter::from_fn(move || {
            if rest == 0 {
                return None;
            }
            let i = rest.trailing_zeros() as usize;
            rest &= rest - 1;
            Some(i)
        })
    }
}
