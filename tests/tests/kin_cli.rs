//! `tau kin` as a user runs it: JSON on stdout with units in the keys, errors on stderr with exit code 2.
//!
//! Not here: the numerics (covered in `tau-kinematics`'s own tests); this checks the tool's contract.

use tau_tests::{json_stdout, run};

fn f(v: &serde_json::Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} missing in {v}"))
}

fn arr(v: &serde_json::Value, key: &str) -> Vec<f64> {
    v[key].as_array().unwrap_or_else(|| panic!("{key} missing in {v}")).iter().map(|x| x.as_f64().unwrap()).collect()
}

#[test]
fn fk_at_table3_is_the_level_workspace_centre() {
    let out = run("tau", &["kin", "fk", "--joints-deg", "-49.6425,0,49.6425,0,0,24"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v = json_stdout(&out);
    let p = arr(&v, "position_m");
    let rpy = arr(&v, "rpy_rad");
    assert!((p[0] - 0.143_045_206_389_101_7).abs() < 1e-12 && p[1].abs() < 1e-12 && p[2].abs() < 1e-12, "{p:?}");
    assert!(rpy[0].abs() < 1e-9 && rpy[1].abs() < 1e-9, "{rpy:?}");
    assert!(f(&v, "residual") < 1e-12);
    assert!((f(&v, "condition") - 2.31).abs() < 0.01);
    assert!(v["iterations"].as_u64().is_some());
}

#[test]
fn ik_of_the_operating_point_gives_table3_back() {
    let out = run("tau", &["kin", "ik", "--position-m", "0.1430452063891017,0,0", "--rpy-rad", "0,0,0"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let q = arr(&json_stdout(&out), "joints_deg");
    let t3 = [-49.6425, 0.0, 49.6425, 0.0, 0.0, 24.0];
    for (a, b) in q.iter().zip(t3) {
        assert!((a - b).abs() < 1e-9, "{q:?}");
    }
}

#[test]
fn unreachable_pose_fails_with_reason_on_stderr() {
    let out = run("tau", &["kin", "ik", "--position-m", "0.9,0,0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("chain 1") && err.contains("mm beyond its full reach"), "{err}");
}

#[test]
fn bad_arguments_and_config_are_rejected() {
    let out = run("tau", &["kin", "fk", "--joints-deg", "1,2,3"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("six"));
    let bad = tau_tests::workspace_root().join("tests/configs/invalid/unknown-key.toml");
    let out =
        run("tau", &["kin", "fk", "--joints-deg", "-49.6425,0,49.6425,0,0,24", "--config", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown-key.toml:62:1: `geometry.chain[2].elbow.lenght_m`"));
}

#[test]
fn every_subcommand_has_help() {
    for args in [
        &["--help"][..],
        &["kin", "--help"],
        &["kin", "fk", "--help"],
        &["kin", "ik", "--help"],
        &["kin", "workspace", "--help"],
    ] {
        let out = run("tau", args);
        assert!(out.status.success(), "{args:?}");
        assert!(String::from_utf8_lossy(&out.stdout).contains("Usage"), "{args:?}");
    }
}

#[test]
fn workspace_scan_writes_a_plot_and_reports_the_worst_condition() {
    let dir = std::env::temp_dir().join(format!("tau-ws-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let svg = dir.join("ws.svg");
    let out = run("tau", &["kin", "workspace", "--step-mm", "12.5", "--out", svg.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v = json_stdout(&out);
    assert_eq!(v["cube_unreachable"].as_u64(), Some(0));
    let worst = f(&v, "worst_condition_in_cube");
    assert!(worst > 2.31 && worst < 3.5, "{worst}");
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg") && text.contains("condition"));
    std::fs::remove_dir_all(&dir).ok();
}

/// The committed workspace figure is what `tau kin workspace` produces today.
#[test]
fn committed_workspace_figure_is_current() {
    let dir = std::env::temp_dir().join(format!("tau-ws-fig-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let svg = dir.join("workspace.svg");
    let out = run("tau", &["kin", "workspace", "--out", svg.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let fresh = std::fs::read_to_string(&svg).unwrap();
    let committed = std::fs::read_to_string(tau_tests::workspace_root().join("docs/figures/workspace.svg")).unwrap();
    assert!(
        fresh == committed,
        "docs/figures/workspace.svg is stale: regenerate it with `tau kin workspace --out docs/figures/workspace.svg`"
    );
    std::fs::remove_dir_all(&dir).ok();
}
