//! The workspace matrix (`tau cosim --matrix`): the wall-push scenario generated over the workspace, so that the
//! wall is judged everywhere and in every direction, not at the one place and direction the design was tuned at.
//!
//! - **Places**: the 27 points of a 3 × 3 × 3 grid over the workspace box, at ±[`PLACE_FRACTION`] of its half
//!   extents from the centre (centre, 6 face centres, 12 edge midpoints, 8 corners), so that the tool and the
//!   virtual wall stay clear of the box's own faces (which are walls too).
//! - **Directions**: at each place every axis direction `u` (±x, ±y, ±z) along which the tool, starting
//!   [`APPROACH_M`] before the place, starts inside the grid: 6 at the centre, 5 at a face, 4 at an edge, 3 at a
//!   corner (108 in all). The wall goes through the place with its outward normal `−u`.
//! - **Tool orientations**: level, and tilted by ±0.2 rad ([`TILTS`]).
//! - **Hands** ([`HANDS`]): a light grip (200 N/m, 4 N·s/m, the shipped scenarios' hand) and a firm one.
//!
//! Each case: the hand's spring target moves from the start to 1 mm behind the wall over 0.3 s (≈ 37 mm/s), a
//! 10 N step along `u` at 0.6 s, 1.2 s in all, the last 0.2 s the steady window; all realism on. Its metrics are
//! [`crate::metrics::evaluate`]'s; its acceptance rows the rendering issue's ([`acceptance_rows`]); per place
//! (and orientation and hand) the ratio of the stiffest to the softest direction's dynamic stiffness. The cases
//! run in parallel over the cores; the result is deterministic (each case is).
//!
//! Not here: the metrics (`metrics.rs`), the run (`run.rs`), the command line (`tau cosim`).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::Serialize;
use tau_setup::{Scenario, Setup};

use crate::metrics::{Metrics, Value, check, evaluate};
use crate::run::run;

/// Places lie at this fraction of the workspace box's half extents from its centre.
pub const PLACE_FRACTION: f64 = 0.8;
/// The tool starts this far before the wall (m).
pub const APPROACH_M: f64 = 0.01;
/// The push (N).
pub const PUSH_N: f64 = 10.0;

/// A tool orientation of the matrix.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Tilt {
    /// Short name.
    pub name: &'static str,
    /// Roll, pitch, yaw from the operating orientation (rad).
    pub rpy_rad: [f64; 3],
}

/// Level, rolled by +0.2 rad, pitched by −0.2 rad.
pub const TILTS: [Tilt; 3] = [
    Tilt { name: "level", rpy_rad: [0.0, 0.0, 0.0] },
    Tilt { name: "roll+0.2", rpy_rad: [0.2, 0.0, 0.0] },
    Tilt { name: "pitch-0.2", rpy_rad: [0.0, -0.2, 0.0] },
];

/// A hand model of the matrix: the spring–damper grip that follows the target.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct HandModel {
    /// Short name.
    pub name: &'static str,
    /// Grip stiffness (N/m).
    pub stiffness_n_per_m: f64,
    /// Grip damping (N·s/m).
    pub damping_n_s_per_m: f64,
}

/// A light grip (the shipped scenarios' hand) and a firm one.
pub const HANDS: [HandModel; 2] = [
    HandModel { name: "light", stiffness_n_per_m: 200.0, damping_n_s_per_m: 4.0 },
    HandModel { name: "firm", stiffness_n_per_m: 1000.0, damping_n_s_per_m: 20.0 },
];

/// What the matrix covers.
#[derive(Clone, Debug, PartialEq)]
pub struct MatrixSettings {
    /// Places as grid indices in {−1, 0, 1}³.
    pub places: Vec<[i8; 3]>,
    /// Tool orientations.
    pub tilts: Vec<Tilt>,
    /// Hand models.
    pub hands: Vec<HandModel>,
    /// Worker threads (at least 1).
    pub threads: usize,
    /// Control period to run every case at (s; `None`: the gain file's). Another period than the file's is
    /// designed on the spot at the operating point (`Setup::gains_for`), with the configuration's weights.
    pub period_s: Option<f64>,
}

