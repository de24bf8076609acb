#![allow(missing_docs)]
mod common;
use common::*;
use nalgebra::{Vector3, Vector6};
use std::hint::black_box;
use std::time::Instant;
use tau_dynamics::State;
#[test]
fn timing() {
    let which = std::env::var("PROBE").unwrap_or_default();
    let model = model();
    let pose = pose_near_home(&model, [0.01, -0.008, 0.012], [0.05, -0.08, 0.1]);
    let state = State { platform: pose, twist: Vector6::new(0.05, -0.03, 0.02, 0.5, -0.3, 0.4) };
    let tau = model.equilibrium_torques(&pose).unwrap();
    let f = Vector3::new(1.0, 0.0, -2.0);
    let n: u32 = std::env::var("N").ok().and_then(|s| s.parse().ok()).unwrap_or(1_000_000);
    let t = Instant::now();
    for _ in 0..n {
        match which.as_str() {
            "terms" => {
                black_box(model.equations_of_motion(black_box(&state)).ok());
            }
            "accel" => {
                black_box(model.accelerations(black_box(&state), &tau, &f).ok());
            }
            "joints" => {
                black_box(model.joints(black_box(&pose)).ok());
            }
            "step" => {
                black_box(model.step(black_box(&state), &tau, &f, 1e-4).ok());
            }
            _ => {}
        }
    }
    eprintln!("{which}: {:.0} ns", t.elapsed().as_nanos() as f64 / n as f64);
}
