//! The virtual environment: up to [`MAX_WALLS`] virtual walls plus the workspace boundary as six inward-facing
//! walls, in one fixed-capacity array; collision of a point against all of them.
//!
//! Not here: what a collision means for the contact (`contact.rs`, `render.rs`).

use nalgebra::Vector3;
use tau_kinematics::Workspace;

use crate::projection::{Projection, ProjectionError, project_onto};
use crate::wall::{Wall, WallSet};

/// Most virtual walls an [`Environment`] holds (beyond the boundary).
pub const MAX_WALLS: usize = 16;
/// The workspace box as walls: its six faces.
pub const BOUNDARY_WALLS: usize = 6;
/// Most planes an [`Environment`] holds: virtual walls and boundary.
pub const MAX_PLANES: usize = MAX_WALLS + BOUNDARY_WALLS;

const _: () = assert!(MAX_PLANES <= WallSet::CAPACITY);

/// Why an environment was rejected.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum EnvironmentError {
    /// More virtual walls than the fixed capacity.
    #[error("{given} virtual walls given, at most {max} are supported")]
    TooManyWalls {
        /// Walls given.
        given: usize,
        /// [`MAX_WALLS`].
        max: usize,
    },
    /// The workspace box has a non-positive or non-finite extent, or a non-finite centre.
    #[error("the workspace box must have a finite centre and positive, finite half extents")]
    InvalidWorkspace,
    /// No point of the workspace box is outside every wall: the tool would have nowhere to be.
    #[error("the walls leave no free space inside the workspace box ({0})")]
    EmptyFreeSpace(ProjectionError),
}

/// Penetration depths of one point against every plane of an [`Environment`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Collision {
    penetration_m: [f64; MAX_PLANES],
    count: usize,
    penetrating: WallSet,
}

impl Collision {
    /// Penetration depth (m) against each plane, in [`Environment::planes`] order: positive inside the wall.
    pub fn penetration_m(&self) -> &[f64] {
        &self.penetration_m[..self.count]
    }

    /// The planes the point is strictly inside.
    pub fn penetrating(&self) -> WallSet {
        self.penetrating
    }

    /// The plane with the largest penetration and its depth (m), if the point is inside any.
    pub fn deepest(&self) -> Option<(usize, f64)> {
        self.penetrating.iter().map(|i| (i, self.penetration_m[i])).fold(None, |best, (i, d)| match best {
            Some((_, b)) if b >= d => best,
            _ => Some((i, d)),
        })
    }
}

/// Virtual walls and the workspace boundary. Plane indices: the virtual walls first, in the order given, then
/// the boundary faces x−, x+, y−, y+, z−, z+ (each facing into the box).
#[derive(Clone, Debug, PartialEq)]
pub struct Environment {
    planes: [Wall; MAX_PLANES],
    count: usize,
    virtual_walls: usize,
}

impl Environment {
    /// Builds the environment at configuration time.
    ///
    /// # Errors
    /// [`EnvironmentError::TooManyWalls`] beyond [`MAX_WALLS`]; [`EnvironmentError::InvalidWorkspace`];
    /// [`EnvironmentError::EmptyFreeSpace`] when no point of the box is in free space.
    pub fn new(walls: &[Wall], workspace: &Workspace) -> Result<Environment, EnvironmentError> {
        if walls.len() > MAX_WALLS {
            return Err(EnvironmentError::TooManyWalls { given: walls.len(), max: MAX_WALLS });
        }
        let centre_ok = workspace.center_m.iter().all(|v| v.is_finite());
        if !centre_ok || workspace.half_extent_m.iter().any(|h| !(h.is_finite() && *h > 0.0)) {
            return Err(EnvironmentError::InvalidWorkspace);
        }
        let filler = Wall::new(Vector3::zeros(), Vector3::z()).map_err(|_| EnvironmentError::InvalidWorkspace)?;
        let mut planes = [filler; MAX_PLANES];
        planes[..walls.len()].copy_from_slice(walls);
        for axis in 0..3 {
            for (side, sign) in [(0, -1.0), (1, 1.0)] {
                let mut point_m = workspace.center_m;
                point_m[axis] += sign * workspace.half_extent_m[axis];
                let mut normal = Vector3::zeros();
                normal[axis] = -sign;
                planes[walls.len() + 2 * axis + side] =
                    Wall::new(point_m, normal).map_err(|_| EnvironmentError::InvalidWorkspace)?;
            }
        }
        let env = Environment { planes, count: walls.len() + BOUNDARY_WALLS, virtual_walls: walls.len() };
        env.project(&workspace.center_m, WallSet::EMPTY).map_err(EnvironmentError::EmptyFreeSpace)?;
        Ok(env)
    }

