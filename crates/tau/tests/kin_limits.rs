//! `tau kin ik` refuses what the loop would fault on: a position outside the workspace band (the `[workspace]`
//! box widened by `safety.workspace_margin_m`) and joint angles beyond `safety.joint_rad_min`/`joint_rad_max`,
//! naming the axis and the band or the joint, its angle and the limit (exit 2); `--allow-outside` solves them and
//! lists the reasons under `outside`. A non-finite input is named by its element.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

const CENTRE_X_M: &str = "0.1430452063891017";

fn tau(args: &[&str], config: Option<&Path>) -> (Output, String, serde_json::Value) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_tau"));
    cmd.current_dir(repo()).arg("kin").arg("ik").args(args);
    if let Some(c) = config {
        cmd.arg("--config").arg(c);
    }
    let out = cmd.output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let json = serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null);
    (out, stderr, json)
}

#[test]
fn a_pose_outside_the_workspace_band_is_refused_naming_the_axis_and_the_band() {
    let above = format!("{CENTRE_X_M},0,0.2");
    let (out, err, _) = tau(&["--position-m", &above], None);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(out.stdout.is_empty());
    assert!(
        err.contains(
            "--position-m: z = 200 mm is outside the workspace band -30 ..= 30 mm ([workspace] centre ± \
             half_extent_m, widened by safety.workspace_margin_m 5 mm); the loop faults there. Give a pose inside, \
             or --allow-outside to solve it anyway"
        ),
        "{err}"
    );
    // Two axes out: both named.
    let (out, err, _) = tau(&["--position-m", "0.1,0.04,0"], None);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("x = 100 mm is outside the workspace band 113.045 ..= 173.045 mm"), "{err}");
    assert!(err.contains("y = 40 mm is outside the workspace band -30 ..= 30 mm"), "{err}");
    // Just inside the band (29 mm above the centre, beyond the 25 mm box but within the 5 mm margin): solved.
    let (out, err, json) = tau(&["--position-m", &format!("{CENTRE_X_M},0,0.029")], None);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert_eq!(json["outside"], serde_json::json!([]));
}

#[test]
fn allow_outside_solves_it_and_lists_the_workspace_and_the_joint_limit() {
    // The case: 200 mm above the centre, q6 = 2.28 rad against the 1.6 rad limit.
    let above = format!("{CENTRE_X_M},0,0.2");
    let (out, err, json) = tau(&["--position-m", &above, "--allow-outside"], None);
    assert_eq!(out.status.code(), Some(0), "{err}");
    let q6 = json["joints_rad"][5].as_f64().unwrap();
    assert!((q6 - 2.284394).abs() < 1e-6, "{json}");
    let outside: Vec<&str> = json["outside"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert_eq!(outside.len(), 2, "{json}");
    assert!(outside[0].starts_with("--position-m: z = 200 mm is outside the workspace band"), "{json}");
    assert_eq!(outside[1], "joint 6 (q6) = 2.284394 rad is beyond its limit safety.joint_rad_max[6] = 1.6 rad");
}

#[test]
fn angles_beyond_the_configured_joint_limits_are_refused_naming_the_joint_and_the_limit() {
    // The shipped limits (±1.6 rad) are wide for poses in the workspace; narrower ones on joints 1 and 3 (the
    // home angles, ∓0.866 rad, within them) are passed by a yaw of 0.2 rad (q3 = 0.942 rad) or −0.2 (q1).
    let dir = std::env::temp_dir().join(format!("tau-kin-limits-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(repo().join("config/tau.toml")).unwrap();
    let limits = "joint_rad_min = [-1.6, -1.6, -1.6, -1.6, -1.6, -1.6]";
    let maxima = "joint_rad_max = [1.6, 1.6, 1.6, 1.6, 1.6, 1.6]";
    assert!(text.contains(limits) && text.contains(maxima), "config/tau.toml's joint limits");
    let text = text.replacen(limits, "joint_rad_min = [-0.9, -1.6, -1.6, -1.6, -1.6, -1.6]", 1).replacen(
        maxima,
        "joint_rad_max = [1.6, 1.6, 0.9, 1.6, 1.6, 1.6]",
        1,
    );
    let config = dir.join("tau.toml");
    std::fs::write(&config, text).unwrap();
    let centre = format!("{CENTRE_X_M},0,0");
    let (out, err, _) = tau(&["--position-m", &centre, "--rpy-rad", "0,0,0.2"], Some(&config));
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(
            "joint 3 (q3) = 0.941673 rad is beyond its limit safety.joint_rad_max[3] = 0.9 rad; the loop faults there. \
             Give a pose inside, or --allow-outside to solve it anyway"
        ),
        "{err}"
    );
    let (out, err, _) = tau(&["--position-m", &centre, "--rpy-rad", "0,0,-0.2"], Some(&config));
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("joint 1 (q1) = -0.941673 rad is beyond its limit safety.joint_rad_min[1] = -0.9 rad"),
        "{err}"
    );
    let (out, err, json) = tau(&["--position-m", &centre, "--rpy-rad", "0,0,0.2", "--allow-outside"], Some(&config));
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert_eq!(json["outside"].as_array().map(Vec::len), Some(1), "{json}");
    // The home pose is within them.
    let (out, err, _) = tau(&["--position-m", &centre], Some(&config));
    assert_eq!(out.status.code(), Some(0), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_non_finite_input_is_named_by_its_element() {
    for (args, expected) in [
        (
            &["--position-m", "0.14,nan,0"][..],
            "--position-m: element 2 of 3 is NaN; give three finite comma-separated numbers",
        ),
        (&["--position-m", "nan,0,0", "--allow-outside"], "--position-m: element 1 of 3 is NaN"),
        (&["--position-m", "0.14,0,0", "--rpy-rad", "0,inf,0"], "--rpy-rad: element 2 of 3 is inf"),
    ] {
        let (out, err, _) = tau(args, None);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(err.contains(expected), "{args:?}: expected {expected:?} in {err}");
    }
}
