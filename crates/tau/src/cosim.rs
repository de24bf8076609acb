//! `tau cosim`: runs a co-simulation scenario (CSV of every cycle, `metrics.json`, SVG plots); with `--sweep`,
//! the stiffness sweep over loop period and LQR weight against the spring–damper wall (table, JSON, plot); with
//! `--matrix`, the workspace matrix (summary, table, JSON, heat maps).
//!
//! Not here: the co-simulation itself (`tau-cosim`).

use std::path::{Path, PathBuf};

use anyhow::Context;
use tau_setup::{Scenario, Setup};

use crate::{ConfigArg, Failure, print_json};

/// Arguments of `tau cosim`.
#[derive(clap::Args)]
pub struct CosimArgs {
    #[command(flatten)]
    config: ConfigArg,
    /// Scenario file (config/scenarios/*.toml); with --sweep, the wall-push scenario the sweep varies.
    #[arg(default_value = "config/scenarios/wall-push-10n.toml")]
    scenario: PathBuf,
    /// Output folder (created if missing).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run the stiffness sweep instead of one scenario.
    #[arg(long, conflicts_with = "matrix")]
    sweep: bool,
    /// Run the workspace matrix instead of one scenario: the wall-push case at 27 places of the workspace, in
    /// every direction that starts inside, three tool orientations and two hands (648 runs over the cores).
    /// Prints its summary; with --out, writes matrix.md, matrix.json and matrix.svg (heat maps).
    #[arg(long)]
    matrix: bool,
    /// Gain schedule to run with instead of the gain file's: N design points per axis of the workspace box (N³
    /// designs, made now with the configuration's weights, blended at the measured position every cycle), or 0
    /// for the operating point's single design everywhere. Compares one-point and scheduled control.
    #[arg(long, value_name = "N")]
    schedule: Option<u32>,
    /// With --matrix: run every case at this control period (s) instead of the gain file's, with gains designed
    /// now for it at the operating point (e.g. 0.0005 for 2 kHz).
    #[arg(long, value_name = "S", requires = "matrix")]
    period_s: Option<f64>,
}

fn write(dir: &Path, name: &str, text: &str) -> Result<(), Failure> {
    let path = dir.join(name);
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Runs `tau cosim`.
pub fn run(args: CosimArgs) -> Result<(), Failure> {
    let mut setup = Setup::load(&args.config.path).map_err(|e| Failure::Input(e.to_string()))?;
    match args.schedule {
        None => {}
        Some(0) => setup.gains.schedule = None,
        Some(n @ 2..=tau_config::SCHEDULE_POINTS_PER_AXIS_MAX) => {
            let schedule =
                tau_setup::schedule::design(&setup.config, n).map_err(|e| Failure::Other(anyhow::anyhow!(e)))?;
            setup.gains.schedule = Some(std::sync::Arc::new(schedule));
        }
        Some(n) => {
            return Err(Failure::Input(format!(
                "--schedule {n}: give 0 (one design) or 2..={} design points per axis",
                tau_config::SCHEDULE_POINTS_PER_AXIS_MAX
            )));
        }
    }
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    if args.matrix {
        return matrix(&setup, args.out.as_deref(), args.period_s);
    }
    let scenario = Scenario::load(&args.scenario).map_err(|e| Failure::Input(e.to_string()))?;
    if args.sweep {
        let points = tau_cosim::sweep::sweep(&setup, &scenario, &tau_cosim::sweep::SweepSettings::default())
            .map_err(|e| Failure::Other(anyhow::anyhow!("{e}")))?;
        if let Some(dir) = &args.out {
            write(dir, "sweep.md", &tau_cosim::sweep::table(&points))?;
            write(dir, "sweep.svg", &tau_cosim::sweep::plot(&points))?;
            let json = serde_json::to_string_pretty(&points).map_err(|e| Failure::Other(e.into()))?;
            write(dir, "sweep.json", &(json + "\n"))?;
        }
        return print_json(&serde_json::to_value(&points).map_err(|e| Failure::Other(e.into()))?);
    }
    let run = tau_cosim::run(&setup, &scenario, None).map_err(|e| Failure::Input(e.to_string()))?;
    let origin = setup.origin().position_m;
    let metrics = tau_cosim::metrics::evaluate(&scenario, &run, &[origin.x, origin.y, origin.z]);
    let json = tau_cosim::output::metrics_json(&scenario, &run, &metrics);
    if let Some(dir) = &args.out {
        write(dir, &format!("{}.csv", scenario.name), &tau_cosim::output::csv(&run))?;
        write(dir, "metrics.json", &json)?;
        write(dir, &format!("{}.svg", scenario.name), &tau_cosim::output::plot(&scenario.name, &run))?;
    }
    let value: serde_json::Value = serde_json::from_str(&json).map_err(|e| Failure::Other(e.into()))?;
    print_json(&value)
}

/// `tau cosim --matrix`: the summary lines on stderr, its JSON on stdout, the files in `out`.
fn matrix(setup: &Setup, out: Option<&Path>, period_s: Option<f64>) -> Result<(), Failure> {
    let settings = tau_cosim::matrix::MatrixSettings { period_s, ..tau_cosim::matrix::MatrixSettings::default() };
    let started = std::time::Instant::now();
    let results = tau_cosim::matrix::run_matrix(setup, &settings);
    let summary = tau_cosim::matrix::summarize(&results);
    #[allow(clippy::print_stderr)]
    {
        for line in tau_cosim::matrix::summary_lines(&summary) {
            eprintln!("{line}");
        }
        eprintln!(
            "  {} cases in {:.1} s on {} threads",
            results.len(),
            started.elapsed().as_secs_f64(),
            settings.threads
        );
    }
    if let Some(dir) = out {
        write(dir, "matrix.md", &tau_cosim::matrix::table(&results, &summary))?;
        write(dir, "matrix.svg", &tau_cosim::matrix::heatmap(&summary))?;
        let json = serde_json::to_string_pretty(&serde_json::json!({ "summary": summary, "cases": results }))
            .map_err(|e| Failure::Other(e.into()))?;
        write(dir, "matrix.json", &(json + "\n"))?;
    }
    print_json(&serde_json::to_value(&summary).map_err(|e| Failure::Other(e.into()))?)
}