impl Default for MatrixSettings {
    fn default() -> Self {
        let mut places = Vec::new();
        for x in -1..=1 {
            for y in -1..=1 {
                for z in -1..=1 {
                    places.push([x, y, z]);
                }
            }
        }
        MatrixSettings {
            places,
            tilts: TILTS.to_vec(),
            hands: HANDS.to_vec(),
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            period_s: None,
        }
    }
}

/// One case of the matrix.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Case {
    /// Grid index of the place, each in {−1, 0, 1}.
    pub place: [i8; 3],
    /// The push direction, a signed axis (`[0, 0, −1]`: down).
    pub push: [i8; 3],
    /// Tool orientation.
    pub tilt: Tilt,
    /// Hand model.
    pub hand: HandModel,
}

fn axis_name(push: [i8; 3]) -> String {
    let k = push.iter().position(|&c| c != 0).unwrap_or(0);
    format!("{}{}", if push[k] < 0 { "-" } else { "+" }, ["x", "y", "z"][k])
}

fn place_name(place: [i8; 3]) -> String {
    let sign = |c: i8| match c {
        -1 => "-",
        1 => "+",
        _ => "0",
    };
    format!("({},{},{})", sign(place[0]), sign(place[1]), sign(place[2]))
}

impl Case {
    /// `place(+,0,-) push -x roll+0.2 light`.
    pub fn name(&self) -> String {
        format!("place{} push {} {} {}", place_name(self.place), axis_name(self.push), self.tilt.name, self.hand.name)
    }

    /// The case as a scenario file (the same schema as `config/scenarios/*.toml`), offsets from the operating
    /// point `origin_m`, in the workspace box `center_m ± half_extent_m`.
    pub fn scenario_toml(&self, origin_m: [f64; 3], center_m: [f64; 3], half_extent_m: [f64; 3]) -> String {
        let u: [f64; 3] = std::array::from_fn(|k| f64::from(self.push[k]));
        let place: [f64; 3] = std::array::from_fn(|k| {
            center_m[k] + f64::from(self.place[k]) * PLACE_FRACTION * half_extent_m[k] - origin_m[k]
        });
        let start: [f64; 3] = std::array::from_fn(|k| place[k] - APPROACH_M * u[k]);
        let behind: [f64; 3] = std::array::from_fn(|k| place[k] + 1e-3 * u[k]);
        let normal: [f64; 3] = std::array::from_fn(|k| -u[k]);
        let force: [f64; 3] = std::array::from_fn(|k| PUSH_N * u[k]);
        let v = |a: [f64; 3]| format!("[{:?}, {:?}, {:?}]", a[0], a[1], a[2]);
        let mut s = String::new();
        let _ = writeln!(s, "name = {:?}", self.name());
        let _ = writeln!(s, "description = \"workspace matrix case\"");
        let _ = writeln!(s, "duration_s = 1.2");
        let _ = writeln!(s, "start_offset_m = {}", v(start));
        let _ = writeln!(s, "start_rpy_rad = {}", v(self.tilt.rpy_rad));
        let _ = writeln!(s, "\n[[wall]]\npoint_offset_m = {}\nnormal = {}", v(place), v(normal));
        let _ = writeln!(
            s,
            "\n[hand.spring]\nstiffness_n_per_m = {:?}\ndamping_n_s_per_m = {:?}",
            self.hand.stiffness_n_per_m, self.hand.damping_n_s_per_m
        );
        let _ = writeln!(
            s,
            "[hand.spring.target]\nwaypoints = [[0.0, {:?}, {:?}, {:?}], [0.3, {:?}, {:?}, {:?}]]",
            start[0], start[1], start[2], behind[0], behind[1], behind[2]
        );
        let _ = writeln!(s, "\n[[hand.force]]\nkind = \"step\"\nforce_n = {}\nat_s = 0.6", v(force));
        let _ = writeln!(s, "\n[analysis]\nevent_s = 0.6\nsteady_s = 0.2");
        s.push_str("\n[acceptance]\n");
        s.push_str(ACCEPTANCE_TOML);
        s
    }
}

