//! Metrics of a run: pure functions over recorded series (peak, steady mean, settling, reversal-based oscillation,
//! overshoot, rise time), unit-tested on synthetic signals, and [`evaluate`], which applies them to a [`Run`] as
//! its scenario asks and names them with the keys of `metrics.json` (SI units, unit last).
//!
//! Not here: running (`run.rs`), writing files (`output.rs`).

use std::collections::BTreeMap;

use nalgebra::Vector3;
use serde::Serialize;

use crate::run::{Run, Sample};
use tau_setup::scenario::{Expectation, Scenario};

/// Every key [`evaluate`] may produce (an `[expect]` key must be one of them).
pub use tau_setup::scenario::METRIC_KEYS as KNOWN_KEYS;

/// A metric value.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Value {
    /// A number (SI).
    Number(f64),
    /// A yes/no property.
    Flag(bool),
}

/// The metrics of a run, by key.
pub type Metrics = BTreeMap<String, Value>;

/// Largest value (−∞ for none).
pub fn peak(xs: &[f64]) -> f64 {
    xs.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

/// Arithmetic mean (NaN for none).
pub fn mean(xs: &[f64]) -> f64 {
    if xs.is_empty() { f64::NAN } else { xs.iter().sum::<f64>() / xs.len() as f64 }
}

/// Time from `t[0]` after which `x` stays within `band` of `target`: 0 if it never leaves, `None` if it is
/// outside at the last sample.
pub fn settling_time_s(t_s: &[f64], x: &[f64], target: f64, band: f64) -> Option<f64> {
    let last_out = x.iter().rposition(|v| (v - target).abs() > band || !v.is_finite());
    match last_out {
        None => Some(0.0),
        Some(i) if i + 1 >= x.len() => None,
        Some(i) => Some(t_s[i + 1] - t_s[0]),
    }
}

/// Number of reversals of `x` (sign changes of its derivative) whose swing exceeds `tolerance`: a hysteresis
/// extremum tracker, so encoder-level jitter below the tolerance does not count.
pub fn reversals(x: &[f64], tolerance: f64) -> usize {
    let Some(&first) = x.first() else { return 0 };
    let (mut lo, mut hi) = (first, first);
    let mut rising: Option<bool> = None;
    let mut count = 0;
    for &v in x {
        match rising {
            None => {
                lo = lo.min(v);
                hi = hi.max(v);
                if hi - lo > tolerance {
                    rising = Some(v >= hi);
                    (lo, hi) = (v, v);
                }
            }
            Some(true) => {
                hi = hi.max(v);
                if hi - v > tolerance {
                    count += 1;
                    rising = Some(false);
                    lo = v;
                }
            }
            Some(false) => {
                lo = lo.min(v);
                if v - lo > tolerance {
                    count += 1;
                    rising = Some(true);
                    hi = v;
                }
            }
        }
    }
    count
}

/// Overshoot (%) of a step from `x0` to `x_final`: the largest excursion beyond `x_final`, relative to the step.
pub fn overshoot_pct(x: &[f64], x0: f64, x_final: f64) -> f64 {
    let step = x_final - x0;
    if step == 0.0 {
        return 0.0;
    }
    let beyond = x.iter().map(|v| (v - x_final) / step).fold(0.0_f64, f64::max);
    100.0 * beyond
}

/// 10–90 % rise time of a step from `x0` to `x_final` (s); `None` if it never reaches 90 %.
pub fn rise_time_s(t_s: &[f64], x: &[f64], x0: f64, x_final: f64) -> Option<f64> {
    let step = x_final - x0;
    let frac = |v: f64| (v - x0) / step;
    let t10 = x.iter().position(|v| frac(*v) >= 0.1)?;
    let t90 = x.iter().position(|v| frac(*v) >= 0.9)?;
    Some(t_s[t90] - t_s[t10])
}

/// Largest absolute value (0 for none).
pub fn max_abs(xs: impl IntoIterator<Item = f64>) -> f64 {
    xs.into_iter().fold(0.0_f64, |a, v| a.max(v.abs()))
}

fn num(m: &mut Metrics, key: &str, v: f64) {
    m.insert(key.to_string(), Value::Number(v));
}

fn flag(m: &mut Metrics, key: &str, v: bool) {
    m.insert(key.to_string(), Value::Flag(v));
}

/// The metrics of `run` for `scenario`; `origin_m` is the operating point the scenario's offsets refer to.
pub fn evaluate(scenario: &Scenario, run: &Run, origin_m: &[f64; 3]) -> Metrics {
    let mut m = Metrics::new();
    let s = &run.samples;
    let h = run.period_s;
    let simulated_s = s.len() as f64 * h;
    num(&mut m, "simulated_s", simulated_s);
    num(&mut m, "wall_clock_s", run.wall_clock_s);
    num(&mut m, "speed_x_real_time", if run.wall_clock_s > 0.0 { simulated_s / run.wall_clock_s } else { 0.0 });
    flag(&mut m, "diverged", run.diverged_at_s.is_some());
    num(&mut m, "fault_cycles", s.iter().filter(|x| x.fault).count() as f64);
    let a = &scenario.analysis;
    let post: Vec<&Sample> = s.iter().filter(|x| x.t_s >= a.event_s).collect();
    let pre: Vec<&Sample> = s.iter().filter(|x| x.t_s < a.event_s).collect();
    let end_s = scenario.duration_s;
    let steady: Vec<&Sample> = s.iter().filter(|x| x.t_s >= end_s - a.steady_s).collect();
    if run.diverged_at_s.is_some() || s.is_empty() {
        return m;
    }
    if !run.walls.is_empty() {
        walls(&mut m, scenario, run, &pre, &post, &steady);
    } else if let Some(servo) = scenario.servo {
        servo_metrics(&mut m, scenario, s, &post, servo);
    } else {
        free_space(&mut m, scenario, s, origin_m);
    }
    m
}

fn walls(m: &mut Metrics, scenario: &Scenario, run: &Run, pre: &[&Sample], post: &[&Sample], steady: &[&Sample]) {
    let a = &scenario.analysis;
    let pen = |v: &[&Sample]| v.iter().map(|x| x.penetration_m.unwrap_or(f64::NAN)).collect::<Vec<_>>();
    let post_pen = pen(post);
    let peak_m = peak(&post_pen);
    num(m, "penetration_peak_m", peak_m);
    num(m, "penetration_approach_peak_m", peak(&pen(pre)).max(0.0));
    let steady_pen = mean(&pen(steady));
    let steady_force = mean(&steady.iter().map(|x| x.force_normal_n.unwrap_or(f64::NAN)).collect::<Vec<_>>());
    num(m, "penetration_steady_m", steady_pen);
    let tail = pen(steady);
    num(m, "penetration_ripple_m", peak(&tail) + peak(&tail.iter().map(|p| -p).collect::<Vec<_>>()));
    num(m, "force_steady_n", steady_force);
    let in_contact_at_end = steady.iter().all(|x| x.contact);
    if in_contact_at_end && steady_force > 0.0 {
        if steady_pen > 0.0 {
            num(m, "stiffness_static_n_per_m", steady_force / steady_pen);
        }
        if peak_m > 0.0 {
            num(m, "stiffness_dynamic_n_per_m", steady_force / peak_m);
        }
    }
    let t: Vec<f64> = post.iter().map(|x| x.t_s).collect();
    let band = a.settle_band_m.max(0.02 * peak_m.abs());
    let settle = settling_time_s(&t, &post_pen, steady_pen, band);
    if let Some(ts) = settle {
        num(m, "settling_time_s", ts);
        let from = post.iter().position(|x| x.t_s >= a.event_s + ts).unwrap_or(post.len());
        flag(m, "oscillation", reversals(&post_pen[from..], a.oscillation_tolerance_m) > 0);
    } else {
        flag(m, "oscillation", reversals(&post_pen, a.oscillation_tolerance_m) > 2);
    }
    num(m, "contact_fraction", post.iter().filter(|x| x.contact).count() as f64 / post.len().max(1) as f64);
    // Sliding: the TCP's travel along the first wall between the event and the end.
    if let (Some(first), Some(last), Some(wall)) = (post.first(), post.last(), run.walls.first()) {
        let n = wall.normal().into_inner();
        let d = Vector3::from(last.tcp_m) - Vector3::from(first.tcp_m);
        num(m, "slide_distance_m", (d - n * n.dot(&d)).norm());
    }
    // Release: the first free cycle after the event, and what happens after it.
    if let Some(i) = post.iter().position(|x| !x.contact) {
        let was_in_contact = post.first().is_some_and(|x| x.contact);
        if was_in_contact {
            num(m, "release_delay_s", post[i].t_s - a.event_s);
            let after = &post[i..];
            flag(m, "contact_after_release", after.iter().any(|x| x.contact));
            num(m, "penetration_after_release_max_m", peak(&pen(after)));
            let beyond = after.iter().flat_map(|x| (0..6).map(move |j| x.command_nm[j] - x.gravity_nm[j]));
            num(m, "torque_beyond_gravity_after_release_max_nm", max_abs(beyond));
        }
    }
}

fn servo_metrics(
    m: &mut Metrics,
    scenario: &Scenario,
    s: &[Sample],
    post: &[&Sample],
    servo: tau_setup::scenario::ServoSpec,
) {
    let a = &scenario.analysis;
    let step = Vector3::from(servo.step_m);
    let size = step.norm();
    let Some(start) = s.first() else { return };
    let window: Vec<&Sample> = s.iter().filter(|x| x.t_s >= servo.at_s && x.t_s < a.event_s).collect();
    if size > 0.0 && !window.is_empty() {
        let d = step / size;
        let x: Vec<f64> =
            window.iter().map(|w| (Vector3::from(w.tcp_m) - Vector3::from(start.tcp_m)).dot(&d)).collect();
        let t: Vec<f64> = window.iter().map(|w| w.t_s).collect();
        num(m, "overshoot_pct", overshoot_pct(&x, 0.0, size));
        if let Some(r) = rise_time_s(&t, &x, 0.0, size) {
            num(m, "rise_time_s", r);
        }
        if let Some(ts) = settling_time_s(&t, &x, size, 0.02 * size) {
            num(m, "settling_time_s", ts);
        }
    }
    let joint = post.iter().flat_map(|x| {
        let r = x.reference_q_rad.unwrap_or([f64::NAN; 6]);
        (0..6).map(move |j| x.q_rad[j] - r[j])
    });
    num(m, "joint_deviation_max_rad", max_abs(joint));
    let tcp = post.iter().flat_map(|x| {
        let r = x.reference_tcp_m.unwrap_or([f64::NAN; 3]);
        (0..3).map(move |k| x.tcp_m[k] - r[k])
    });
    num(m, "tcp_deviation_max_m", max_abs(tcp));
    let rpy0 = start.rpy_rad;
    num(
        m,
        "orientation_deviation_max_rad",
        max_abs(post.iter().flat_map(|x| (0..3).map(move |k| x.rpy_rad[k] - rpy0[k]))),
    );
}

fn free_space(m: &mut Metrics, scenario: &Scenario, s: &[Sample], origin_m: &[f64; 3]) {
    let forces: Vec<f64> = s.iter().map(|x| Vector3::from(x.force_n).norm()).collect();
    num(m, "hand_force_max_n", peak(&forces));
    num(m, "hand_force_rms_n", mean(&forces.iter().map(|f| f * f).collect::<Vec<_>>()).sqrt());
    let beyond = s.iter().flat_map(|x| (0..6).map(move |j| x.command_nm[j] - x.gravity_nm[j]));
    num(m, "torque_beyond_gravity_max_nm", max_abs(beyond));
    num(m, "contact_fraction", s.iter().filter(|x| x.contact).count() as f64 / s.len().max(1) as f64);
    if let Some(spring) = scenario.hand.to_world(origin_m).spring {
        let err = s
            .iter()
            .filter(|x| x.t_s >= scenario.analysis.event_s)
            .map(|x| (spring.target.at(x.t_s).0 - Vector3::from(x.tcp_m)).norm());
        num(m, "tcp_tracking_error_max_m", max_abs(err));
    }
}

/// The `[expect]` rows a run misses, as human-readable lines (empty: all met).
pub fn check(expect: &BTreeMap<String, Expectation>, metrics: &Metrics) -> Vec<String> {
    let mut misses = Vec::new();
    for (key, e) in expect {
        let got = metrics.get(key);
        let ok = match (e, got) {
            (Expectation::Flag(want), Some(Value::Flag(v))) => want == v,
            (Expectation::Range { min, max }, Some(Value::Number(v))) => {
                v.is_finite() && min.is_none_or(|lo| *v >= lo) && max.is_none_or(|hi| *v <= hi)
            }
            _ => false,
        };
        if !ok {
            misses.push(format!("{key}: expected {e:?}, got {got:?}"));
        }
    }
    misses
}

#[cfg(test)]
mod tests {
    use super::*;

    fn times(n: usize, h: f64) -> Vec<f64> {
        (0..n).map(|k| k as f64 * h).collect()
    }

    /// A second-order step response with damping ratio ζ and natural frequency ω (rad/s).
    fn second_order(t: &[f64], zeta: f64, omega: f64) -> Vec<f64> {
        let wd = omega * (1.0 - zeta * zeta).sqrt();
        let phi = zeta.acos();
        t.iter().map(|t| 1.0 - (-zeta * omega * t).exp() * (wd * t + phi).sin() / (1.0 - zeta * zeta).sqrt()).collect()
    }

    #[test]
    fn overshoot_of_a_second_order_step_matches_the_formula() {
        let t = times(4000, 1e-4);
        let zeta: f64 = 0.5;
        let x = second_order(&t, zeta, 100.0);
        let expected = 100.0 * (-zeta * std::f64::consts::PI / (1.0 - zeta * zeta).sqrt()).exp();
        assert!((overshoot_pct(&x, 0.0, 1.0) - expected).abs() < 0.01, "{}", overshoot_pct(&x, 0.0, 1.0));
    }

    #[test]
    fn rise_time_of_a_first_order_step_is_ln9_tau() {
        let t = times(10_000, 1e-5);
        let tau = 0.01;
        let x: Vec<f64> = t.iter().map(|t| 1.0 - (-t / tau).exp()).collect();
        let r = rise_time_s(&t, &x, 0.0, 1.0).expect("rises");
        assert!((r - 9.0_f64.ln() * tau).abs() < 2e-5, "{r}");
        assert_eq!(rise_time_s(&t, &x, 0.0, 2.0), None);
    }

    #[test]
    fn settling_time_of_a_first_order_step_is_ln50_tau() {
        let t = times(10_000, 1e-5);
        let tau = 0.01;
        let x: Vec<f64> = t.iter().map(|t| 1.0 - (-t / tau).exp()).collect();
        let ts = settling_time_s(&t, &x, 1.0, 0.02).expect("settles");
        assert!((ts - 50.0_f64.ln() * tau).abs() < 2e-5, "{ts}");
        assert_eq!(settling_time_s(&t[..3], &[0.0, 0.0, 5.0], 0.0, 1.0), None);
        assert_eq!(settling_time_s(&t[..3], &[0.0, 0.0, 0.0], 0.0, 1.0), Some(0.0));
    }

    #[test]
    fn reversals_count_swings_above_the_tolerance_only() {
        let t = times(2000, 1e-3);
        let sine: Vec<f64> = t.iter().map(|t| 1e-5 * (std::f64::consts::TAU * 5.0 * t).sin()).collect();
        // 10 periods: 20 extrema, each one a reversal.
        assert_eq!(reversals(&sine, 1e-6), 20);
        assert_eq!(reversals(&sine, 3e-5), 0);
        let ramp: Vec<f64> = t.iter().map(|t| t * 1e-3).collect();
        assert_eq!(reversals(&ramp, 1e-9), 0);
        let jitter: Vec<f64> = (0..100).map(|k| if k % 2 == 0 { 0.0 } else { 5e-7 }).collect();
        assert_eq!(reversals(&jitter, 1e-6), 0);
    }

    #[test]
    fn peak_mean_and_max_abs() {
        assert_eq!(peak(&[1.0, 3.0, 2.0]), 3.0);
        assert_eq!(mean(&[1.0, 3.0]), 2.0);
        assert!(mean(&[]).is_nan());
        assert_eq!(max_abs([-4.0, 3.0]), 4.0);
    }

    #[test]
    fn check_reports_every_miss() {
        let mut m = Metrics::new();
        m.insert("a".into(), Value::Number(1.0));
        m.insert("b".into(), Value::Flag(true));
        let mut e = BTreeMap::new();
        e.insert("a".into(), Expectation::Range { min: Some(2.0), max: None });
        e.insert("b".into(), Expectation::Flag(true));
        e.insert("c".into(), Expectation::Range { min: None, max: Some(1.0) });
        let misses = check(&e, &m);
        assert_eq!(misses.len(), 2, "{misses:?}");
        assert!(misses[0].starts_with("a:") && misses[1].starts_with("c:"));
    }
}
