//! Every rejected configuration in `tests/configs/invalid/` is a fixture whose second line says the expected
//! message (`# expect: …`); the shipped `config/tau.toml` is valid and is the G0 geometry.
//!
//! Not here: the kinematics of the loaded geometry (tested in `tau-kinematics`).

use std::path::PathBuf;

use tau_config::Config;
use tau_kinematics::Geometry;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn every_invalid_fixture_is_rejected_with_its_message() {
    let dir = repo().join("tests/configs/invalid");
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).expect("fixture folder") {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let expect = text
            .lines()
            .find_map(|l| l.strip_prefix("# expect: "))
            .unwrap_or_else(|| panic!("{} has no `# expect:` line", path.display()));
        let err = Config::load(&path).expect_err(&format!("{} must be rejected", path.display()));
        let shown = err.to_string();
        assert!(shown.contains(expect), "{}:\n  expected: {expect}\n  got:      {shown}", path.display());
        checked += 1;
    }
    assert!(checked >= 10, "only {checked} fixtures");
}

#[test]
fn shipped_config_is_g0() {
    let config = Config::load(&repo().join("config/tau.toml")).expect("config/tau.toml is valid");
    let got = config.kinematics.geometry();
    let g0 = Geometry::g0();
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-15 * (1.0 + b.abs());
    for (a, b) in got.chains.iter().zip(g0.chains.iter()) {
        assert!(close(a.pivot_z_m, b.pivot_z_m));
        let (tau_kinematics::Link::Elbow(x), tau_kinematics::Link::Elbow(y)) = (&a.link, &b.link) else {
            panic!("G0 chains have elbows")
        };
        assert!(close(x.offset_m, y.offset_m) && close(x.length_m, y.length_m) && x.branch == y.branch);
        assert!((x.s_in_platform_m - y.s_in_platform_m).amax() < 1e-15);
        assert!((x.elbow_in_arm_m - y.elbow_in_arm_m).amax() < 1e-15);
        assert_eq!(a.arm_axis_in_revolving, b.arm_axis_in_revolving);
    }
    assert!((got.home.position_m - g0.home.position_m).amax() < 1e-15);
    assert_eq!(got.solver, g0.solver);
    assert_eq!(got.workspace, g0.workspace);
    assert_eq!(
        config.dynamics,
        tau_dynamics::DynamicsParams::default(),
        "config/tau.toml [dynamics] is the documented default"
    );
    assert_eq!(config.control.period_s, 1e-3);
    assert_eq!(
        (config.control.q_velocity, config.control.q_angle, config.control.q_integral, config.control.r_torque),
        (1.0, 3e7, 3e9, 1.0),
        "the shipped weights (commit cc3a539: q_angle 3e7 with the delay and the torque-rate weight)"
    );
    let t3 = Geometry::table3_joints();
    assert!((config.kinematics.home_joints() - t3).amax() < 1e-11);
}

#[test]
fn missing_file_names_the_file() {
    let err = Config::load(&repo().join("config/does-not-exist.toml")).unwrap_err();
    assert!(err.to_string().contains("does-not-exist.toml: cannot read the file"), "{err}");
}
