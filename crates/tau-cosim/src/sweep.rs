//! The stiffness sweep (`tau cosim --sweep`): the wall-push scenario run over the loop period and the LQR weight
//! on the joint angles (position control; the scenario's other weights; gains redesigned for each pair on one
//! linearization), and over the
//! period and the wall stiffness k (the classic spring–damper wall, same plant, same realism). For each run:
//! stable or not, and the rendered stiffness measured on the true plant. The result is a table and a plot.
//!
//! "Stable" here: the run neither diverges nor faults, the tool is still on or in the wall at the end (the push
//! is held: mean penetration positive, never more than [`STABLE_RIPPLE_M`] outside), and the penetration over the final window varies by less than [`STABLE_RIPPLE_M`] or 10 % of its
//! mean, whichever is larger (a bounded, settled contact: half the 0.1 mm contact-entry depth; encoder-level
//! limit cycles and the slow tangential drift of the platform allowed). The stricter
//! "no oscillation" of the acceptance is reported beside it.
//!
//! Not here: the run itself (`run.rs`), the metrics (`metrics.rs`).

use std::fmt::Write as _;

use serde::Serialize;
use tau_plot::{Panel, Series};

use crate::metrics::{Metrics, Value, evaluate};
use crate::run::{RunError, run};
use tau_setup::scenario::{Controller, Scenario, SpringDamperSpec};
use tau_setup::{Setup, WeightOverrides};

/// Largest peak-to-peak penetration over the final window of a stable run (m).
pub const STABLE_RIPPLE_M: f64 = 50e-6;

/// What the sweep covers.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepSettings {
    /// Loop periods (s).
    pub periods_s: Vec<f64>,
    /// LQR weights on the joint angles (position control).
    pub q_angles: Vec<f64>,
    /// Wall stiffnesses (N/m) for the spring–damper wall.
    pub stiffnesses_n_per_m: Vec<f64>,
    /// The spring–damper wall's damping (N·s/m).
    pub damping_n_s_per_m: f64,
}

impl Default for SweepSettings {
    fn default() -> Self {
        SweepSettings {
            periods_s: vec![0.25e-3, 0.5e-3, 1e-3, 2e-3],
            q_angles: vec![1e5, 1e6, 1e7, 3e7, 1e8],
            stiffnesses_n_per_m: vec![1e3, 3e3, 1e4, 3e4, 1e5, 3e5, 1e6],
            damping_n_s_per_m: 5.0,
        }
    }
}

/// One run of the sweep.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SweepPoint {
    /// "position" or "spring-damper".
    pub method: &'static str,
    /// Loop period (s).
    pub period_s: f64,
    /// Position control: the LQR weight on the joint angles.
    pub q_angle: Option<f64>,
    /// Spring–damper: the commanded wall stiffness (N/m).
    pub commanded_stiffness_n_per_m: Option<f64>,
    /// Bounded and settled (see the module comment).
    pub stable: bool,
    /// The acceptance's stricter test: no penetration reversal after settling.
    pub oscillation: Option<bool>,
    /// Measured: steady force / steady penetration (N/m).
    pub stiffness_static_n_per_m: Option<f64>,
    /// Measured: steady force / peak penetration (N/m).
    pub stiffness_dynamic_n_per_m: Option<f64>,
    /// Peak penetration after the push (m).
    pub penetration_peak_m: Option<f64>,
    /// Peak-to-peak penetration over the final window (m).
    pub penetration_ripple_m: Option<f64>,
    /// Why no gains exist for this point (the redesign failed); the point then did not run.
    pub design_error: Option<String>,
}

impl SweepPoint {
    /// A point that ran, from its metrics.
    fn measured(
        method: &'static str,
        period_s: f64,
        q_angle: Option<f64>,
        commanded_stiffness_n_per_m: Option<f64>,
        stable: bool,
        penetration_ripple_m: Option<f64>,
        m: &Metrics,
    ) -> SweepPoint {
        SweepPoint {
            method,
            period_s,
            q_angle,
            commanded_stiffness_n_per_m,
            stable,
            oscillation: flag(m, "oscillation"),
            stiffness_static_n_per_m: number(m, "stiffness_static_n_per_m"),
            stiffness_dynamic_n_per_m: number(m, "stiffness_dynamic_n_per_m"),
            penetration_peak_m: number(m, "penetration_peak_m"),
            penetration_ripple_m,
            design_error: None,
        }
    }
}

fn number(m: &Metrics, key: &str) -> Option<f64> {
    match m.get(key) {
        Some(Value::Number(v)) if v.is_finite() => Some(*v),
        _ => None,
    }
}

