//! The shipped scenarios as shipped: each runs, meets its `[expect]` rows, has its acceptance rows evaluated, and
//! regenerates its committed plot (docs/figures/cosim-*.svg, byte for byte; `TAU_BLESS=1` rewrites them). Also:
//! the co-simulation is deterministic (two runs, identical CSV), and a one-point sweep runs end to end.
//!
//! Not here: unit tests of the metrics and the schema (in the crate).

use std::path::{Path, PathBuf};

use tau_setup::{Scenario, Setup};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn setup() -> Setup {
    Setup::load(&root().join("config/tau.toml")).expect("configuration and gains load")
}

fn origin(setup: &Setup) -> [f64; 3] {
    let o = setup.origin().position_m;
    [o.x, o.y, o.z]
}

fn check(setup: &Setup, name: &str) -> Vec<String> {
    let scenario = Scenario::load(&root().join(format!("config/scenarios/{name}.toml"))).expect("scenario parses");
    let run = tau_cosim::run(setup, &scenario, None).expect("scenario runs");
    let metrics = tau_cosim::metrics::evaluate(&scenario, &run, &origin(setup));
    let mut problems: Vec<String> =
        tau_cosim::metrics::check(&scenario.expect, &metrics).into_iter().map(|m| format!("{name}: {m}")).collect();
    let unmet = tau_cosim::metrics::check(&scenario.acceptance, &metrics);
    eprintln!("{name}: acceptance rows not met: {unmet:?}");
    let svg = tau_cosim::output::plot(&scenario.name, &run);
    let figure = root().join(format!("docs/figures/cosim-{name}.svg"));
    if std::env::var_os("TAU_BLESS").is_some() {
        std::fs::write(&figure, &svg).expect("write figure");
    } else if std::fs::read_to_string(&figure).ok().as_deref() != Some(svg.as_str()) {
        problems.push(format!("{name}: {} differs from the regenerated plot (TAU_BLESS=1 rewrites)", figure.display()));
    }
    problems
}

#[test]
fn shipped_scenarios_meet_their_expectations_and_plots_are_current() {
    let setup = setup();
    let names = [
        "wall-push-10n",
        "step-response",
        "step-response-2khz",
        "slide",
        "slide-friction",
        "release",
        "corner",
        "free-space",
        "touch-fast",
    ];
    let problems: Vec<String> = names.iter().flat_map(|n| check(&setup, n)).collect();
    assert!(problems.is_empty(), "{problems:#?}");
}

#[test]
fn every_scenario_file_is_tested() {
    let mut found: Vec<String> = std::fs::read_dir(root().join("config/scenarios"))
        .expect("scenario folder")
        .filter_map(|e| e.ok()?.path().file_stem()?.to_str().map(str::to_string))
        .collect();
    found.sort();
    assert_eq!(
        found,
        [
            "corner",
            "free-space",
            "release",
            "slide",
            "slide-friction",
            "step-response",
            "step-response-2khz",
            "touch-fast",
            "wall-push-10n"
        ]
    );
}

#[test]
fn co_simulation_is_deterministic() {
    let setup = setup();
    let scenario = Scenario::load(&root().join("config/scenarios/wall-push-10n.toml")).expect("scenario");
    let a = tau_cosim::output::csv(&tau_cosim::run(&setup, &scenario, None).expect("run a"));
    let b = tau_cosim::output::csv(&tau_cosim::run(&setup, &scenario, None).expect("run b"));
    assert!(a.lines().count() > 1000);
    assert!(a == b, "two runs of the same scenario gave different CSV");
}

#[test]
fn a_one_point_sweep_runs_and_tabulates() {
    let setup = setup();
    let mut scenario = Scenario::load(&root().join("config/scenarios/wall-push-10n.toml")).expect("scenario");
    scenario.duration_s = 0.8;
    let settings = tau_cosim::sweep::SweepSettings {
        periods_s: vec![1e-3],
        q_angles: vec![1e6],
        stiffnesses_n_per_m: vec![1e3],
        damping_n_s_per_m: 5.0,
    };
    let points = tau_cosim::sweep::sweep(&setup, &scenario, &settings).expect("sweep");
    assert_eq!(points.len(), 2);
    let table = tau_cosim::sweep::table(&points);
    assert!(table.contains("| position | 1 |") && table.contains("| spring-damper | 1 |"), "{table}");
    assert!(tau_cosim::sweep::plot(&points).starts_with("<svg"));
}

#[test]
fn a_prefilter_too_fast_for_the_period_is_refused_with_its_key() {
    let setup = setup();
    let text = std::fs::read_to_string(root().join("config/scenarios/step-response.toml")).expect("scenario");
    let text = text.replace("prefilter_hz = 25.0", "prefilter_hz = 600.0");
    let scenario = Scenario::parse(&text, Path::new("step-response.toml")).expect("the file itself is valid");
    let err = tau_cosim::run(&setup, &scenario, None).expect_err("600 Hz is above the 500 Hz Nyquist rate");
    let message = err.to_string();
    assert!(message.contains("servo.prefilter_hz") && message.contains("below π / period"), "{message}");
}

/// Thesis Table 2 at 2 kHz: every acceptance row of `step-response-2khz` (overshoot, rise, settling, joint, TCP and
/// orientation deviation) is met; at 1 kHz the joint deviation is not (docs/rendering.md).
#[test]
fn table_2_is_met_at_2_khz() {
    let setup = setup();
    let scenario = Scenario::load(&root().join("config/scenarios/step-response-2khz.toml")).expect("scenario parses");
    assert_eq!(scenario.period_s(1e-3), 5e-4);
    assert_eq!(scenario.acceptance.len(), 7, "all of Table 2 and no divergence");
    let run = tau_cosim::run(&setup, &scenario, None).expect("scenario runs");
    let metrics = tau_cosim::metrics::evaluate(&scenario, &run, &origin(&setup));
    let unmet = tau_cosim::metrics::check(&scenario.acceptance, &metrics);
    assert!(unmet.is_empty(), "Table 2 at 2 kHz: {unmet:#?}");
}
