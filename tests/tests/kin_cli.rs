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
    // Far outside the workspace band, so solved only with --allow-outside (crates/tau/tests/kin_limits.rs).
    let out = run("tau", &["kin", "ik", "--position-m", "0.9,0,0", "--allow-outside"]);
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

#[test]
fn a_non_finite_input_is_named_by_its_element_and_value() {
    for (args, expected) in [
        (&["kin", "ik", "--position-m", "0.14,nan,0"][..], "--position-m: element 2 of 3 is NaN; give three finite"),
        (&["kin", "ik", "--position-m", "0.14,0,0", "--rpy-rad", "0,0,-inf"], "--rpy-rad: element 3 of 3 is -inf"),
        (&["kin", "fk", "--joints-deg", "1,2,3,inf,5,6"], "--joints-deg: element 4 of 6 is inf; give six finite"),
        (&["kin", "ik", "--position-m", "0.14,0"], "--position-m takes three finite comma-separated numbers, got 2"),
        (&["kin", "fk", "--joints-deg", "1,2,3"], "--joints-deg takes six finite comma-separated angles (deg), got 3"),
    ] {
        let out = run("tau", args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(expected), "{args:?}: expected {expected:?} in {err}");
    }
}

#[test]
fn a_workspace_grid_too_fine_is_refused_with_the_step_that_fits() {
    let svg = std::env::temp_dir().join(format!("tau-ws-fine-{}.svg", std::process::id()));
    let out = run("tau", &["kin", "workspace", "--step-mm", "1e-300", "--out", svg.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    let expected = "--step-mm 1.000e-300 gives a grid of inf points over the 70 × 70 × 70 mm box (cube and --band-mm \
                    10); at most 1000000 (SCAN_POINTS_MAX): give --step-mm 0.8 or more, or a smaller --band-mm";
    assert!(err.contains(expected), "{err}");
    for args in [&["--step-mm", "1e-300"][..], &["--step-mm", "0.1"], &["--band-mm", "1e9"], &["--band-mm", "1e300"]] {
        let started = std::time::Instant::now();
        let mut all = vec!["kin", "workspace", "--out", svg.to_str().unwrap()];
        all.extend_from_slice(args);
        let out = run("tau", &all);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("points over the") && err.contains("at most 1000000 (SCAN_POINTS_MAX): give "), "{err}");
        assert!(err.lines().all(|l| l.len() < 400), "numbers are printed readably: {err}");
        assert!(started.elapsed() < std::time::Duration::from_secs(10), "{args:?}");
        assert!(!svg.exists(), "{args:?}");
    }
}
