//! The contact point: known answers for one, two and three walls, an acute corner, held walls, and the exact
//! agreement with a brute-force enumeration and a grid search.
//!
//! Not here: which walls are held (`contact`, `render`).

use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;
use tau_haptics::{Environment, MAX_PROJECTION_DISTANCE_M, ProjectionError, Wall, WallSet, project_onto};

use crate::support::brute_force_projection;

fn plane(point: [f64; 3], normal: [f64; 3]) -> Wall {
    Wall::new(Vector3::from(point), Vector3::from(normal)).unwrap()
}

/// Floor z ≥ 0, wall x ≤ 0, wall y ≤ 0 (a concave box corner at the origin).
fn box_corner() -> [Wall; 3] {
    [plane([0.0; 3], [0.0, 0.0, 1.0]), plane([0.0; 3], [-1.0, 0.0, 0.0]), plane([0.0; 3], [0.0, -1.0, 0.0])]
}

fn check(planes: &[Wall], held: WallSet, x: [f64; 3], expected: [f64; 3], active: &[usize]) {
    let p = project_onto(planes, held, &Vector3::from(x)).unwrap();
    assert!((p.point_m - Vector3::from(expected)).amax() < 1e-15, "x {x:?}: got {:?}", p.point_m);
    assert_eq!(p.active, WallSet::of(active), "x {x:?}");
    check_tangent_projector(planes, &p.active, &p.tangent_projector);
}

/// `Z` is a symmetric idempotent projector that annihilates every active normal.
fn check_tangent_projector(planes: &[Wall], active: &WallSet, z: &Matrix3<f64>) {
    assert!((z * z - z).amax() < 1e-12 && (z - z.transpose()).amax() < 1e-12);
    for i in active.iter() {
        assert!((z * planes[i].normal().into_inner()).amax() < 1e-12, "plane {i}");
    }
    let free_dims = 3 - active.len().min(3);
    assert!((z.trace() - free_dims as f64).abs() < 1e-12, "trace {} for {} active", z.trace(), active.len());
}

#[test]
fn known_answers_for_one_two_and_three_walls() {
    let c = box_corner();
    // Free point: unchanged, nothing active.
    check(&c, WallSet::EMPTY, [-0.003, -0.002, 0.004], [-0.003, -0.002, 0.004], &[]);
    // One wall: the penetration removed along its normal.
    check(&c[..1], WallSet::EMPTY, [0.003, 0.002, -0.004], [0.003, 0.002, 0.0], &[0]);
    // Two walls at 90°: the edge.
    check(&c[..2], WallSet::EMPTY, [0.003, 0.002, -0.004], [0.0, 0.002, 0.0], &[0, 1]);
    // Inside only the floor, near the side wall: the foot point on the floor is admissible.
    check(&c[..2], WallSet::EMPTY, [-0.001, 0.002, -0.004], [-0.001, 0.002, 0.0], &[0]);
    // Three walls: the vertex.
    check(&c, WallSet::EMPTY, [0.003, 0.002, -0.004], [0.0, 0.0, 0.0], &[0, 1, 2]);
    // A slanted wall at 45° with the floor, obtuse free corner: inside both, the closest point is on the slant.
    let slant = [c[0], plane([0.0; 3], [-1.0, 0.0, 1.0])];
    check(&slant, WallSet::EMPTY, [0.002, 0.0, -0.001], [0.0005, 0.0, 0.0005], &[1]);
}

#[test]
fn acute_corner_activates_a_wall_the_tool_does_not_touch() {
    // Free region: z ≥ 0 and z ≤ x·tan(30°)... as half-spaces: the floor and a roof tilted down towards −x.
    // The tool is under the floor, left of the apex: its foot point on the floor would be inside the roof, so the
    // answer is the apex although the tool penetrates the floor only.
    let roof = plane([0.0; 3], [30f64.to_radians().sin(), 0.0, -30f64.to_radians().cos()]);
    let planes = [plane([0.0; 3], [0.0, 0.0, 1.0]), roof];
    let x = Vector3::new(-0.001, 0.0, -0.004);
    assert!(planes[1].signed_distance_m(&x) > 0.0, "the tool is outside the roof");
    check(&planes, WallSet::EMPTY, [-0.001, 0.0, -0.004], [0.0, 0.0, 0.0], &[0, 1]);
}