/// The rendering issue's per-case acceptance rows, as `[acceptance]` of each generated scenario.
const ACCEPTANCE_TOML: &str = "diverged = false
fault_cycles = { max = 0.0 }
stiffness_static_n_per_m = { min = 1e6 }
stiffness_dynamic_n_per_m = { min = 1e5 }
oscillation = false
device_force_tangential_max_n = { max = 0.1 }
slide_distance_m = { max = 5e-4 }
contact_entries = { max = 1.0 }
";

/// The keys of the per-case acceptance rows, in the order of the report.
pub fn acceptance_rows() -> Vec<&'static str> {
    ACCEPTANCE_TOML.lines().filter_map(|l| l.split(" = ").next()).collect()
}

/// Largest stiffest-to-softest direction ratio of the dynamic stiffness at a place (the bound).
pub const DIRECTION_RATIO_MAX: f64 = 1.5;

/// Every case of the settings: places × the directions that start inside × orientations × hands.
pub fn cases(settings: &MatrixSettings) -> Vec<Case> {
    let mut out = Vec::new();
    for &place in &settings.places {
        for k in 0..3 {
            for sign in [-1i8, 1] {
                // The start, APPROACH_M before the place against `u`, must lie inside the grid: no push from
                // outside (a place on the +x face takes no −x push).
                if place[k] != 0 && place[k] != sign {
                    continue;
                }
                let mut push = [0i8; 3];
                push[k] = sign;
                for &tilt in &settings.tilts {
                    for &hand in &settings.hands {
                        out.push(Case { place, push, tilt, hand });
                    }
                }
            }
        }
    }
    out
}

/// One case's result.
#[derive(Clone, Debug, Serialize)]
pub struct CaseResult {
    /// The case.
    pub case: Case,
    /// Its metrics (empty when it could not run).
    pub metrics: Metrics,
    /// The acceptance rows it misses, as `key: expected …, got …` lines.
    pub unmet: Vec<String>,
    /// The first controller fault or rendering error, with its time (s).
    pub first_fault: Option<(f64, String)>,
    /// Why it could not run (the scenario or the start pose was refused).
    pub error: Option<String>,
}

impl CaseResult {
    /// A numeric metric (NaN when absent).
    pub fn number(&self, key: &str) -> f64 {
        match self.metrics.get(key) {
            Some(Value::Number(v)) => *v,
            _ => f64::NAN,
        }
    }
}

fn run_case(setup: &Setup, case: &Case, period_s: Option<f64>) -> CaseResult {
    let origin = setup.origin().position_m;
    let ws = &setup.model.kinematics().geometry().workspace;
    let arr = |v: &nalgebra::Vector3<f64>| [v.x, v.y, v.z];
    let text = case.scenario_toml(arr(&origin), arr(&ws.center_m), arr(&ws.half_extent_m));
    let failed = |error: String| CaseResult {
        case: *case,
        metrics: Metrics::new(),
        unmet: vec!["the case did not run".into()],
        first_fault: None,
        error: Some(error),
    };
    let mut scenario = match Scenario::parse(&text, std::path::Path::new("matrix-case.toml")) {
        Ok(s) => s,
        Err(e) => return failed(e.to_string()),
    };
    if period_s.is_some() {
        scenario.simulation.period_s = period_s;
    }
    match run(setup, &scenario, None) {
        Ok(r) => {
            let metrics = evaluate(&scenario, &r, &arr(&origin));
            let unmet = check(&scenario.acceptance, &metrics);
            CaseResult { case: *case, metrics, unmet, first_fault: r.first_fault, error: None }
        }
        Err(e) => failed(e.to_string()),
    }
}

/// Runs every case of `settings` on `settings.threads` threads; the results in [`cases`] order.
pub fn run_matrix(setup: &Setup, settings: &MatrixSettings) -> Vec<CaseResult> {
    let all = cases(settings);
    let next = AtomicUsize::new(0);
    let threads = settings.threads.clamp(1, all.len().max(1));
    let mut results: Vec<(usize, CaseResult)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(case) = all.get(i) else { break };
                        mine.push((i, run_case(setup, case, settings.period_s)));
                    }
                    mine
                })
            })
            .collect();
        workers.into_iter().flat_map(|w| w.join().unwrap_or_default()).collect()
    });
    results.sort_by_key(|(i, _)| *i);
    results.into_iter().map(|(_, r)| r).collect()
}

