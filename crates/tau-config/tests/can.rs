//! `[device.can]` files: the shipped `config/can-*.toml` are valid; every fixture in
//! `tests/configs/invalid/can/` is rejected with the message on its second line (`# expect: …`), which names the
//! file, line, column and key.
//!
//! Not here: the protocol's own checks and figures (`tau-protocol`'s tests).

use std::path::PathBuf;

use tau_config::can::load_can;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn every_invalid_can_fixture_is_rejected_with_its_message() {
    let dir = repo().join("tests/configs/invalid/can");
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).expect("fixture folder") {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let expect = text.lines().nth(1).and_then(|l| l.strip_prefix("# expect: ")).unwrap_or_else(|| {
            panic!("{}: line 2 must be `# expect: …`", path.display());
        });
        let err = load_can(&path).expect_err(&format!("{} must be rejected", path.display()));
        let shown = err.to_string();
        assert!(shown.contains(expect), "{}:\n  expected: {expect}\n  got:      {shown}", path.display());
        checked += 1;
    }
    assert!(checked >= 7, "only {checked} fixtures");
}

#[test]
fn shipped_can_configs_are_valid() {
    for kind in ["classic", "fd"] {
        let path = repo().join(format!("config/can-{kind}.toml"));
        let settings = load_can(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(settings.interface, "can0");
        assert!(settings.plan.bus_load().fraction() < settings.bus_load_budget);
    }
}

#[test]
fn shipped_can_configs_are_complete_daemon_configs_with_tau_toml_model() {
    let tau = std::fs::read_to_string(repo().join("config/tau.toml")).unwrap();
    // The model's sections, [geometry] to [limits]; the daemon's sections below them are each rig's own (the
    // CAN rigs soft-start, the simulated device of config/tau.toml starts held).
    let model = &tau[tau.find("[geometry]").unwrap()..tau.find("\n# ---- The daemon").unwrap()];
    for kind in ["classic", "fd"] {
        let path = repo().join(format!("config/can-{kind}.toml"));
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.contains(model),
            "{}: the model's sections ([geometry] to [limits]) must be config/tau.toml's",
            path.display()
        );
        let c = tau_config::Config::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let tau_config::DeviceSettings::Can(can) = &c.daemon.device else {
            panic!("{}: kind = \"can\"", path.display())
        };
        assert_eq!(**can, load_can(&path).unwrap(), "the daemon and the tools read the same plan");
        assert!(c.daemon.safety.soft_start_s >= 1.0, "{}: a rig soft-starts for at least 1 s", path.display());
    }
}
