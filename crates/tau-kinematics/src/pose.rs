//! Poses of the moving platform and the roll–pitch–yaw convention.
//!
//! Convention (the ADAMS ROLL/PITCH/YAW measures of the thesis, as stated in `docs/kinematics.md`):
//! `R = Rz(yaw) · Ry(pitch) · Rx(roll)`: roll about the world x axis first, then pitch about world y, then yaw about
//! world z (equivalently body z–y′–x″). Pitch is kept in [−π/2, π/2].
//!
//! Not here: anything about chains or joints.

use nalgebra::{UnitQuaternion, Vector3};

/// A rigid pose: a position in the world frame and an orientation of the platform frame relative to the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Position (m) in the world frame.
    pub position_m: Vector3<f64>,
    /// Orientation of the platform frame in the world frame.
    pub orientation: UnitQuaternion<f64>,
}

impl Pose {
    /// A pose from a position and an orientation.
    pub fn new(position_m: Vector3<f64>, orientation: UnitQuaternion<f64>) -> Pose {
        Pose { position_m, orientation }
    }

    /// A pose from a position and roll, pitch, yaw angles (rad) in this crate's convention.
    pub fn from_rpy(position_m: Vector3<f64>, rpy_rad: Vector3<f64>) -> Pose {
        Pose { position_m, orientation: rpy_to_quaternion(&rpy_rad) }
    }

    /// Rotation angle (rad) between this pose's orientation and `other`'s, accurate for small angles.
    pub fn angle_to(&self, other: &Pose) -> f64 {
        let d = self.orientation.inverse() * other.orientation;
        2.0 * d.imag().norm().atan2(d.scalar().abs())
    }

    /// Roll, pitch, yaw (rad) of the orientation.
    pub fn rpy_rad(&self) -> Vector3<f64> {
        quaternion_to_rpy(&self.orientation)
    }
}

/// `R = Rz(yaw)·Ry(pitch)·Rx(roll)` as a unit quaternion.
pub fn rpy_to_quaternion(rpy_rad: &Vector3<f64>) -> UnitQuaternion<f64> {
    // nalgebra's from_euler_angles(roll, pitch, yaw) builds exactly Rz(yaw)·Ry(pitch)·Rx(roll).
    UnitQuaternion::from_euler_angles(rpy_rad.x, rpy_rad.y, rpy_rad.z)
}

/// Inverse of [`rpy_to_quaternion`]; pitch in [−π/2, π/2].
pub fn quaternion_to_rpy(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let (roll, pitch, yaw) = q.euler_angles();
    Vector3::new(roll, pitch, yaw)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector3};

    #[test]
    fn rpy_matches_the_stated_product_of_rotations() {
        let rpy = Vector3::new(0.1, -0.2, 0.3);
        let expected = Rotation3::from_axis_angle(&Vector3::z_axis(), rpy.z)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), rpy.y)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), rpy.x);
        let got = rpy_to_quaternion(&rpy).to_rotation_matrix();
        assert!((got.matrix() - expected.matrix()).abs().max() < 1e-15);
        let back = quaternion_to_rpy(&rpy_to_quaternion(&rpy));
        assert!((back - rpy).abs().max() < 1e-14, "{back:?}");
    }
}