/// One metric over the matrix.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Spread {
    /// metrics.json key.
    pub key: &'static str,
    /// Smallest value.
    pub min: f64,
    /// Median.
    pub median: f64,
    /// Largest value.
    pub max: f64,
    /// The worst case's name (smallest for a stiffness, largest otherwise).
    pub worst: String,
    /// Cases that have the metric.
    pub cases: usize,
}

/// The directions at one place (for one orientation and hand).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlaceDirections {
    /// Grid index.
    pub place: [i8; 3],
    /// Orientation name.
    pub tilt: &'static str,
    /// Hand name.
    pub hand: &'static str,
    /// Softest direction's dynamic stiffness (N/m) and its name.
    pub softest: (f64, String),
    /// Stiffest direction's dynamic stiffness (N/m) and its name.
    pub stiffest: (f64, String),
    /// Stiffest / softest (NaN when a direction has no value).
    pub ratio: f64,
}

/// The matrix's summary: spreads of the main metrics, the direction ratios, the acceptance counts.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// Cases run.
    pub cases: usize,
    /// Cases that could not run.
    pub errors: usize,
    /// Main metrics over the cases.
    pub spreads: Vec<Spread>,
    /// Per place, orientation and hand.
    pub directions: Vec<PlaceDirections>,
    /// Per acceptance row: cases that meet it.
    pub acceptance_met: BTreeMap<String, usize>,
    /// Places (with orientation and hand) whose direction ratio is within [`DIRECTION_RATIO_MAX`].
    pub direction_ratio_met: usize,
    /// Cases meeting every row.
    pub all_rows_met: usize,
    /// Cases whose physical bound on the dynamic stiffness at this period (delay, effective mass, the drives'
    /// force capacity: `metrics::dynamic_stiffness_bound`) is itself below 1e5 N/m: there no controller at this
    /// rate reaches the row.
    pub dynamic_out_of_reach: usize,
    /// Over those cases: the period that would bring the bound to 1e5 N/m (s), min / median / max.
    pub out_of_reach_period_s: [f64; 3],
    /// Cases whose bound allows 1e5 N/m but that render less: the controller's shortfall, not physics.
    pub dynamic_short_of_reachable: usize,
    /// Over the cases the bound allows: measured dynamic stiffness / bound, min / median / max.
    pub dynamic_fraction_of_bound: [f64; 3],
}

fn min_median_max(v: Vec<f64>) -> [f64; 3] {
    let v: Vec<f64> = v.into_iter().filter(|x| x.is_finite()).collect();
    [
        v.iter().copied().fold(f64::INFINITY, f64::min),
        median_of(v.clone()),
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    ]
}

/// The metrics the summary spreads, and whether larger is better.
pub const SPREAD_KEYS: [(&str, bool); 13] = [
    ("stiffness_dynamic_n_per_m", true),
    ("stiffness_dynamic_bound_n_per_m", true),
    ("device_force_capacity_n", true),
    ("period_for_dynamic_1e5_s", true),
    ("stiffness_static_n_per_m", true),
    ("penetration_peak_m", false),
    ("penetration_ripple_m", false),
    ("penetration_reversals", false),
    ("device_force_tangential_max_n", false),
    ("slide_distance_m", false),
    ("contact_entries", false),
    ("torque_ripple_nm", false),
    ("device_work_steady_j", false),
];

