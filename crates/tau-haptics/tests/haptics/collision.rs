//! Walls, the environment and collision: penetration depth for walls at arbitrary normals, the boundary faces,
//! the configuration-time errors.
//!
//! Not here: the contact point (`projection`).

use nalgebra::Vector3;
use proptest::prelude::*;
use tau_haptics::{
    BOUNDARY_WALLS, Environment, EnvironmentError, MAX_WALLS, ProjectionError, Wall, WallError, WallSet,
};

use crate::support::{at, corner_environment, floor, side, wall, workspace};

fn unit_vector() -> impl Strategy<Value = Vector3<f64>> {
    prop::array::uniform3(-1.0..=1.0_f64).prop_filter_map("not too short", |v| {
        let v = Vector3::from(v);
        (v.norm() > 0.1).then(|| v.normalize())
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    /// A point `s` along the normal from the surface plus any tangential offset penetrates by exactly `−s`,
    /// whatever the normal's direction and length.
    #[test]
    fn penetration_is_the_signed_depth_along_the_normal(
        n in unit_vector(),
        length in 0.01..100.0_f64,
        offset in prop::array::uniform3(-0.02..=0.02_f64),
        s in -0.03..0.03_f64,
        tangent in prop::array::uniform3(-0.05..=0.05_f64),
    ) {
        let w = Wall::new(at(offset), n * length).unwrap();
        let t = Vector3::from(tangent);
        let t = t - n * n.dot(&t);
        let x = w.point_m() + n * s + t;
        prop_assert!((w.normal().into_inner() - n).norm() < 1e-15);
        prop_assert!((w.penetration_m(&x) + s).abs() < 1e-15, "{} vs {}", w.penetration_m(&x), -s);
        prop_assert_eq!(w.signed_distance_m(&x), -w.penetration_m(&x));

        let env = Environment::new(&[w], &workspace()).unwrap();
        let c = env.collide(&x);
        prop_assert_eq!(c.penetration_m().len(), 1 + BOUNDARY_WALLS);
        prop_assert_eq!(c.penetration_m()[0], w.penetration_m(&x));
        for (i, d) in c.penetration_m().iter().enumerate() {
            prop_assert_eq!(c.penetrating().contains(i), *d > 0.0);
        }
    }
}

#[test]
fn boundary_faces_face_into_the_cube() {
    let env = corner_environment();
    assert_eq!(env.planes().len(), 2 + BOUNDARY_WALLS);
    assert_eq!(env.virtual_walls(), &[floor(), side()]);
    assert!(!env.is_boundary(1) && env.is_boundary(2) && env.is_boundary(7) && !env.is_boundary(8));
    // The centre is 25 mm inside every face.
    let c = env.collide(&at([0.0; 3]));
    for (i, d) in c.penetration_m().iter().enumerate().skip(2) {
        assert!((d + 0.025).abs() < 1e-15, "face {i}: {d}");
    }
    // Faces in the order x−, x+, y−, y+, z−, z+: 1 mm beyond each face penetrates exactly that face by 1 mm.
    for (face, offset) in [
        [-0.026, 0.0, 0.0],
        [0.026, 0.0, 0.0],
        [0.0, -0.026, 0.0],
        [0.0, 0.026, 0.0],
        [0.0, 0.0, -0.026],
        [0.0, 0.0, 0.026],
    ]
    .iter()
    .enumerate()
    {
        let env = Environment::new(&[], &workspace()).unwrap();
        let c = env.collide(&at(*offset));
        assert_eq!(c.penetrating(), WallSet::of(&[face]), "face {face}");
        assert!((c.penetration_m()[face] - 0.001).abs() < 1e-15);
        assert_eq!(c.deepest().map(|(i, _)| i), Some(face));
    }
}

#[test]
fn deepest_penetration_in_a_corner() {
    let env = corner_environment();
    // 2 mm into the floor, 3 mm into the side wall.
    let c = env.collide(&at([0.018, 0.0, -0.012]));
    assert_eq!(c.penetrating(), WallSet::of(&[0, 1]));
    let (i, d) = c.deepest().unwrap();
    assert_eq!(i, 1);
    assert!((d - 0.003).abs() < 1e-15);
    assert_eq!(env.collide(&at([0.0; 3])).deepest(), None);
}

#[test]
fn configuration_errors() {
    let ws = workspace();
    assert_eq!(Wall::new(Vector3::zeros(), Vector3::zeros()), Err(WallError::ZeroNormal));
    assert_eq!(Wall::new(Vector3::new(f64::NAN, 0.0, 0.0), Vector3::z()), Err(WallError::NonFinite));
    assert_eq!(Wall::new(Vector3::zeros(), Vector3::new(0.0, f64::INFINITY, 0.0)), Err(WallError::NonFinite));

    let many = vec![floor(); MAX_WALLS + 1];
    let e = Environment::new(&many, &ws).unwrap_err();
    assert_eq!(e, EnvironmentError::TooManyWalls { given: 17, max: 16 });
    assert_eq!(e.to_string(), "17 virtual walls given, at most 16 are supported");
    assert!(Environment::new(&many[..MAX_WALLS], &ws).is_ok());

    let mut flat = ws.clone();
    flat.half_extent_m.y = 0.0;
    assert_eq!(Environment::new(&[], &flat), Err(EnvironmentError::InvalidWorkspace));

    // A wall whose free side lies entirely above the cube leaves no free space in it.
    let lid = wall([0.0, 0.0, 0.03], [0.0, 0.0, 1.0]);
    let e = Environment::new(&[lid], &ws).unwrap_err();
    assert_eq!(e, EnvironmentError::EmptyFreeSpace(ProjectionError::Infeasible));
    assert!(e.to_string().contains("no free space"), "{e}");
}

/// Replacing the walls keeps the boundary faces and gives the same planes as building from scratch.
#[test]
fn with_walls_equals_a_fresh_environment_with_the_same_boundary() {
    let ws = workspace();
    let two = [floor(), side()];
    let start = Environment::new(&two, &ws).unwrap();
    for walls in [&[][..], &[floor()][..], &[side(), floor()][..]] {
        let replaced = start.with_walls(walls).unwrap();
        assert_eq!(replaced, Environment::new(walls, &ws).unwrap(), "{} walls", walls.len());
        assert_eq!(replaced.virtual_walls().len(), walls.len());
    }
    let too_many = [floor(); MAX_WALLS + 1];
    assert_eq!(
        start.with_walls(&too_many),
        Err(EnvironmentError::TooManyWalls { given: MAX_WALLS + 1, max: MAX_WALLS })
    );
}
