//! Metrics of a run: pure functions over recorded series (peak, median, peak-to-peak ripple, its dominant
//! frequency, settling, reversal-based oscillation, contact entries, work, overshoot, rise time), each unit-tested
//! on a synthetic series that has the defect it detects and one that has not, and [`evaluate`], which applies
//! them to a [`Run`] as its scenario asks and names them with the keys of `metrics.json` (SI units, unit last).
//!
//! The wall metrics judge the whole steady window (the last `[analysis] steady_s` of the run), never its last
//! samples: a limit cycle anywhere in it is an oscillation. Swings are measured against the sensing resolution,
//! one encoder count at the tool ([`Run::tool_count_m`]); a static penetration below it cannot be measured, so the
//! static stiffness is then reported as the lower bound `force / count`.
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

/// Largest value (−∞ for none; NaN if any value is NaN, so a missing sample is never read as a small one).
pub fn peak(xs: &[f64]) -> f64 {
    xs.iter().copied().fold(f64::NEG_INFINITY, |a, v| if a.is_nan() || v.is_nan() { f64::NAN } else { a.max(v) })
}

/// Median (NaN for none or if any value is NaN).
pub fn median(xs: &[f64]) -> f64 {
    if xs.is_empty() || xs.iter().any(|v| v.is_nan()) {
        return f64::NAN;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

/// Largest minus smallest value (0 for none; NaN if any value is NaN).
pub fn peak_to_peak(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return 0.0;
    }
    peak(xs) + peak(&xs.iter().map(|v| -v).collect::<Vec<_>>())
}

/// The frequency (Hz) of the largest non-constant component of `x` sampled every `h_s` seconds: the peak of
/// the magnitude of its discrete Fourier transform after removing the mean, over the bins 1 … N/2. `None` for
/// fewer than four samples or a constant series.
pub fn dominant_frequency_hz(x: &[f64], h_s: f64) -> Option<f64> {
    let n = x.len();
    if n < 4 {
        return None;
    }
    let m = mean(x);
    let mut best = (0.0, None);
    for k in 1..=n / 2 {
        let w = std::f64::consts::TAU * k as f64 / n as f64;
        let (re, im) = x.iter().enumerate().fold((0.0, 0.0), |(re, im), (i, v)| {
            let a = w * i as f64;
            (re + (v - m) * a.cos(), im - (v - m) * a.sin())
        });
        let power = re * re + im * im;
        if power > best.0 {
            best = (power, Some(k as f64 / (n as f64 * h_s)));
        }
    }
    best.1
}

/// Free → contact edges of a contact series (a series that starts in contact counts that as one).
pub fn contact_entries(contact: &[bool]) -> usize {
    let mut previous = false;
    contact.iter().filter(|&&c| std::mem::replace(&mut previous, c) != c && c).count()
}

/// Work (J) done by `force_n[k]` over the displacement `position_m[k+1] − position_m[k]`, summed: positive when
/// the force pushes along the motion (energy into what it pushes).
pub fn work_j(force_n: &[[f64; 3]], position_m: &[[f64; 3]]) -> f64 {
    force_n
        .iter()
        .zip(position_m.windows(2))
        .map(|(f, x)| (0..3).map(|i| f[i] * (x[1][i] - x[0][i])).sum::<f64>())
        .sum()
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

/// Largest absolute value (0 for none; NaN if any value is NaN).
pub fn max_abs(xs: impl IntoIterator<Item = f64>) -> f64 {
    xs.into_iter().fold(0.0_f64, |a, v| if a.is_nan() || v.is_nan() { f64::NAN } else { a.max(v.abs()) })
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

/// Projector onto the directions the given unit normals leave free (Gram–Schmidt; nearly dependent normals
/// are skipped).
fn tangent_projector(normals: &[Vector3<f64>]) -> nalgebra::Matrix3<f64> {
    let mut basis: Vec<Vector3<f64>> = Vec::new();
    for n in normals {
        let q = basis.iter().fold(*n, |q, b| q - b * b.dot(&q));
        if let Some(q) = q.try_normalize(1e-6) {
            basis.push(q);
        }
    }
    basis.iter().fold(nalgebra::Matrix3::identity(), |p, q| p - q * q.transpose())
}

/// The dynamic stiffness any causal controller at this period can reach against a step push of `force_n`:
/// the tool flies free for two periods `T = 2h` (the sample after the step, then one period of transport delay:
/// `x₁ = F T² / 2m`, `v = F T / m`), then the drives brake it with at most `C − F` (C their force capacity along
/// the normal) helped by the hand's damping `b`: stopping takes
/// `x₂ = (m / b) (v − (C − F)/b · ln(1 + b v / (C − F)))` (`m v² / 2 (C − F)` without damping). The bound is
/// `F / (x₁ + x₂)`; 0 when the drives cannot hold the push at all. Also the period at which the bound would reach
/// 1e5 N/m (bisection; it falls monotonically with the period), `None` if none does.
pub fn dynamic_stiffness_bound(
    force_n: f64,
    capacity_n: f64,
    mass_kg: f64,
    hand_damping_n_s_per_m: f64,
    period_s: f64,
) -> (f64, Option<f64>) {
    if !(force_n > 0.0 && capacity_n > force_n && mass_kg > 0.0 && hand_damping_n_s_per_m >= 0.0) {
        return (0.0, None);
    }
    let (m, b, brake) = (mass_kg, hand_damping_n_s_per_m, capacity_n - force_n);
    let bound = |h: f64| {
        let t = 2.0 * h;
        let (x1, v) = (force_n * t * t / (2.0 * m), force_n * t / m);
        let bv = b * v / brake;
        // For small b v / brake the series of v − brake/b ln(1 + b v/brake) is m v²/(2 brake) (1 − 2/3 bv + …).
        let x2 = if bv < 1e-6 { m * v * v / (2.0 * brake) } else { (m / b) * (v - brake / b * bv.ln_1p()) };
        force_n / (x1 + x2)
    };
    let (mut lo, mut hi) = (1e-7, 1.0);
    if bound(lo) < 1e5 {
        return (bound(period_s), None);
    }
    for _ in 0..200 {
        let mid = (lo * hi).sqrt();
        if bound(mid) >= 1e5 { lo = mid } else { hi = mid }
    }
    (bound(period_s), Some(lo))
}

fn physical_bounds(m: &mut Metrics, limits: &crate::run::ContactLimits, push_n: f64, hand_damping: f64, period_s: f64) {
    num(m, "device_force_capacity_n", limits.force_capacity_n);
    num(m, "effective_mass_kg", limits.effective_mass_kg);
    if push_n > 0.0 {
        let (bound, period) =
            dynamic_stiffness_bound(push_n, limits.force_capacity_n, limits.effective_mass_kg, hand_damping, period_s);
        num(m, "stiffness_dynamic_bound_n_per_m", bound);
        if let Some(h) = period {
            num(m, "period_for_dynamic_1e5_s", h);
        }
    }
}

/// A wall touches the tool when the true penetration is above −0.1 mm at the event or at the end.
const TOUCH_M: f64 = 1e-4;

fn walls(m: &mut Metrics, scenario: &Scenario, run: &Run, pre: &[&Sample], post: &[&Sample], steady: &[&Sample]) {
    let a = &scenario.analysis;
    let pen = |v: &[&Sample]| v.iter().map(|x| x.penetration_m.unwrap_or(f64::NAN)).collect::<Vec<_>>();
    let count_m = run.tool_count_m.unwrap_or(f64::NAN);
    if let Some(c) = run.tool_count_m {
        num(m, "tool_count_m", c);
    }
    let tolerance_m = a.oscillation_tolerance_m.unwrap_or(count_m);
    let post_pen = pen(post);
    let peak_m = peak(&post_pen);
    num(m, "penetration_peak_m", peak_m);
    num(m, "penetration_approach_peak_m", peak(&pen(pre)).max(0.0));
    let tail = pen(steady);
    let steady_pen = median(&tail);
    let steady_force = median(&steady.iter().map(|x| x.force_normal_n.unwrap_or(f64::NAN)).collect::<Vec<_>>());
    num(m, "penetration_steady_m", steady_pen);
    num(m, "force_steady_n", steady_force);

    // Ripple over the whole steady window: penetration, the hand's normal force, every joint's torque.
    num(m, "penetration_ripple_m", peak_to_peak(&tail));
    let normal_force: Vec<f64> = steady.iter().map(|x| x.force_normal_n.unwrap_or(f64::NAN)).collect();
    num(m, "force_ripple_n", peak_to_peak(&normal_force));
    let torque_ripple = (0..6).map(|j| peak_to_peak(&steady.iter().map(|x| x.applied_nm[j]).collect::<Vec<_>>()));
    num(m, "torque_ripple_nm", torque_ripple.fold(0.0, f64::max));
    let steady_reversals = reversals(&tail, tolerance_m);
    num(m, "penetration_reversals", steady_reversals as f64);
    if let Some(f) = dominant_frequency_hz(&tail, run.period_s).filter(|_| peak_to_peak(&tail) > 0.0) {
        num(m, "ripple_frequency_hz", f);
    }
    // Sustained: a whole period of swing beyond one count (two reversals) anywhere in the steady window.
    flag(m, "oscillation", steady_reversals >= 2 || tail.iter().any(|p| !p.is_finite()));

    // The bound is for a step push at the event (the matrix's case, wall-push-10n's): other profiles (a press held
    // from before the event, a ramp) are not what it describes.
    let step_at_event = scenario.hand.force.iter().any(
        |f| matches!(f, tau_sim::ForceProfile::Step { at_s, .. } if (at_s - a.event_s).abs() < 0.5 * run.period_s),
    );
    if let Some(limits) = run.contact_limits.filter(|_| step_at_event) {
        let hand_damping = scenario.hand.spring.as_ref().map_or(0.0, |h| h.damping_n_s_per_m);
        physical_bounds(m, &limits, steady_force, hand_damping, run.period_s);
    }
    let in_contact_at_end = steady.iter().all(|x| x.contact);
    if in_contact_at_end && steady_force > 0.0 {
        // Below one count the penetration is not measured but bounded: the stiffness is at least force / count.
        let below = !(steady_pen >= count_m);
        flag(m, "stiffness_static_lower_bound", below);
        num(m, "stiffness_static_n_per_m", steady_force / if below { count_m } else { steady_pen });
        if peak_m > 0.0 {
            num(m, "stiffness_dynamic_n_per_m", steady_force / peak_m);
        }
    }
    let t: Vec<f64> = post.iter().map(|x| x.t_s).collect();
    let band = a.settle_band_m.max(0.02 * peak_m.abs());
    if let Some(ts) = settling_time_s(&t, &post_pen, steady_pen, band) {
        num(m, "settling_time_s", ts);
    }
    num(m, "contact_fraction", post.iter().filter(|x| x.contact).count() as f64 / post.len().max(1) as f64);
    let contact: Vec<bool> = run.samples.iter().map(|x| x.contact).collect();
    num(m, "contact_entries", contact_entries(&contact) as f64);

    // Sliding and sideways force: along the directions the walls touching the tool leave free.
    if let (Some(first), Some(last)) = (post.first(), post.last()) {
        let mut normals: Vec<Vector3<f64>> = run
            .walls
            .iter()
            .filter(|w| [first, last].iter().any(|x| w.penetration_m(&Vector3::from(x.tcp_m)) > -TOUCH_M))
            .map(|w| w.normal().into_inner())
            .collect();
        if normals.is_empty() {
            normals.extend(run.walls.first().map(|w| w.normal().into_inner()));
        }
        let free = tangent_projector(&normals);
        let x0 = Vector3::from(first.tcp_m);
        num(m, "slide_distance_m", max_abs(post.iter().map(|x| (free * (Vector3::from(x.tcp_m) - x0)).norm())));
        let sideways =
            |v: &[&Sample]| v.iter().map(|x| (free * Vector3::from(x.device_force_n)).norm()).collect::<Vec<_>>();
        num(m, "device_force_tangential_max_n", max_abs(sideways(post)));
        num(m, "device_force_tangential_steady_n", median(&sideways(steady)));
        // While the tool slides (faster than the stick speed along the surface): the device's tangential force over
        // its normal force, medians over those cycles — the rendered kinetic friction coefficient (0 on a
        // frictionless wall). Needs 20 sliding cycles.
        let sliding: Vec<&Sample> = post
            .windows(2)
            .filter(|w| {
                let v = (Vector3::from(w[1].tcp_m) - Vector3::from(w[0].tcp_m)) / run.period_s;
                (free * v).norm() > tau_haptics::STICK_SPEED_M_PER_S
            })
            .map(|w| w[0])
            .collect();
        if sliding.len() >= 20 {
            let normal: Vec<f64> = sliding
                .iter()
                .map(|x| (Vector3::from(x.device_force_n) - free * Vector3::from(x.device_force_n)).norm())
                .collect();
            num(m, "friction_ratio_sliding", median(&sideways(&sliding)) / median(&normal));
        }
    }
    // Energy the device puts into the hand: over the push, and over the steady window (a passive wall does no
    // net work there; a limit cycle the device sustains does).
    let work = |v: &[&Sample]| {
        work_j(&v.iter().map(|x| x.device_force_n).collect::<Vec<_>>(), &v.iter().map(|x| x.tcp_m).collect::<Vec<_>>())
    };
    num(m, "device_work_push_j", work(post));
    num(m, "device_work_steady_j", work(steady));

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
    fn reductions_propagate_nan_so_a_missing_sample_is_never_read_as_zero() {
        // f64::max drops NaN: a missing reference (NaN) would read as zero deviation.
        assert!(max_abs([0.0, f64::NAN, 1e-3]).is_nan());
        assert!(max_abs([f64::NAN]).is_nan());
        assert!(peak(&[1.0, f64::NAN]).is_nan() && peak(&[f64::NAN, 1.0]).is_nan());
        assert!(median(&[1.0, f64::NAN, 2.0]).is_nan());
        assert!(peak_to_peak(&[1.0, f64::NAN]).is_nan());
        // A NaN metric misses every range row.
        let mut m = Metrics::new();
        m.insert("a".into(), Value::Number(max_abs([f64::NAN])));
        let mut e = BTreeMap::new();
        e.insert("a".into(), Expectation::Range { min: None, max: Some(1.0) });
        assert_eq!(check(&e, &m).len(), 1);
    }

    #[test]
    fn median_is_robust_where_the_mean_is_not() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(&[]).is_nan());
        // One outlier moves the mean by 1e3 and the median not at all.
        let mut x = vec![1.0; 99];
        x.push(1e5);
        assert_eq!(median(&x), 1.0);
        assert!(mean(&x) > 1000.0);
    }

    /// A one-count limit cycle sampled at 1 kHz: ±`amplitude` at `hz`, with an offset.
    fn limit_cycle(n: usize, amplitude: f64, hz: f64) -> Vec<f64> {
        (0..n).map(|k| 1e-6 + amplitude * (std::f64::consts::TAU * hz * k as f64 * 1e-3).sin()).collect()
    }

    #[test]
    fn ripple_and_its_frequency_see_a_limit_cycle_and_not_a_settled_signal() {
        // The defect: ±10 µm at 65 Hz over a 0.2 s window (what wall-push-10n did).
        let buzz = limit_cycle(200, 1e-5, 65.0);
        assert!((peak_to_peak(&buzz) - 2e-5).abs() < 1e-6, "{}", peak_to_peak(&buzz));
        let f = dominant_frequency_hz(&buzz, 1e-3).expect("a frequency");
        assert!((f - 65.0).abs() <= 5.0, "{f}");
        // 33 periods in the window: 2 reversals each beyond one count (6.5 µm).
        let r = reversals(&buzz, 6.5e-6);
        assert!((25..=27).contains(&r), "{r}");
        // Without it: a settled signal with sub-count jitter has no ripple beyond the count and no reversal.
        let settled: Vec<f64> = (0..200).map(|k| 1e-6 + if k % 3 == 0 { 2e-6 } else { 0.0 }).collect();
        assert!(peak_to_peak(&settled) <= 2e-6 + 1e-18);
        assert_eq!(reversals(&settled, 6.5e-6), 0);
        assert_eq!(dominant_frequency_hz(&[1.0; 200], 1e-3), None);
        assert_eq!(dominant_frequency_hz(&[1.0, 2.0], 1e-3), None);
    }

    #[test]
    fn contact_entries_count_chatter() {
        // The defect: contact, release, contact three times on one touch.
        let chatter = [false, false, true, true, false, true, false, true, true, true];
        assert_eq!(contact_entries(&chatter), 3);
        // A clean touch and a clean release: one entry.
        assert_eq!(contact_entries(&[false, true, true, true, false, false]), 1);
        assert_eq!(contact_entries(&[true, true]), 1);
        assert_eq!(contact_entries(&[false, false]), 0);
    }

    #[test]
    fn work_is_positive_when_the_device_pushes_along_the_motion() {
        // The defect: a force in phase with the velocity (an active device feeding a limit cycle).
        let n = 1000;
        let x: Vec<[f64; 3]> = (0..=n).map(|k| [1e-5 * (k as f64 * 0.1).sin(), 0.0, 0.0]).collect();
        let active: Vec<[f64; 3]> = (0..n).map(|k| [((k as f64 + 0.5) * 0.1).cos(), 0.0, 0.0]).collect();
        assert!(work_j(&active, &x) > 0.0);
        // A continuous spring (its force at each step's midpoint) returns what it took: no net work beyond the
        // energy it stores between the ends. Held over each step from its start (a sampled spring, as a ZOH
        // torque) it is slightly active: +k/2 Σ Δx², the sampled-data energy leak the metric must show.
        let k = 1e5;
        let stored = 0.5 * k * (x[n][0] * x[n][0] - x[0][0] * x[0][0]);
        let continuous: Vec<[f64; 3]> = x.windows(2).map(|w| [-k * 0.5 * (w[0][0] + w[1][0]), 0.0, 0.0]).collect();
        assert!((work_j(&continuous, &x) + stored).abs() < 1e-15, "{}", work_j(&continuous, &x) + stored);
        let sampled: Vec<[f64; 3]> = x[..n].iter().map(|p| [-k * p[0], 0.0, 0.0]).collect();
        let leak = 0.5 * k * x.windows(2).map(|w| (w[1][0] - w[0][0]).powi(2)).sum::<f64>();
        assert!((work_j(&sampled, &x) + stored - leak).abs() < 1e-15 && leak > 0.0);
        let damper: Vec<[f64; 3]> = active.iter().map(|f| [-f[0], 0.0, 0.0]).collect();
        assert!(work_j(&damper, &x) < 0.0);
        // Force across the motion does no work.
        let across: Vec<[f64; 3]> = (0..n).map(|_| [0.0, 5.0, 0.0]).collect();
        assert_eq!(work_j(&across, &x), 0.0);
    }

    #[test]
    fn the_dynamic_stiffness_bound_follows_delay_mass_and_torque() {
        // 10 N on 0.5 kg for 2 ms: 40 µm of free flight; with 30 N of capacity 20 µm more to stop.
        let (k, h) = dynamic_stiffness_bound(10.0, 30.0, 0.5, 0.0, 1e-3);
        assert!((k - 10.0 / 60e-6).abs() < 1e-6 * k, "{k}");
        // The period that gives 1e5 N/m: without damping the bound scales with 1 / h².
        let h = h.expect("reachable");
        assert!((h - 1e-3 * (k / 1e5).sqrt()).abs() < 1e-12, "{h}");
        let (k_at_h, _) = dynamic_stiffness_bound(10.0, 30.0, 0.5, 0.0, h);
        assert!((k_at_h - 1e5).abs() < 1e-6, "{k_at_h}");
        // The hand's damping helps the brake: a higher bound, continuous at b → 0.
        let (damped, _) = dynamic_stiffness_bound(10.0, 30.0, 0.5, 20.0, 1e-3);
        let (slight, _) = dynamic_stiffness_bound(10.0, 30.0, 0.5, 1e-9, 1e-3);
        assert!(damped > k && (slight - k).abs() < 1e-6 * k, "{damped} {slight}");
        // Drives barely stronger than the push: the stop takes long, the bound falls (the torque limit binds).
        let (weak, h_weak) = dynamic_stiffness_bound(10.0, 12.8, 0.5, 0.0, 1e-3);
        assert!(weak < 0.4 * k && h_weak.expect("reachable") < 1e-3, "{weak}");
        // Drives that cannot hold the push: no stiffness at all.
        assert_eq!(dynamic_stiffness_bound(10.0, 9.0, 0.5, 0.0, 1e-3), (0.0, None));
        assert_eq!(dynamic_stiffness_bound(10.0, f64::NAN, 0.5, 0.0, 1e-3), (0.0, None));
    }

    #[test]
    fn tangent_projector_removes_the_touching_normals() {
        let n = Vector3::new(1.0, 0.0, 0.0);
        let p = tangent_projector(&[n]);
        assert!((p * Vector3::new(2.0, 3.0, 4.0) - Vector3::new(0.0, 3.0, 4.0)).amax() < 1e-15);
        // Two walls: only their common edge direction is free; a duplicate normal changes nothing.
        let p2 = tangent_projector(&[n, Vector3::new(0.0, 1.0, 0.0), n]);
        assert!((p2 * Vector3::new(2.0, 3.0, 4.0) - Vector3::new(0.0, 0.0, 4.0)).amax() < 1e-15);
        assert_eq!(tangent_projector(&[]), nalgebra::Matrix3::identity());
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

    /// A synthetic wall run: a wall through the origin with normal +x, the tool pressed into it with 10 N from
    /// 0.3 s, the event at 0.6 s, the steady window the last 0.2 s; `defect` alters it.
    fn synthetic(defect: impl Fn(usize, &mut Sample)) -> (Scenario, Run) {
        let text = "name = \"x\"\ndescription = \"d\"\nduration_s = 1.2\n[analysis]\nevent_s = 0.6\nsteady_s = 0.2\n";
        let scenario = Scenario::parse(text, std::path::Path::new("s.toml")).expect("scenario");
        let samples = (0..1200)
            .map(|k| {
                let pressed = k >= 300;
                let pen = if pressed { 1e-6 } else { -1e-3 };
                let mut x = Sample {
                    t_s: k as f64 * 1e-3,
                    q_rad: [0.0; 6],
                    tcp_m: [-pen, 0.0, 0.0],
                    rpy_rad: [0.0; 3],
                    reference_q_rad: None,
                    reference_tcp_m: None,
                    command_nm: [0.0; 6],
                    gravity_nm: [0.0; 6],
                    applied_nm: [0.5; 6],
                    contact: pressed,
                    penetration_m: Some(pen),
                    force_n: [if pressed { -10.0 } else { 0.0 }, 0.0, 0.0],
                    force_normal_n: Some(if pressed { 10.0 } else { 0.0 }),
                    device_force_n: [if pressed { 10.0 } else { 0.0 }, 0.0, 0.0],
                    fault: false,
                };
                defect(k, &mut x);
                x.penetration_m = Some(-x.tcp_m[0]);
                x
            })
            .collect();
        let wall = tau_haptics::Wall::new(Vector3::zeros(), Vector3::x()).expect("wall");
        let run = Run {
            samples,
            period_s: 1e-3,
            diverged_at_s: None,
            wall_clock_s: 0.1,
            walls: vec![wall],
            first_fault: None,
            tool_count_m: Some(6.5e-6),
            contact_limits: None,
        };
        (scenario, run)
    }

    fn metrics_of(defect: impl Fn(usize, &mut Sample)) -> Metrics {
        let (scenario, run) = synthetic(defect);
        evaluate(&scenario, &run, &[0.0; 3])
    }

    fn number(m: &Metrics, key: &str) -> f64 {
        match m.get(key) {
            Some(Value::Number(v)) => *v,
            other => panic!("{key}: {other:?}"),
        }
    }

    #[test]
    fn a_clean_wall_run_has_no_defect() {
        let m = metrics_of(|_, _| {});
        assert_eq!(m.get("oscillation"), Some(&Value::Flag(false)));
        assert_eq!(number(&m, "penetration_reversals"), 0.0);
        assert_eq!(number(&m, "penetration_ripple_m"), 0.0);
        assert_eq!(number(&m, "contact_entries"), 1.0);
        assert_eq!(number(&m, "slide_distance_m"), 0.0);
        assert_eq!(number(&m, "device_force_tangential_max_n"), 0.0);
        assert_eq!(number(&m, "device_work_steady_j"), 0.0);
        // 1 µm is below the 6.5 µm count: the stiffness is reported as the lower bound 10 N / 6.5 µm.
        assert_eq!(m.get("stiffness_static_lower_bound"), Some(&Value::Flag(true)));
        assert!((number(&m, "stiffness_static_n_per_m") - 10.0 / 6.5e-6).abs() < 1e-3);
        assert!(!m.contains_key("ripple_frequency_hz"));
    }

    #[test]
    fn a_buzz_anywhere_in_the_steady_window_is_an_oscillation() {
        // ±10 µm at 65 Hz over the window (but not at its last two samples: the old verdict's blind spot).
        let m = metrics_of(|k, x| {
            if (1000..1190).contains(&k) {
                x.tcp_m[0] = -1e-6 - 1e-5 * (std::f64::consts::TAU * 65.0 * k as f64 * 1e-3).sin();
            }
        });
        assert_eq!(m.get("oscillation"), Some(&Value::Flag(true)));
        assert!(number(&m, "penetration_reversals") >= 20.0);
        assert!((number(&m, "penetration_ripple_m") - 2e-5).abs() < 1e-6);
        assert!((number(&m, "ripple_frequency_hz") - 65.0).abs() <= 5.0);
        // Within one count (±3 µm) it is not.
        let calm = metrics_of(|k, x| {
            if k >= 1000 {
                x.tcp_m[0] = -1e-6 - 3e-6 * (std::f64::consts::TAU * 65.0 * k as f64 * 1e-3).sin();
            }
        });
        assert_eq!(calm.get("oscillation"), Some(&Value::Flag(false)));
    }

    #[test]
    fn a_measurable_static_penetration_gives_the_stiffness_itself() {
        let m = metrics_of(|k, x| {
            if k >= 300 {
                x.tcp_m[0] = -1e-5;
            }
        });
        assert_eq!(m.get("stiffness_static_lower_bound"), Some(&Value::Flag(false)));
        assert!((number(&m, "stiffness_static_n_per_m") - 1e6).abs() < 1e-3);
    }

    #[test]
    fn a_sideways_push_shows_as_tangential_force_and_slide() {
        // After the push the device pushes 2 N along +y and the tool climbs 13 mm.
        let m = metrics_of(|k, x| {
            if k >= 600 {
                let s = ((k - 600) as f64 / 200.0).min(1.0);
                x.tcp_m[1] = 0.013 * s;
                x.device_force_n[1] = 2.0;
            }
        });
        assert!((number(&m, "slide_distance_m") - 0.013).abs() < 1e-12);
        assert!((number(&m, "device_force_tangential_max_n") - 2.0).abs() < 1e-12);
        assert!((number(&m, "device_force_tangential_steady_n") - 2.0).abs() < 1e-12);
        // Pushing the tool along its motion: energy into the hand.
        assert!(number(&m, "device_work_push_j") > 0.02);
    }

    #[test]
    fn chatter_on_touch_counts_every_entry() {
        let m = metrics_of(|k, x| {
            if (305..310).contains(&k) || (320..330).contains(&k) {
                x.contact = false;
            }
        });
        assert_eq!(number(&m, "contact_entries"), 3.0);
    }
}