fn median_of(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// The summary of a matrix run.
pub fn summarize(results: &[CaseResult]) -> Summary {
    let spreads = SPREAD_KEYS
        .iter()
        .map(|&(key, larger_is_better)| {
            let values: Vec<(f64, &CaseResult)> =
                results.iter().map(|r| (r.number(key), r)).filter(|(v, _)| v.is_finite()).collect();
            let worst = if larger_is_better {
                values.iter().min_by(|a, b| a.0.total_cmp(&b.0))
            } else {
                values.iter().max_by(|a, b| a.0.total_cmp(&b.0))
            };
            Spread {
                key,
                min: values.iter().map(|v| v.0).fold(f64::INFINITY, f64::min),
                median: median_of(values.iter().map(|v| v.0).collect()),
                max: values.iter().map(|v| v.0).fold(f64::NEG_INFINITY, f64::max),
                worst: worst.map_or_else(String::new, |w| w.1.case.name()),
                cases: values.len(),
            }
        })
        .collect();
    let mut groups: BTreeMap<(String, &'static str, &'static str), Vec<&CaseResult>> = BTreeMap::new();
    for r in results {
        groups.entry((place_name(r.case.place), r.case.tilt.name, r.case.hand.name)).or_default().push(r);
    }
    let directions: Vec<PlaceDirections> = groups
        .values()
        .map(|g| {
            let k = |r: &CaseResult| r.number("stiffness_dynamic_n_per_m");
            let named = |r: &&CaseResult| (k(r), axis_name(r.case.push));
            let softest = g.iter().min_by(|a, b| k(a).total_cmp(&k(b))).map(named).unwrap_or((f64::NAN, String::new()));
            let stiffest =
                g.iter().max_by(|a, b| k(a).total_cmp(&k(b))).map(named).unwrap_or((f64::NAN, String::new()));
            let any_missing = g.iter().any(|r| !k(r).is_finite());
            let ratio = if any_missing { f64::NAN } else { stiffest.0 / softest.0 };
            PlaceDirections {
                place: g[0].case.place,
                tilt: g[0].case.tilt.name,
                hand: g[0].case.hand.name,
                softest,
                stiffest,
                ratio,
            }
        })
        .collect();
    let acceptance_met = acceptance_rows()
        .into_iter()
        .map(|row| {
            let prefix = format!("{row}:");
            (
                row.to_string(),
                results.iter().filter(|r| r.error.is_none() && !r.unmet.iter().any(|u| u.starts_with(&prefix))).count(),
            )
        })
        .collect();
    let bound = |r: &&CaseResult| r.number("stiffness_dynamic_bound_n_per_m");
    let out_of_reach: Vec<&CaseResult> = results.iter().filter(|r| bound(r) < 1e5).collect();
    let reachable: Vec<&CaseResult> = results.iter().filter(|r| bound(r) >= 1e5).collect();
    Summary {
        cases: results.len(),
        errors: results.iter().filter(|r| r.error.is_some()).count(),
        spreads,
        direction_ratio_met: directions.iter().filter(|d| d.ratio <= DIRECTION_RATIO_MAX).count(),
        directions,
        acceptance_met,
        all_rows_met: results.iter().filter(|r| r.error.is_none() && r.unmet.is_empty()).count(),
        dynamic_out_of_reach: out_of_reach.len(),
        out_of_reach_period_s: min_median_max(
            out_of_reach.iter().map(|r| r.number("period_for_dynamic_1e5_s")).collect(),
        ),
        dynamic_short_of_reachable: reachable.iter().filter(|r| r.number("stiffness_dynamic_n_per_m") < 1e5).count(),
        dynamic_fraction_of_bound: min_median_max(
            reachable
                .iter()
                .map(|r| r.number("stiffness_dynamic_n_per_m") / r.number("stiffness_dynamic_bound_n_per_m"))
                .collect(),
        ),
    }
}

fn si(v: f64) -> String {
    if !v.is_finite() {
        return "—".into();
    }
    if v == 0.0 {
        return "0".into();
    }
    let e = v.abs().log10().floor() as i32;
    if (-2..=3).contains(&e) { format!("{v:.3}") } else { format!("{v:.2e}") }
}

/// A few lines for a terminal (`cargo xtask demo` prints them).
pub fn summary_lines(s: &Summary) -> Vec<String> {
    let spread = |key: &str| s.spreads.iter().find(|p| p.key == key);
    let mut lines = vec![format!(
        "workspace matrix: {} cases ({} did not run); every acceptance row met by {} cases",
        s.cases, s.errors, s.all_rows_met
    )];
    for (key, label) in [
        ("stiffness_dynamic_n_per_m", "dynamic stiffness (N/m)"),
        ("stiffness_static_n_per_m", "static stiffness (N/m)"),
        ("device_force_tangential_max_n", "sideways force (N)"),
        ("slide_distance_m", "slide (m)"),
        ("penetration_ripple_m", "ripple (m)"),
    ] {
        if let Some(p) = spread(key) {
            lines.push(format!(
                "  {label}: min {} / median {} / max {}; worst: {}",
                si(p.min),
                si(p.median),
                si(p.max),
                p.worst
            ));
        }
    }
    let worst_ratio = s.directions.iter().max_by(|a, b| a.ratio.total_cmp(&b.ratio));
    if let Some(w) = worst_ratio {
        lines.push(format!(
            "  direction ratio (stiffest/softest): within {DIRECTION_RATIO_MAX} at {} of {} places; worst {} at {} {} {} ({} {} / {} {})",
            s.direction_ratio_met,
            s.directions.len(),
            si(w.ratio),
            place_name(w.place),
            w.tilt,
            w.hand,
            w.stiffest.1,
            si(w.stiffest.0),
            w.softest.1,
            si(w.softest.0)
        ));
    }
    lines.push(format!(
        "  dynamic >= 1e5 N/m: out of physical reach at this period in {} cases (2-period delay, effective mass, the \
         drives' force capacity), which would need a period of {} .. {} s (median {}); short of a reachable bound in \
         {} cases (measured / bound: min {} / median {} / max {})",
        s.dynamic_out_of_reach,
        si(s.out_of_reach_period_s[0]),
        si(s.out_of_reach_period_s[2]),
        si(s.out_of_reach_period_s[1]),
        s.dynamic_short_of_reachable,
        si(s.dynamic_fraction_of_bound[0]),
        si(s.dynamic_fraction_of_bound[1]),
        si(s.dynamic_fraction_of_bound[2])
    ));
    let rows: Vec<String> = s.acceptance_met.iter().map(|(k, n)| format!("{k} {n}/{}", s.cases)).collect();
    lines.push(format!("  acceptance rows met: {}", rows.join(", ")));
    lines
}

/// `matrix.md`: the summary tables, the places, every case that misses a row.
pub fn table(results: &[CaseResult], s: &Summary) -> String {
    let mut t = String::from("# Workspace matrix\n\n");
    for line in summary_lines(s) {
        let _ = writeln!(t, "{}  ", line.trim_start());
    }
    t.push_str("\n| metric | min | median | max | worst case |\n|---|---|---|---|---|\n");
    for p in &s.spreads {
        let _ = writeln!(t, "| {} | {} | {} | {} | {} |", p.key, si(p.min), si(p.median), si(p.max), p.worst);
    }
    t.push_str(
        "\n## Directions at each place\n\n| place | orientation | hand | softest (N/m) | stiffest (N/m) | ratio |\n|---|---|---|---|---|---|\n",
    );
    for d in &s.directions {
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} {} | {} {} | {} |",
            place_name(d.place),
            d.tilt,
            d.hand,
            d.softest.1,
            si(d.softest.0),
            d.stiffest.1,
            si(d.stiffest.0),
            si(d.ratio)
        );
    }
    t.push_str("\n## Cases\n\n| case | dynamic (N/m) | bound (N/m) | capacity (N) | static (N/m) | ripple (µm) | sideways (N) | slide (mm) | entries | unmet |\n|---|---|---|---|---|---|---|---|---|---|\n");
    for r in results {
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.case.name(),
            si(r.number("stiffness_dynamic_n_per_m")),
            si(r.number("stiffness_dynamic_bound_n_per_m")),
            si(r.number("device_force_capacity_n")),
            si(r.number("stiffness_static_n_per_m")),
            si(r.number("penetration_ripple_m") * 1e6),
            si(r.number("device_force_tangential_max_n")),
            si(r.number("slide_distance_m") * 1e3),
            si(r.number("contact_entries")),
            r.error.clone().unwrap_or_else(|| r
                .unmet
                .iter()
                .map(|u| u.split(':').next().unwrap_or(""))
                .collect::<Vec<_>>()
                .join(", "))
        );
    }
    t
}

