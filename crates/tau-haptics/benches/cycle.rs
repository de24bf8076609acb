//! Criterion benches of one rendering cycle without FK (benched in `tau-kinematics`): collision, contact logic,
//! reference (projection, closed-form IK, inverse Jacobian, force estimate) and the control law, in free space,
//! against one wall, and in a corner of two walls.
//!
//! Not here: timing assertions; the medians are reported with the command that produced them.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{UnitQuaternion, Vector3, Vector6};
use tau_haptics::{ContactConfig, Renderer};
use tau_law::{JointReference, JointState};

#[path = "../tests/common/mod.rs"]
mod common;

fn cycle(c: &mut Criterion) {
    let kin = common::kinematics();
    let centre = tau_kinematics::Geometry::g0().workspace.center_m;
    let gravity_nm = Vector6::new(0.0, 0.12, 0.0, 0.12, 0.0, 0.2);
    let orientation = UnitQuaternion::from_euler_angles(0.03, -0.02, 0.05);
    let twist = Vector6::new(0.02, 0.03, -0.01, 0.0, 0.0, 0.05);
    // Free space; 0.2 mm into the floor; 0.2 mm into both the floor and the side wall.
    for (name, offset_m, walls_in_contact) in [
        ("cycle_free", [0.0, 0.0, 0.0], 0),
        ("cycle_contact_wall", [0.0, 0.004, -0.0102], 1),
        ("cycle_contact_corner", [0.0152, 0.004, -0.0102], 2),
    ] {
        let tcp = tau_kinematics::Pose::new(centre + Vector3::from(offset_m), orientation);
        let m = common::measure(&kin, &tcp, &twist).expect("reachable");
        let mut renderer = Renderer::new(common::environment(), ContactConfig::default()).expect("config");
        let mut law = common::control_law();
        let mut interaction_nm = Vector6::zeros();
        c.bench_function(name, |b| {
            b.iter(|| {
                let out = renderer.step(&kin, black_box(&m), &interaction_nm);
                if let Some(map) = out.integral_projector {
                    let _ = law.remap_integral(&map);
                }
                let reference = out.reference.map(|r| JointReference { q_rad: r.q_rad, qd_rad_per_s: r.qd_rad_per_s });
                let measured = JointState { q_rad: m.q_rad, qd_rad_per_s: m.qd_rad_per_s };
                let torques = law.update(&measured, reference.as_ref(), &gravity_nm, 1.0);
                interaction_nm = torques.interaction_nm;
                torques.command_nm
            })
        });
        // The benched state must be the one named (no release during the bench).
        assert_eq!(renderer.contact().len(), walls_in_contact, "{name}");
    }
}

criterion_group!(benches, cycle);
criterion_main!(benches);
