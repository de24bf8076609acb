//! The workspace matrix as CI runs it (648 co-simulations over the cores, 3.5 s in a release build on this 2-core machine): every
//! case runs without divergence or fault, and the rendering issue's rows that hold today hold in every case (no
//! sideways push: device tangential force < 0.1 N and slide < 0.5 mm; one contact entry per touch). The rows not yet met everywhere are
//! guarded at today's counts so that a change that loses ground fails here; each guard is the count measured on
//! the committed configuration (`tau cosim --matrix` prints them), about 5 % below it. The full acceptance
//! (every row in every case, direction ratio ≤ 1.5 at every place) is reported, not asserted, until it is met.
//!
//! The heat maps are regenerated and compared with `docs/figures/cosim-matrix.svg` byte for byte (`TAU_BLESS=1`
//! rewrites it).
//!
//! Not here: the case generator and the summary's arithmetic (unit tests in `matrix.rs`).

use std::path::Path;

use tau_cosim::matrix::{HANDS, MatrixSettings, TILTS, heatmap, run_matrix, summarize, summary_lines};
use tau_setup::Setup;

#[test]
fn the_workspace_matrix_runs_and_holds_its_ground() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let setup = Setup::load(&root.join("config/tau.toml")).expect("configuration and gains load");
    let results = run_matrix(&setup, &MatrixSettings::default());
    let summary = summarize(&results);
    for line in summary_lines(&summary) {
        eprintln!("{line}");
    }
    assert_eq!(summary.cases, 648);
    assert_eq!(summary.errors, 0, "{:?}", results.iter().find(|r| r.error.is_some()));
    let met = |row: &str| summary.acceptance_met[row];
    // Held in every case.
    for row in ["diverged", "fault_cycles", "device_force_tangential_max_n", "slide_distance_m", "contact_entries"] {
        let failing: Vec<String> = results
            .iter()
            .filter(|r| r.unmet.iter().any(|u| u.starts_with(&format!("{row}:"))))
            .map(|r| format!("{}: {:?}", r.case.name(), r.unmet))
            .take(5)
            .collect();
        assert_eq!(met(row), 648, "{row}: {failing:#?}");
    }
    // Guarded at today's counts (measured: stiffness_static 568, stiffness_dynamic 155, direction ratio within 1.5
    // at 12 of 162 places).
    assert!(met("stiffness_static_n_per_m") >= 540, "static met in {}", met("stiffness_static_n_per_m"));
    assert!(met("stiffness_dynamic_n_per_m") >= 147, "dynamic met in {}", met("stiffness_dynamic_n_per_m"));
    assert!(summary.direction_ratio_met >= 11, "direction ratio met at {}", summary.direction_ratio_met);
    // The physical bound holds: no case renders a dynamic stiffness above what the delay, the effective mass and the
    // drives' force capacity allow (a bound that a run beat would be wrong). Today 162 cases (the ±x pushes) have
    // a bound below 1e5 N/m at 1 kHz.
    for r in &results {
        let (k, bound) = (r.number("stiffness_dynamic_n_per_m"), r.number("stiffness_dynamic_bound_n_per_m"));
        assert!(k <= bound, "{}: {k:.3e} N/m above its bound {bound:.3e}", r.case.name());
    }
    assert!((150..=175).contains(&summary.dynamic_out_of_reach), "out of reach in {}", summary.dynamic_out_of_reach);
    let figure = root.join("docs/figures/cosim-matrix.svg");
    let svg = heatmap(&summary);
    if std::env::var_os("TAU_BLESS").is_some() {
        std::fs::write(&figure, &svg).expect("write the figure");
    } else {
        let committed = std::fs::read_to_string(&figure).unwrap_or_default();
        assert!(committed == svg, "{} differs from the regenerated heat map (TAU_BLESS=1 rewrites)", figure.display());
    }
    let softest = summary.spreads.iter().find(|s| s.key == "stiffness_dynamic_n_per_m").expect("spread");
    assert!(softest.min >= 1.2e4, "softest case {} at {:.3e} N/m", softest.worst, softest.min);
}

/// `MatrixSettings::period_s` runs every case at another period with gains designed for it: at the centre, in
/// all six directions, 0.5 ms raises each case's physical bound (half the free flight) and the median rendered
/// stiffness.
#[test]
fn the_matrix_runs_at_another_period_with_gains_designed_for_it() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let setup = Setup::load(&root.join("config/tau.toml")).expect("configuration and gains load");
    let base = MatrixSettings {
        places: vec![[0, 0, 0]],
        tilts: vec![TILTS[0]],
        hands: vec![HANDS[1]],
        ..MatrixSettings::default()
    };
    let at_1ms = run_matrix(&setup, &base);
    let at_half = run_matrix(&setup, &MatrixSettings { period_s: Some(5e-4), ..base.clone() });
    assert_eq!((at_1ms.len(), at_half.len()), (6, 6));
    let median = |rs: &[tau_cosim::matrix::CaseResult]| {
        let mut k: Vec<f64> = rs.iter().map(|r| r.number("stiffness_dynamic_n_per_m")).collect();
        k.sort_by(f64::total_cmp);
        0.5 * (k[2] + k[3])
    };
    for (one, half) in at_1ms.iter().zip(&at_half) {
        assert!(one.error.is_none() && half.error.is_none(), "{:?} {:?}", one.error, half.error);
        let (b1, b2) = (one.number("stiffness_dynamic_bound_n_per_m"), half.number("stiffness_dynamic_bound_n_per_m"));
        assert!(b2 > 1.3 * b1, "{}: bound {b1:.3e} at 1 ms, {b2:.3e} at 0.5 ms", one.case.name());
    }
    assert!(median(&at_half) > 1.5 * median(&at_1ms), "{:.3e} vs {:.3e}", median(&at_half), median(&at_1ms));
}