/// Heat maps (SVG): per place the worst over orientations and hands of the softest direction's dynamic
/// stiffness (top row) and of the stiffest-to-softest ratio (bottom row), one 3 × 3 panel per z layer (x to the
/// right, y up). Green meets the bound (10⁵ N/m, 1.5), red misses it.
pub fn heatmap(s: &Summary) -> String {
    let cell = 64.0;
    let gap = 40.0;
    let (left, top) = (20.0, 60.0);
    let panel = 3.0 * cell;
    let width = left * 2.0 + 3.0 * panel + 2.0 * gap;
    let height = top + 2.0 * (panel + gap + 20.0);
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n<text x=\"{left}\" y=\"24\" font-size=\"15\">Workspace matrix: worst over orientations and hands (x →, y ↑; green meets the bound)</text>\n"
    );
    let worst = |place: [i8; 3], stiffness: bool| {
        let values =
            s.directions.iter().filter(|d| d.place == place).map(|d| if stiffness { d.softest.0 } else { d.ratio });
        if stiffness {
            values.fold(f64::INFINITY, |a, v| if v.is_nan() { f64::NAN } else { a.min(v) })
        } else {
            values.fold(f64::NEG_INFINITY, |a, v| if v.is_nan() { f64::NAN } else { a.max(v) })
        }
    };
    for (row, (title, stiffness)) in [
        ("softest direction's dynamic stiffness (N/m), bound ≥ 1e5", true),
        ("stiffest / softest direction, bound ≤ 1.5", false),
    ]
    .into_iter()
    .enumerate()
    {
        let y0 = top + row as f64 * (panel + gap + 20.0);
        let _ = writeln!(svg, "<text x=\"{left}\" y=\"{}\" font-size=\"13\">{title}</text>", y0 - 8.0);
        for (layer, z) in [-1i8, 0, 1].into_iter().enumerate() {
            let x0 = left + layer as f64 * (panel + gap);
            let _ = writeln!(svg, "<text x=\"{}\" y=\"{}\">z {}</text>", x0, y0 + panel + 16.0, ["−", "0", "+"][layer]);
            for (i, x) in [-1i8, 0, 1].into_iter().enumerate() {
                for (j, y) in [1i8, 0, -1].into_iter().enumerate() {
                    let v = worst([x, y, z], stiffness);
                    let good = if stiffness { v >= 1e5 } else { v <= DIRECTION_RATIO_MAX };
                    // Shade by how far from the bound: log ratio, clipped at a factor of 4.
                    let how_far = if stiffness { (1e5 / v).log10() } else { (v / DIRECTION_RATIO_MAX).log10() };
                    let t = (how_far.abs() / 4f64.log10()).min(1.0);
                    let fill = if !v.is_finite() {
                        "#bbbbbb".to_string()
                    } else if good {
                        format!("rgb({},{},{})", (200.0 - 150.0 * t) as u8, 230, (200.0 - 150.0 * t) as u8)
                    } else {
                        format!("rgb({},{},{})", 240, (200.0 - 160.0 * t) as u8, (200.0 - 160.0 * t) as u8)
                    };
                    let (cx, cy) = (x0 + i as f64 * cell, y0 + j as f64 * cell);
                    let _ = writeln!(
                        svg,
                        "<rect x=\"{cx}\" y=\"{cy}\" width=\"{cell}\" height=\"{cell}\" fill=\"{fill}\" stroke=\"white\"/><text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>",
                        cx + cell / 2.0,
                        cy + cell / 2.0 + 4.0,
                        si(v)
                    );
                }
            }
        }
    }
    svg.push_str("</svg>\n");
    svg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_has_27_places_and_108_directions() {
        let settings = MatrixSettings { tilts: vec![TILTS[0]], hands: vec![HANDS[0]], ..MatrixSettings::default() };
        assert_eq!(settings.places.len(), 27);
        let all = cases(&settings);
        assert_eq!(all.len(), 6 + 6 * 5 + 12 * 4 + 8 * 3);
        // A corner takes only the three pushes that start inside.
        let corner: Vec<String> = all.iter().filter(|c| c.place == [1, 1, -1]).map(|c| axis_name(c.push)).collect();
        assert_eq!(corner, ["+x", "+y", "-z"]);
        assert_eq!(cases(&MatrixSettings::default()).len(), 108 * 3 * 2);
    }

    #[test]
    fn a_case_is_a_valid_scenario_with_the_wall_through_the_place() {
        let case = Case { place: [1, 0, -1], push: [0, 0, -1], tilt: TILTS[2], hand: HANDS[1] };
        let text = case.scenario_toml([0.1, 0.0, 0.0], [0.1, 0.0, 0.0], [0.025; 3]);
        let s = Scenario::parse(&text, std::path::Path::new("case.toml")).expect("valid");
        assert_eq!(s.name, "place(+,0,-) push -z pitch-0.2 firm");
        assert!(
            (s.wall[0].point_offset_m[0] - 0.02).abs() < 1e-15 && (s.wall[0].point_offset_m[2] + 0.02).abs() < 1e-15
        );
        assert_eq!(s.wall[0].normal, [0.0, 0.0, 1.0]);
        assert!((s.start_offset_m[2] + 0.01).abs() < 1e-15, "10 mm above the wall: {:?}", s.start_offset_m);
        assert_eq!(s.start_rpy_rad, [0.0, -0.2, 0.0]);
        assert_eq!(s.acceptance.len(), acceptance_rows().len());
    }

    /// A result with the given dynamic stiffness and a miss of `unmet` rows.
    fn result(place: [i8; 3], push: [i8; 3], dynamic: f64, unmet: &[&str]) -> CaseResult {
        let mut metrics = Metrics::new();
        metrics.insert("stiffness_dynamic_n_per_m".into(), Value::Number(dynamic));
        CaseResult {
            case: Case { place, push, tilt: TILTS[0], hand: HANDS[0] },
            metrics,
            unmet: unmet.iter().map(|k| format!("{k}: expected …, got …")).collect(),
            first_fault: None,
            error: None,
        }
    }

    #[test]
    fn the_summary_finds_the_soft_direction_and_counts_the_rows() {
        // At the centre +x is 3× softer than the others (the defect); at the +x face every direction is equal.
        let mut results = vec![
            result([0, 0, 0], [1, 0, 0], 3e4, &["stiffness_dynamic_n_per_m"]),
            result([0, 0, 0], [-1, 0, 0], 9e4, &["stiffness_dynamic_n_per_m"]),
            result([0, 0, 0], [0, 1, 0], 1.1e5, &[]),
            result([1, 0, 0], [1, 0, 0], 1.2e5, &[]),
            result([1, 0, 0], [0, 1, 0], 1.2e5, &["oscillation"]),
        ];
        let s = summarize(&results);
        assert_eq!(s.cases, 5);
        let centre = s.directions.iter().find(|d| d.place == [0, 0, 0]).expect("centre");
        assert_eq!((centre.softest.1.as_str(), centre.stiffest.1.as_str()), ("+x", "+y"));
        assert!((centre.ratio - 1.1e5 / 3e4).abs() < 1e-12);
        let face = s.directions.iter().find(|d| d.place == [1, 0, 0]).expect("face");
        assert_eq!(face.ratio, 1.0);
        assert_eq!(s.direction_ratio_met, 1);
        assert_eq!(s.acceptance_met["stiffness_dynamic_n_per_m"], 3);
        assert_eq!(s.acceptance_met["oscillation"], 4);
        assert_eq!(s.all_rows_met, 2);
        let spread = &s.spreads[0];
        assert_eq!((spread.min, spread.max, spread.median), (3e4, 1.2e5, 1.1e5));
        assert_eq!(spread.worst, "place(0,0,0) push +x level light");
        // The heat map marks the centre's layer red and shows its softest value.
        let svg = heatmap(&s);
        assert!(svg.contains(">3.00e4<") && svg.contains("rgb(240,"), "{svg}");
        // A direction without a value makes the place's ratio unknown, never a pass.
        results.push(result([1, 0, 0], [0, -1, 0], f64::NAN, &[]));
        let s = summarize(&results);
        assert!(s.directions.iter().find(|d| d.place == [1, 0, 0]).expect("face").ratio.is_nan());
        assert_eq!(s.direction_ratio_met, 0);
        let lines = summary_lines(&s);
        assert!(lines[0].starts_with("workspace matrix: 6 cases"), "{lines:?}");
    }
}
