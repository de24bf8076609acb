//! What a run writes: the CSV of every cycle, `metrics.json` and the SVG plots (penetration and force over time;
//! joint angles). Formatting is deterministic: Rust's shortest round-trip float format, fixed column order, so
//! the same run gives the same bytes.
//!
//! Not here: the run (`run.rs`), the metrics (`metrics.rs`).

use std::fmt::Write as _;

use tau_plot::{Panel, Series};

use crate::metrics::Metrics;
use crate::run::{Run, Sample};
use tau_setup::scenario::{Expectation, Scenario};

/// The CSV header (one row per control cycle; SI units in the names).
pub fn csv_header() -> String {
    let mut h = String::from("t_s");
    for j in 1..=6 {
        let _ = write!(h, ",q{j}_rad");
    }
    h.push_str(",tcp_x_m,tcp_y_m,tcp_z_m,roll_rad,pitch_rad,yaw_rad");
    for j in 1..=6 {
        let _ = write!(h, ",ref_q{j}_rad");
    }
    h.push_str(",ref_x_m,ref_y_m,ref_z_m");
    for j in 1..=6 {
        let _ = write!(h, ",tau{j}_nm");
    }
    for j in 1..=6 {
        let _ = write!(h, ",gravity{j}_nm");
    }
    h.push_str(",contact,penetration_m,force_x_n,force_y_n,force_z_n,force_normal_n,fault");
    h.push_str(",device_force_x_n,device_force_y_n,device_force_z_n");
    h
}

fn push_row(out: &mut String, s: &Sample) {
    let _ = write!(out, "{}", s.t_s);
    let mut f = |v: f64| {
        let _ = write!(out, ",{v}");
    };
    s.q_rad.iter().for_each(|v| f(*v));
    s.tcp_m.iter().chain(&s.rpy_rad).for_each(|v| f(*v));
    s.reference_q_rad.unwrap_or([f64::NAN; 6]).iter().for_each(|v| f(*v));
    s.reference_tcp_m.unwrap_or([f64::NAN; 3]).iter().for_each(|v| f(*v));
    s.applied_nm.iter().chain(&s.gravity_nm).for_each(|v| f(*v));
    f(f64::from(u8::from(s.contact)));
    f(s.penetration_m.unwrap_or(f64::NAN));
    s.force_n.iter().for_each(|v| f(*v));
    f(s.force_normal_n.unwrap_or(f64::NAN));
    f(f64::from(u8::from(s.fault)));
    s.device_force_n.iter().for_each(|v| f(*v));
    out.push('\n');
}

/// The whole run as CSV text (missing values as `NaN`).
pub fn csv(run: &Run) -> String {
    let mut out = csv_header();
    out.push('\n');
    for s in &run.samples {
        push_row(&mut out, s);
    }
    out
}

/// `metrics.json` text (keys sorted): the metrics, and each acceptance row with its bound and whether it is met.
pub fn metrics_json(scenario: &Scenario, run: &Run, metrics: &Metrics) -> String {
    let acceptance: serde_json::Map<String, serde_json::Value> = scenario
        .acceptance
        .iter()
        .map(|(key, e)| {
            let met = crate::metrics::check(&std::iter::once((key.clone(), *e)).collect(), metrics).is_empty();
            let bound = match e {
                Expectation::Flag(b) => serde_json::json!(b),
                Expectation::Range { min, max } => serde_json::json!({ "min": min, "max": max }),
            };
            (key.clone(), serde_json::json!({ "required": bound, "value": metrics.get(key), "met": met }))
        })
        .collect();
    let first_fault = run.first_fault.as_ref().map(|(t, m)| serde_json::json!({ "t_s": t, "message": m }));
    let value = serde_json::json!({
        "scenario": scenario.name,
        "metrics": metrics,
        "acceptance": acceptance,
        "diverged_at_s": run.diverged_at_s,
        "first_fault": first_fault,
    });
    serde_json::to_string_pretty(&value).unwrap_or_default() + "\n"
}

/// Keeps every `stride`-th point (the plots need not show every millisecond).
fn series(run: &Run, stride: usize, y: impl Fn(&Sample) -> Option<f64>) -> Vec<(f64, f64)> {
    run.samples.iter().step_by(stride.max(1)).map(|s| (s.t_s, y(s).unwrap_or(f64::NAN))).collect()
}

fn stride(run: &Run) -> usize {
    run.samples.len().div_ceil(1000)
}

/// The plot of a run: penetration and interaction force over time (with walls) or the TCP deviation from its
/// reference (servo) or the TCP path and hand force (free space); and the joint angles.
pub fn plot(name: &str, run: &Run) -> String {
    let k = stride(run);
    let mut panels = Vec::new();
    if !run.walls.is_empty() {
        panels.push(Panel {
            title: "penetration into the wall (true plant; positive inside)".into(),
            x_label: "t (s)".into(),
            y_label: "penetration (µm)".into(),
            series: vec![Series::new("penetration", series(run, k, |s| s.penetration_m.map(|p| p * 1e6)))],
            ..Panel::default()
        });
        panels.push(Panel {
            title: "hand force into the wall, and contact state".into(),
            x_label: "t (s)".into(),
            y_label: "force (N)".into(),
            series: vec![
                Series::new("force along −n", series(run, k, |s| s.force_normal_n)),
                Series::new("contact (0/1)", series(run, k, |s| Some(f64::from(u8::from(s.contact))))).dashed(),
            ],
            ..Panel::default()
        });
    } else {
        let axes = ["x", "y", "z"];
        let dev = |a: usize| {
            Series::new(
                format!("{} − reference", axes[a]),
                series(run, k, move |s| s.reference_tcp_m.map(|r| (s.tcp_m[a] - r[a]) * 1e6)),
            )
        };
        let has_reference = run.samples.iter().any(|s| s.reference_tcp_m.is_some());
        if has_reference {
            panels.push(Panel {
                title: "TCP position minus reference (true plant)".into(),
                x_label: "t (s)".into(),
                y_label: "deviation (µm)".into(),
                series: (0..3).map(dev).collect(),
                ..Panel::default()
            });
        } else {
            panels.push(Panel {
                title: "TCP position (true plant), offset from its start".into(),
                x_label: "t (s)".into(),
                y_label: "offset (mm)".into(),
                series: (0..3)
                    .map(|a| {
                        let p0 = run.samples.first().map_or(0.0, |s| s.tcp_m[a]);
                        Series::new(axes[a], series(run, k, move |s| Some((s.tcp_m[a] - p0) * 1e3)))
                    })
                    .collect(),
                ..Panel::default()
            });
        }
        panels.push(Panel {
            title: "hand force on the TCP".into(),
            x_label: "t (s)".into(),
            y_label: "force (N)".into(),
            series: (0..3).map(|a| Series::new(axes[a], series(run, k, move |s| Some(s.force_n[a])))).collect(),
            ..Panel::default()
        });
    }
    panels.push(Panel {
        title: "joint angles minus their start values".into(),
        x_label: "t (s)".into(),
        y_label: "Δq (mrad)".into(),
        series: (0..6)
            .map(|j| {
                let q0 = run.samples.first().map_or(0.0, |s| s.q_rad[j]);
                Series::new(format!("q{}", j + 1), series(run, k, move |s| Some((s.q_rad[j] - q0) * 1e3)))
            })
            .collect(),
        ..Panel::default()
    });
    tau_plot::line_panels(&format!("co-simulation: {name}"), &panels, 760.0, 200.0)
}