    /// The same workspace boundary with `walls` as the virtual walls (at a cycle boundary: no allocation).
    ///
    /// # Errors
    /// [`EnvironmentError::TooManyWalls`] beyond [`MAX_WALLS`]; [`EnvironmentError::EmptyFreeSpace`] when no
    /// point of the box is in free space.
    pub fn with_walls(&self, walls: &[Wall]) -> Result<Environment, EnvironmentError> {
        if walls.len() > MAX_WALLS {
            return Err(EnvironmentError::TooManyWalls { given: walls.len(), max: MAX_WALLS });
        }
        let mut boundary = [self.planes[0]; BOUNDARY_WALLS];
        boundary.copy_from_slice(&self.planes[self.virtual_walls..self.count]);
        let filler = Wall::new(Vector3::zeros(), Vector3::z()).map_err(|_| EnvironmentError::InvalidWorkspace)?;
        let mut planes = [filler; MAX_PLANES];
        planes[..walls.len()].copy_from_slice(walls);
        planes[walls.len()..walls.len() + BOUNDARY_WALLS].copy_from_slice(&boundary);
        // The box centre: the mean of the six faces' points (each face's point is the centre moved along one axis).
        let centre_m = boundary.iter().fold(Vector3::zeros(), |acc, w| acc + w.point_m()) / BOUNDARY_WALLS as f64;
        let env = Environment { planes, count: walls.len() + BOUNDARY_WALLS, virtual_walls: walls.len() };
        env.project(&centre_m, WallSet::EMPTY).map_err(EnvironmentError::EmptyFreeSpace)?;
        Ok(env)
    }

    /// Every plane: the virtual walls, then the six boundary faces.
    pub fn planes(&self) -> &[Wall] {
        &self.planes[..self.count]
    }

    /// The virtual walls only (indices `0 .. virtual_walls().len()`).
    pub fn virtual_walls(&self) -> &[Wall] {
        &self.planes[..self.virtual_walls]
    }

    /// Whether plane `index` is a face of the workspace boundary.
    pub fn is_boundary(&self, index: usize) -> bool {
        (self.virtual_walls..self.count).contains(&index)
    }

    /// Penetration of `point_m` against every plane (one dot product each).
    pub fn collide(&self, point_m: &Vector3<f64>) -> Collision {
        let mut penetration_m = [0.0; MAX_PLANES];
        let mut penetrating = WallSet::EMPTY;
        for (i, wall) in self.planes().iter().enumerate() {
            penetration_m[i] = wall.penetration_m(point_m);
            if penetration_m[i] > 0.0 {
                penetrating = penetrating.with(i);
            }
        }
        Collision { penetration_m, count: self.count, penetrating }
    }

    /// The closest point to `point_m` that lies on every plane in `held` and in the free half-space of every
    /// other plane (see [`project_onto`]).
    ///
    /// # Errors
    /// As [`project_onto`].
    pub fn project(&self, point_m: &Vector3<f64>, held: WallSet) -> Result<Projection, ProjectionError> {
        project_onto(self.planes(), held, point_m)
    }
}
