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

/// An unclosed array is reported at the array, not at the next key the parser trips over; a missing comma inside
/// an array that is closed later stays where the parser found it.
#[test]
fn an_unclosed_array_is_reported_where_it_opens() {
    let err = |text: &str| Config::parse(text, std::path::Path::new("t.toml")).unwrap_err().to_string();
    assert_eq!(
        err("a = 1\n[limits]\ntorque_nm_max = [1.0, 2.0\n\n# c\nb = 2\n[t]\nx = 1\n"),
        "t.toml:3:17: `limits.torque_nm_max`: this array is not closed: add the `]` at its end (the parser stopped at \
         line 6: missing comma between array elements, expected `,`)"
    );
    assert_eq!(
        err("a = \"x [\"\nw = [\n  [0, 1]\n  [2, 3]\n]\n"),
        "t.toml:4:3: missing comma between array elements, expected `,`"
    );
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
    // The co-simulation's choice (docs/rendering.md, "The controller"); the thesis's are (1, 1e6, 1e8, 1, —).
    let c = &config.control;
    assert_eq!(
        (c.q_velocity, c.q_angle, c.q_integral, c.r_torque, c.r_torque_rate, c.transport_delay_periods),
        (1.0, 3e7, 3e9, 1.0, 3.0, 1)
    );
    let t3 = Geometry::table3_joints();
    assert!((config.kinematics.home_joints() - t3).amax() < 1e-11);
}

#[test]
fn missing_file_names_the_file() {
    let err = Config::load(&repo().join("config/does-not-exist.toml")).unwrap_err();
    assert!(err.to_string().contains("does-not-exist.toml: cannot read the file"), "{err}");
}
