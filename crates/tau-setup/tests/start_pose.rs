//! The simulated device never starts inside a wall or outside the workspace box (issue 13, item 4, at start-up):
//! a scenario's `start_offset_m` that leaves the box, or enters a `[[wall]]` of the configuration, is refused by
//! `tau_setup::build` (what `taud` and `taud --check` run) with the scenario's file, line and key and the fix.
//!
//! Not here: the operating point itself (`tests/configs/invalid/home-*.toml`, checked by `tau-config`), a
//! scenario's start inside its own walls (`tests/configs/invalid-scenarios/start-inside-wall.toml`).

use std::path::PathBuf;

use tau_setup::DaemonConfig;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The shipped configuration with `walls` appended, its scenario the wall-push one starting at `start_offset_m`.
fn build_error(name: &str, start_offset_m: &str, walls: &str) -> String {
    let dir = std::env::temp_dir().join(format!("tau-setup-start-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = std::fs::read_to_string(repo().join("config/scenarios/wall-push-10n.toml")).unwrap();
    let scenario =
        scenario.replacen("duration_s = 1.2\n", &format!("duration_s = 1.2\nstart_offset_m = {start_offset_m}\n"), 1);
    std::fs::write(dir.join("s.toml"), scenario).unwrap();
    let config = repo().join("config");
    let text = std::fs::read_to_string(config.join("tau.toml")).unwrap();
    let text = text
        .replacen("gain_file = \"gains.json\"", &format!("gain_file = {:?}", config.join("gains.json")), 1)
        .replacen("scenario = \"scenarios/wall-push-10n.toml\"", "scenario = \"s.toml\"", 1)
        + walls;
    std::fs::write(dir.join("tau.toml"), text).unwrap();
    let cfg = DaemonConfig::load(&dir.join("tau.toml")).unwrap_or_else(|e| panic!("{e}"));
    match tau_setup::build(&cfg) {
        Ok(_) => panic!("{name}: the start is refused"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn a_start_outside_the_box_is_refused_with_the_scenario_key() {
    let e = build_error("box", "[0.0, 0.0, 0.03]", "");
    assert!(e.contains("s.toml:8:1: `start_offset_m`: the start is outside the [workspace] box of"), "{e}");
    assert!(e.contains("z = 30 mm, the box spans -25 ..= 25 mm"), "{e}");
    assert!(e.contains("Move the start into the box"), "{e}");
}

#[test]
fn a_start_inside_a_configured_wall_is_refused_with_the_scenario_key() {
    let wall = "\n[[wall]]\npoint_offset_m = [0.0, 0.0, -0.01]\nnormal = [0.0, 0.0, 1.0]\n";
    let e = build_error("wall", "[0.0, 0.0, -0.015]", wall);
    assert!(e.contains("s.toml:8:1: `start_offset_m`: the start is 5 mm inside wall[1] of"), "{e}");
    assert!(e.contains("reverse the normal"), "{e}");
}