fn flag(m: &Metrics, key: &str) -> Option<bool> {
    match m.get(key) {
        Some(Value::Flag(v)) => Some(*v),
        _ => None,
    }
}

fn point(
    setup: &Setup,
    scenario: &Scenario,
    gains: Option<&tau_cycle::Tuning>,
) -> Result<(bool, Option<f64>, Metrics), RunError> {
    let r = run(setup, scenario, gains)?;
    let origin = setup.origin().position_m;
    let m = evaluate(scenario, &r, &[origin.x, origin.y, origin.z]);
    let end_s = scenario.duration_s - scenario.analysis.steady_s;
    let tail: Vec<f64> = r.samples.iter().filter(|s| s.t_s >= end_s).filter_map(|s| s.penetration_m).collect();
    let ripple =
        tail.iter().copied().fold(f64::NEG_INFINITY, f64::max) - tail.iter().copied().fold(f64::INFINITY, f64::min);
    let mean = tail.iter().sum::<f64>() / tail.len().max(1) as f64;
    let held = !tail.is_empty() && mean > 0.0 && tail.iter().all(|p| *p > -STABLE_RIPPLE_M);
    let faults = r.samples.iter().any(|s| s.fault);
    let allowed = STABLE_RIPPLE_M.max(0.1 * mean);
    let stable = r.diverged_at_s.is_none() && !faults && held && ripple.is_finite() && ripple < allowed;
    Ok((stable, ripple.is_finite().then_some(ripple), m))
}

/// Runs the sweep on `base` (the wall-push scenario).
///
/// # Errors
/// [`RunError`] when a redesign or a run cannot be set up.
pub fn sweep(setup: &Setup, base: &Scenario, settings: &SweepSettings) -> Result<Vec<SweepPoint>, RunError> {
    let mut points = Vec::new();
    for &period_s in &settings.periods_s {
        for &q_angle in &settings.q_angles {
            let overrides = WeightOverrides { q_angle: Some(q_angle), ..base.simulation.weight_overrides() };
            let gains = match setup.gains_for(period_s, &overrides) {
                Ok(g) => g,
                Err(e) => {
                    points.push(SweepPoint {
                        method: "position",
                        period_s,
                        q_angle: Some(q_angle),
                        commanded_stiffness_n_per_m: None,
                        stable: false,
                        oscillation: None,
                        stiffness_static_n_per_m: None,
                        stiffness_dynamic_n_per_m: None,
                        penetration_peak_m: None,
                        penetration_ripple_m: None,
                        design_error: Some(e.to_string()),
                    });
                    continue;
                }
            };
            let mut sc = base.clone();
            sc.controller = Controller::Position;
            sc.simulation.period_s = Some(period_s);
            let (stable, ripple, m) = point(setup, &sc, Some(&gains))?;
            points.push(SweepPoint::measured("position", period_s, Some(q_angle), None, stable, ripple, &m));
        }
        for &k in &settings.stiffnesses_n_per_m {
            let mut sc = base.clone();
            sc.controller = Controller::SpringDamper;
            sc.spring_damper =
                Some(SpringDamperSpec { stiffness_n_per_m: k, damping_n_s_per_m: settings.damping_n_s_per_m });
            sc.simulation.period_s = Some(period_s);
            let (stable, ripple, m) = point(setup, &sc, Some(&setup.gains))?;
            points.push(SweepPoint::measured("spring-damper", period_s, None, Some(k), stable, ripple, &m));
        }
    }
    Ok(points)
}