#[test]
fn held_walls_are_surfaces() {
    let c = box_corner();
    // 1 mm above the held floor (user pulling off): back onto it.
    check(&c[..1], WallSet::of(&[0]), [0.003, 0.002, 0.001], [0.003, 0.002, 0.0], &[0]);
    // Held floor, free side wall not touched: only the floor.
    check(&c[..2], WallSet::of(&[0]), [-0.003, 0.002, 0.001], [-0.003, 0.002, 0.0], &[0]);
    // Held floor, penetrated side wall: the edge.
    check(&c[..2], WallSet::of(&[0]), [0.003, 0.002, 0.001], [0.0, 0.002, 0.0], &[0, 1]);
    // A duplicate of a held wall is redundant, not contradictory.
    let twice = [c[0], c[0]];
    check(&twice, WallSet::of(&[0, 1]), [0.0, 0.0, -0.001], [0.0, 0.0, 0.0], &[0]);
    // Two distinct parallel held walls cannot both be touched.
    let slot = [c[0], plane([0.0, 0.0, 0.01], [0.0, 0.0, -1.0])];
    assert_eq!(project_onto(&slot, WallSet::of(&[0, 1]), &Vector3::zeros()), Err(ProjectionError::Infeasible));
    // Opposing half-spaces with a gap between them: no free point at all.
    let crossed = [plane([0.0; 3], [0.0, 0.0, -1.0]), plane([0.0, 0.0, 0.01], [0.0, 0.0, 1.0])];
    assert_eq!(project_onto(&crossed, WallSet::EMPTY, &Vector3::zeros()), Err(ProjectionError::Infeasible));
    let too_many = vec![c[0]; WallSet::CAPACITY + 1];
    assert_eq!(
        project_onto(&too_many, WallSet::EMPTY, &Vector3::zeros()),
        Err(ProjectionError::TooManyPlanes { count: 33 })
    );
}

#[test]
fn no_admissible_grid_point_is_closer() {
    // Grid search around the answer: every admissible point of a 61³ grid within the answer's distance must
    // be at least as far (the answer is the closest admissible point, not just an admissible one).
    let c = box_corner();
    let roof = plane([0.0; 3], [0.5, 0.3, -0.8]);
    let cases: [(&[Wall], [f64; 3]); 4] = [
        (&c[..2], [0.003, 0.002, -0.004]),
        (&c, [0.003, 0.002, -0.004]),
        (&[c[0], roof], [-0.001, 0.001, -0.004]),
        (&[c[0], c[1], roof], [0.002, -0.003, -0.003]),
    ];
    for (planes, x) in cases {
        let x = Vector3::from(x);
        let p = project_onto(planes, WallSet::EMPTY, &x).unwrap();
        let d = (p.point_m - x).norm();
        let steps = 30;
        let h = 1.2 * d / steps as f64;
        let mut admissible = 0;
        for i in -steps..=steps {
            for j in -steps..=steps {
                for k in -steps..=steps {
                    let g = x + Vector3::new(i as f64, j as f64, k as f64) * h;
                    if planes.iter().all(|w| w.signed_distance_m(&g) >= 0.0) {
                        admissible += 1;
                        assert!((g - x).norm() >= d - 1e-12, "grid point {g:?} closer than {:?}", p.point_m);
                    }
                }
            }
        }
        assert!(admissible > 100, "grid too coarse: {admissible} admissible points");
    }
}

fn unit() -> impl Strategy<Value = Vector3<f64>> {
    prop::array::uniform3(-1.0..=1.0_f64)
        .prop_filter_map("not too short", |v| Some(Vector3::from(v)).filter(|v| v.norm() > 0.2).map(|v| v.normalize()))
}

/// Planes through points near the origin with random normals, a random held subset of at most two.
fn scene() -> impl Strategy<Value = (Vec<Wall>, WallSet, Vector3<f64>)> {
    (
        prop::collection::vec((prop::array::uniform3(-0.005..=0.005_f64), unit()), 1..=6),
        prop::collection::vec(0usize..6, 0..=2),
        prop::array::uniform3(-0.01..=0.01_f64),
    )
        .prop_map(|(planes, held, x)| {
            let walls: Vec<Wall> = planes.iter().map(|(p, n)| Wall::new(Vector3::from(*p), *n).unwrap()).collect();
            let held = WallSet::of(&held.into_iter().filter(|&h| h < walls.len()).collect::<Vec<_>>());
            (walls, held, Vector3::from(x))
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// The dual active-set answer equals the brute-force enumeration of every active set of at most three
    /// planes (KKT check), to 1e-9 relative, and both agree on infeasibility.
    #[test]
    fn agrees_with_brute_force_enumeration((planes, held, x) in scene()) {
        let expected = brute_force_projection(&planes, held, &x);
        let beyond = |y: &Vector3<f64>| (y - x).norm() > 1.01 * MAX_PROJECTION_DISTANCE_M;
        match (project_onto(&planes, held, &x), expected) {
            // The closest point is beyond the bound: refused, as too far or (a vertex so degenerate that the
            // method's dependence test drops a normal: within 1 m of a tool 10 mm from planes 5 mm from the origin
            // every vertex has σ above 5e-3, far from that test's 3e-5) as infeasible.
            (Err(ProjectionError::TooFar { .. } | ProjectionError::Infeasible), Some(y)) if beyond(&y) => {}
            (got, Some(y)) if beyond(&y) => prop_assert!(false, "brute force {:?} is beyond the bound, projection {:?}", y, got),
            (Ok(p), Some(y)) => {
                // Where active planes are nearly parallel the closest point is ill-conditioned: rounding in either
                // method moves it by about ε·|y|/σ², σ the smallest singular value of the active normals (a 13 m
                // corner of planes 2 mrad apart differed by 1e-8 m). Scale the tolerance by that conditioning.
                let normals: Vec<Vector3<f64>> = p.active.iter().map(|j| planes[j].normal().into_inner()).collect();
                let sigma = if normals.is_empty() {
                    1.0
                } else {
                    nalgebra::DMatrix::from_fn(normals.len(), 3, |r, c| normals[r][c]).singular_values().min().max(1e-6)
                };
                let tolerance = 1e-9 * (1.0 + y.norm()) / (sigma * sigma);
                prop_assert!((p.point_m - y).norm() < tolerance, "got {:?}, brute force {:?} (σ {sigma:e})", p.point_m, y);
                for (i, w) in planes.iter().enumerate() {
                    let s = w.signed_distance_m(&p.point_m);
                    prop_assert!(s >= -1e-9, "plane {} violated by {:e}", i, -s);
                    if held.contains(i) {
                        prop_assert!(s.abs() <= 1e-9, "held plane {} missed by {:e}", i, s);
                    }
                }
                // Every held plane is active, unless it duplicates (is parallel to and coincides with) one that is.
                let duplicate = |h: usize| {
                    p.active.iter().any(|j| (planes[j].normal().into_inner() - planes[h].normal().into_inner()).norm() < 1e-4)
                };
                prop_assert!(held.difference(p.active).iter().all(duplicate));
                check_tangent_projector(&planes, &p.active, &p.tangent_projector);
            }
            (Err(ProjectionError::Infeasible), None) => {}
            // Beyond the bound: refused. The brute force may also have lost such a far vertex to rounding (the
            // CI case: its KKT check rejected a 110 m vertex), so `None` is accepted with it.
            (Err(ProjectionError::TooFar { distance_m }), y) => {
                prop_assert!(distance_m > MAX_PROJECTION_DISTANCE_M, "stopped at {distance_m} m");
                if let Some(y) = y {
                    prop_assert!((y - x).norm() > 0.99 * MAX_PROJECTION_DISTANCE_M, "brute force {y:?} is near");
                }
            }
            (got, expected) => prop_assert!(false, "projection {:?}, brute force {:?}", got, expected),
        }
    }
}

/// The case a fresh-clone CI run found (normals to four digits): three walls whose normals are nearly coplanar
/// (smallest singular value 1.8e-5), the tool on two of them and 2.2 mm inside the third. Their only common
/// vertex is 91 m away; the projection refuses it instead of returning it.
fn near_degenerate_vertex() -> [Wall; 3] {
    [
        plane([0.0; 3], [-0.6656, -0.1628, -0.7283]),
        plane([0.0; 3], [0.6893, -0.4963, -0.5278]),
        plane([0.0045, 0.0, 0.0], [0.4957, 0.2683, 0.8260]),
    ]
}

#[test]
fn a_nearly_degenerate_vertex_far_away_is_refused() {
    let planes = near_degenerate_vertex();
    let x = Vector3::zeros();
    let far = brute_force_projection(&planes, WallSet::EMPTY, &x).expect("the brute force finds the far vertex");
    assert!(far.norm() > 50.0, "the vertex is {} m away", far.norm());
    match project_onto(&planes, WallSet::EMPTY, &x) {
        Err(ProjectionError::TooFar { distance_m }) => assert!(distance_m > MAX_PROJECTION_DISTANCE_M),
        other => panic!("expected TooFar, got {other:?}"),
    }
    // Held walls move the tool as far: refused the same way.
    assert!(matches!(project_onto(&planes, WallSet::of(&[0, 2]), &x), Err(ProjectionError::TooFar { .. })));
    // The message says what happened.
    let text = ProjectionError::TooFar { distance_m: 91.0 }.to_string();
    assert!(text.contains("9.100e1 m") && text.contains("nearly degenerate vertex"), "{text}");
}

#[test]
fn placed_in_the_workspace_the_same_walls_are_refused_at_configuration() {
    // The same walls around the workspace centre leave no free point in the box (their free region is a sliver
    // that opens only far away): the environment is refused with a message, not built with a far contact point.
    let ws = crate::support::workspace();
    let walls =
        near_degenerate_vertex().map(|w| Wall::new(ws.center_m + w.point_m(), w.normal().into_inner()).unwrap());
    let err = Environment::new(&walls, &ws).expect_err("no free space in the box");
    assert!(err.to_string().contains("no free space inside the workspace box"), "{err}");
    // Confirmed on a 1 mm grid over the box: no point is outside all three walls.
    let steps = 25;
    let h = ws.half_extent_m / f64::from(steps);
    for i in -steps..=steps {
        for j in -steps..=steps {
            for k in -steps..=steps {
                let g = ws.center_m + Vector3::new(h.x * f64::from(i), h.y * f64::from(j), h.z * f64::from(k));
                assert!(walls.iter().any(|w| w.signed_distance_m(&g) < 0.0), "{g:?} is free");
            }
        }
    }
}