/// One row of the frontier: method, period (s), and (knob, stiffness N/m) of the stiffest stable run.
pub type FrontierRow = (&'static str, f64, Option<(f64, f64)>);

/// Per period and method: the largest stable rendered (static) stiffness and where it was reached.
pub fn frontier(points: &[SweepPoint]) -> Vec<FrontierRow> {
    let mut periods: Vec<f64> = points.iter().map(|p| p.period_s).collect();
    periods.dedup();
    let mut out = Vec::new();
    for method in ["position", "spring-damper"] {
        for &period in &periods {
            let best = points
                .iter()
                .filter(|p| p.method == method && p.period_s == period && p.stable)
                .filter_map(|p| {
                    let knob = p.q_angle.or(p.commanded_stiffness_n_per_m)?;
                    Some((knob, p.stiffness_static_n_per_m?))
                })
                .fold(None, |best: Option<(f64, f64)>, (knob, k)| match best {
                    Some((_, b)) if b >= k => best,
                    _ => Some((knob, k)),
                });
            out.push((method, period, best));
        }
    }
    out
}

fn opt(v: Option<f64>) -> String {
    v.map_or_else(|| "—".to_string(), |x| format!("{x:.3e}"))
}

/// The sweep as a Markdown table (every run) and the frontier (largest stable stiffness per period).
pub fn table(points: &[SweepPoint]) -> String {
    let mut t = String::from(
        "| method | period (ms) | q_angle / k (N/m) | stable | oscillation | static (N/m) | dynamic (N/m) | peak penetration (µm) | ripple (µm) |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for p in points {
        let knob = p.q_angle.or(p.commanded_stiffness_n_per_m);
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            p.method,
            p.period_s * 1e3,
            opt(knob),
            if p.stable {
                "yes"
            } else if p.design_error.is_some() {
                "no design"
            } else {
                "no"
            },
            p.oscillation.map_or("—", |o| if o { "yes" } else { "no" }),
            opt(p.stiffness_static_n_per_m),
            opt(p.stiffness_dynamic_n_per_m),
            p.penetration_peak_m.map_or_else(|| "—".to_string(), |x| format!("{:.1}", x * 1e6)),
            p.penetration_ripple_m.map_or_else(|| "—".to_string(), |x| format!("{:.1}", x * 1e6)),
        );
    }
    t.push_str("\nLargest stable rendered static stiffness per period:\n\n| method | period (ms) | at (q_angle / k) | stiffness (N/m) |\n|---|---|---|---|\n");
    for (method, period, best) in frontier(points) {
        let (knob, k) = best.map_or((None, None), |(a, b)| (Some(a), Some(b)));
        let _ = writeln!(t, "| {method} | {} | {} | {} |", period * 1e3, opt(knob), opt(k));
    }
    t
}

/// The largest stable value of `value` per period for `method` (NaN where no run was stable).
fn best_per_period(points: &[SweepPoint], method: &str, value: impl Fn(&SweepPoint) -> Option<f64>) -> Vec<(f64, f64)> {
    let mut periods: Vec<f64> = points.iter().map(|p| p.period_s).collect();
    periods.dedup();
    periods
        .iter()
        .map(|&h| {
            let best = points
                .iter()
                .filter(|p| p.method == method && p.period_s == h && p.stable)
                .filter_map(&value)
                .fold(f64::NAN, f64::max);
            (h * 1e3, best)
        })
        .collect()
}

/// The sweep plot: the largest stable rendered stiffness against the loop period, for position control (static
/// and dynamic) and the spring–damper wall, with the thesis's 10⁵ N/m for reference; then, per period, the
/// position control's static stiffness against the joint-angle weight (gaps: unstable).
pub fn plot(points: &[SweepPoint]) -> String {
    let mut periods: Vec<f64> = points.iter().map(|p| p.period_s).collect();
    periods.dedup();
    let span = |v: &[(f64, f64)]| v.iter().map(|p| (p.0, 1e5)).collect::<Vec<_>>();
    let position_static = best_per_period(points, "position", |p| p.stiffness_static_n_per_m);
    let frontier = Panel {
        title: "largest stable rendered stiffness (wall-push-10n, all realism on)".into(),
        x_label: "loop period (ms)".into(),
        y_label: "stiffness (N/m)".into(),
        series: vec![
            Series::new("position: static", position_static.clone()),
            Series::new("position: dynamic", best_per_period(points, "position", |p| p.stiffness_dynamic_n_per_m)),
            Series::new("spring–damper", best_per_period(points, "spring-damper", |p| p.stiffness_static_n_per_m)),
            Series::new("thesis: 1e5 N/m", span(&position_static)).dashed(),
        ],
        log_x: true,
        log_y: true,
    };
    let by_weight = Panel {
        title: "position control: static stiffness by the Q weight on the joint angles (gaps: unstable)".into(),
        x_label: "q_angle (rad⁻²)".into(),
        y_label: "stiffness (N/m)".into(),
        series: periods
            .iter()
            .map(|&h| {
                let line = points
                    .iter()
                    .filter(|p| p.method == "position" && p.period_s == h)
                    .filter_map(|p| {
                        let k = if p.stable { p.stiffness_static_n_per_m.unwrap_or(f64::NAN) } else { f64::NAN };
                        Some((p.q_angle?, k))
                    })
                    .collect();
                Series::new(format!("h = {} ms", h * 1e3), line)
            })
            .collect(),
        log_x: true,
        log_y: true,
    };
    tau_plot::line_panels(
        "stiffness sweep: position control vs spring–damper rendering",
        &[frontier, by_weight],
        760.0,
        260.0,
    )
}
