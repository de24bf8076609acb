//! `tau kin`: forward and inverse kinematics at the command line, and the workspace scan with its plot (its
//! grid bounded by [`SCAN_POINTS_MAX`]). A bad input is named by its option, element and value.
//!
//! Not here: the kinematics itself (`tau-kinematics`); this file parses arguments and formats results.

use std::path::PathBuf;

use anyhow::Context;
use clap::Subcommand;
use nalgebra::Vector3;
use serde_json::json;
use tau_config::num;
use tau_kinematics::{Joints, Kinematics, Pose};
use tau_plot::HeatMap;

use crate::{ConfigArg, Failure, print_json};

/// `tau kin …`
#[derive(Subcommand)]
pub enum KinCommand {
    /// Forward kinematics: six joint angles → TCP pose (cold start at the operating point).
    Fk {
        /// Joint angles q1..q6 in degrees, comma-separated (thesis order: 1, 3, 5 column; 2, 4, 6 arm).
        #[arg(long, value_delimiter = ',', num_args = 1, allow_hyphen_values = true, required = true)]
        joints_deg: Vec<f64>,
        #[command(flatten)]
        config: ConfigArg,
    },
    /// Inverse kinematics: TCP pose → six joint angles. Refuses a position outside the workspace band (the
    /// `[workspace]` box plus `safety.workspace_margin_m`, where the loop faults) and angles beyond
    /// `safety.joint_rad_min`/`joint_rad_max`, unless `--allow-outside`.
    Ik {
        /// TCP position x,y,z in metres (world frame).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true, required = true)]
        position_m: Vec<f64>,
        /// Roll, pitch, yaw in radians (R = Rz(yaw) Ry(pitch) Rx(roll)).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true, default_value = "0,0,0")]
        rpy_rad: Vec<f64>,
        /// Solve poses outside the workspace band or beyond the joint limits too (for exploration); the output
        /// lists what is outside under `outside`.
        #[arg(long)]
        allow_outside: bool,
        #[command(flatten)]
        config: ConfigArg,
    },
    /// Scans the workspace cube and a band around it: reachability and condition number, plotted on slices.
    Workspace {
        /// Grid step (mm); the scan's grid (cube and band) may have at most 1 000 000 points (SCAN_POINTS_MAX).
        #[arg(long, default_value_t = 5.0)]
        step_mm: f64,
        /// Width of the band scanned around the cube (mm).
        #[arg(long, default_value_t = 10.0)]
        band_mm: f64,
        /// Platform orientation of the scan: roll, pitch, yaw (rad).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true, default_value = "0,0,0")]
        rpy_rad: Vec<f64>,
        /// Output SVG file.
        #[arg(long, value_name = "FILE.svg")]
        out: PathBuf,
        #[command(flatten)]
        config: ConfigArg,
    },
}

/// Most points of the workspace scan's grid (cube and band): 100³, an IK and an FK solve each (the default
/// 5 mm step over the shipped cube and band is 15³; 0.8 mm, the finest it allows there, takes minutes in a debug
/// build). Beyond it a scan would run for hours or, at a step of 1e-300 mm, never end.
pub const SCAN_POINTS_MAX: f64 = 1e6;

/// `v` as `--{name}`'s `count` finite values (`what`: "angles (deg)"); `Err` names the count, or the first
/// element (1-based) that is not finite and its value.
fn finite<'a>(name: &str, v: &'a [f64], count: usize, what: &str) -> Result<&'a [f64], Failure> {
    let words = ["zero", "one", "two", "three", "four", "five", "six"];
    let n = words.get(count).copied().unwrap_or("several");
    if v.len() != count {
        return Err(Failure::Input(format!(
            "--{name} takes {n} finite comma-separated {what}, got {} value{}",
            v.len(),
            if v.len() == 1 { "" } else { "s" }
        )));
    }
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(Failure::Input(format!(
            "--{name}: element {} of {count} is {}; give {n} finite comma-separated {what}",
            i + 1,
            v[i]
        ))),
        None => Ok(v),
    }
}

fn three(name: &str, v: &[f64]) -> Result<Vector3<f64>, Failure> {
    finite(name, v, 3, "numbers").map(Vector3::from_column_slice)
}

/// Grid intervals along x, y, z for a box of half extents `half` (m) at `step_m`, as reals (never cast before
/// they are known to be small).
fn grid_intervals(half: &Vector3<f64>, step_m: f64) -> [f64; 3] {
    [0, 1, 2].map(|i| (2.0 * half[i] / step_m).round().max(1.0))
}

/// Refuses a scan whose grid would exceed [`SCAN_POINTS_MAX`], naming the smallest step that fits.
fn check_grid(half: &Vector3<f64>, step_mm: f64, band_mm: f64) -> Result<(), Failure> {
    let points = |step_m: f64| grid_intervals(half, step_m).iter().map(|n| n + 1.0).product::<f64>();
    if points(step_mm * 1e-3) <= SCAN_POINTS_MAX {
        return Ok(());
    }
    // The smallest step (in 0.1 mm) that fits, from the cube root of volume per point upwards (a few steps: the
    // estimate leaves out the grid's last point on each axis).
    let volume = 8.0 * half.x * half.y * half.z;
    let mut fit_mm = ((volume / SCAN_POINTS_MAX).cbrt() * 1e4).ceil() / 10.0;
    for _ in 0..1000 {
        if !fit_mm.is_finite() || points(fit_mm * 1e-3) <= SCAN_POINTS_MAX {
            break;
        }
        fit_mm = (fit_mm * 1.01 * 10.0).ceil() / 10.0;
    }
    let fix = if fit_mm.is_finite() && fit_mm < 1e6 {
        format!("give --step-mm {fit_mm:.1} or more, or a smaller --band-mm")
    } else {
        "give a smaller --band-mm".to_string()
    };
    Err(Failure::Input(format!(
        "--step-mm {} gives a grid of {} points over the {} × {} × {} mm box (cube and --band-mm {}); at most \
         {SCAN_POINTS_MAX:.0} (SCAN_POINTS_MAX): {fix}",
        readable(step_mm),
        readable(points(step_mm * 1e-3)),
        readable(2e3 * half.x),
        readable(2e3 * half.y),
        readable(2e3 * half.z),
        readable(band_mm),
    )))
}

/// A number as a user reads it: plain between 0.001 and 10⁶, else in exponent form (never 300 digits).
fn readable(x: f64) -> String {
    if x == 0.0 || !x.is_finite() || (1e-3..1e6).contains(&x.abs()) {
        format!("{}", (x * 1e3).round() / 1e3)
    } else {
        format!("{x:.3e}")
    }
}

/// Runs one `tau kin` subcommand.
pub fn run(cmd: KinCommand) -> Result<(), Failure> {
    match cmd {
        KinCommand::Fk { joints_deg, config } => {
            finite("joints-deg", &joints_deg, 6, "angles (deg)")?;
            let kin = config.load()?.kinematics;
            let q = Joints::from_iterator(joints_deg.iter().map(|d| d.to_radians()));
            let fk = kin.forward(&q, &kin.geometry().home).map_err(|e| Failure::Input(e.to_string()))?;
            let p = fk.tcp.position_m;
            let rpy = fk.tcp.rpy_rad();
            print_json(&json!({
                "position_m": [p.x, p.y, p.z],
                "rpy_rad": [rpy.x, rpy.y, rpy.z],
                "iterations": fk.iterations,
                "residual": fk.residual_m,
                "condition": fk.condition(kin.geometry().solver.characteristic_length_m),
                "position_mm": [p.x * 1e3, p.y * 1e3, p.z * 1e3],
                "rpy_deg": [rpy.x.to_degrees(), rpy.y.to_degrees(), rpy.z.to_degrees()],
                "parallel_ratio": fk.parallel_ratio,
                "serial_ratio": fk.serial_ratio,
                "near_singular": fk.near_singular,
            }))
        }
        KinCommand::Ik { position_m, rpy_rad, allow_outside, config } => {
            let pose = Pose::from_rpy(three("position-m", &position_m)?, three("rpy-rad", &rpy_rad)?);
            let cfg = config.load()?;
            let (kin, safety) = (&cfg.kinematics, &cfg.daemon.safety);
            let refuse = |reasons: Vec<String>| {
                Failure::Input(format!(
                    "{}; the loop faults there. Give a pose inside, or --allow-outside to solve it anyway",
                    reasons.join("; ")
                ))
            };
            let mut outside = outside_band(&kin.geometry().workspace, safety.workspace_margin_m, &pose.position_m);
            if !(outside.is_empty() || allow_outside) {
                return Err(refuse(outside));
            }
            let q = kin.inverse(&pose, &kin.home_joints()).map_err(|e| Failure::Input(e.to_string()))?;
            let beyond = beyond_limits(&q, &safety.joint_rad_min, &safety.joint_rad_max);
            if !(beyond.is_empty() || allow_outside) {
                return Err(refuse(beyond));
            }
            outside.extend(beyond);
            print_json(&json!({
                "joints_rad": q.as_slice(),
                "joints_deg": q.map(f64::to_degrees).as_slice(),
                "outside": outside,
            }))
        }
        KinCommand::Workspace { step_mm, band_mm, rpy_rad, out, config } => {
            if !(step_mm > 0.0 && step_mm.is_finite() && band_mm >= 0.0 && band_mm.is_finite()) {
                return Err(Failure::Input("--step-mm must be positive and --band-mm non-negative".into()));
            }
            let rpy = three("rpy-rad", &rpy_rad)?;
            let kin = config.load()?.kinematics;
            check_grid(&(kin.geometry().workspace.half_extent_m + Vector3::repeat(band_mm * 1e-3)), step_mm, band_mm)?;
            let report = scan(&kin, step_mm * 1e-3, band_mm * 1e-3, rpy);
            std::fs::write(&out, &report.svg).with_context(|| format!("cannot write {}", out.display()))?;
            print_json(&report.summary(&out))
        }
    }
}

/// A length in m as mm to the µm, as messages print it.
fn mm(x_m: f64) -> String {
    num((x_m * 1e6).round() / 1e3)
}

/// Why `p_m` lies outside the workspace band (the box widened by `margin_m` on every side, where the loop's
/// workspace detector faults): one reason per axis, naming the axis, the value and the band (mm, as `tau kin`
/// prints positions).
fn outside_band(ws: &tau_kinematics::Workspace, margin_m: f64, p_m: &Vector3<f64>) -> Vec<String> {
    (0..3)
        .filter(|&i| (p_m[i] - ws.center_m[i]).abs() > ws.half_extent_m[i] + margin_m)
        .map(|i| {
            let half = ws.half_extent_m[i] + margin_m;
            format!(
                "--position-m: {} = {} mm is outside the workspace band {} ..= {} mm ([workspace] centre ± \
                 half_extent_m, widened by safety.workspace_margin_m {} mm)",
                ["x", "y", "z"][i],
                mm(p_m[i]),
                mm(ws.center_m[i] - half),
                mm(ws.center_m[i] + half),
                mm(margin_m)
            )
        })
        .collect()
}

/// Why the angles `q` lie beyond the joint limits: one reason per joint, naming the joint (1-based, thesis
/// order), the angle and the limit it passes.
fn beyond_limits(q: &Joints, min: &[f64; 6], max: &[f64; 6]) -> Vec<String> {
    (0..6)
        .filter_map(|j| {
            let (bound, limit) = if q[j] < min[j] {
                ("joint_rad_min", min[j])
            } else if q[j] > max[j] {
                ("joint_rad_max", max[j])
            } else {
                return None;
            };
            Some(format!(
                "joint {} (q{}) = {} rad is beyond its limit safety.{bound}[{}] = {} rad",
                j + 1,
                j + 1,
                num((q[j] * 1e6).round() / 1e6),
                j + 1,
                num(limit)
            ))
        })
        .collect()
}

/// Condition number at a pose, or `None` if unreachable or refused by FK.
fn condition_at(kin: &Kinematics, pose: &Pose) -> Option<f64> {
    let q = kin.inverse(pose, &kin.home_joints()).ok()?;
    let fk = kin.forward(&q, &kin.geometry().home).ok()?;
    ((fk.tcp.position_m - pose.position_m).amax() < 1e-9)
        .then(|| fk.condition(kin.geometry().solver.characteristic_length_m))
}

struct ScanReport {
    svg: String,
    cube_points: usize,
    cube_unreachable: usize,
    band_points: usize,
    band_unreachable: usize,
    worst: (f64, Vector3<f64>),
    best: f64,
}

impl ScanReport {
    fn summary(&self, out: &std::path::Path) -> serde_json::Value {
        let w = self.worst.1;
        json!({
            "worst_condition_in_cube": self.worst.0,
            "worst_condition_position_m": [w.x, w.y, w.z],
            "best_condition_in_cube": self.best,
            "cube_points": self.cube_points,
            "cube_unreachable": self.cube_unreachable,
            "band_points": self.band_points,
            "band_unreachable": self.band_unreachable,
            "plot": out.display().to_string(),
        })
    }
}

fn scan(kin: &Kinematics, step_m: f64, band_m: f64, rpy: Vector3<f64>) -> ScanReport {
    let ws = &kin.geometry().workspace;
    let half = ws.half_extent_m + Vector3::repeat(band_m);
    // At most SCAN_POINTS_MAX points (`check_grid`): the casts are exact.
    let [nx, ny, nz] = grid_intervals(&half, step_m).map(|n| n as usize);
    let at = |i: usize, k: usize, count: usize| ws.center_m[k] - half[k] + 2.0 * half[k] * i as f64 / count as f64;
    let mut report = ScanReport {
        svg: String::new(),
        cube_points: 0,
        cube_unreachable: 0,
        band_points: 0,
        band_unreachable: 0,
        worst: (0.0, ws.center_m),
        best: f64::INFINITY,
    };
    for iz in 0..=nz {
        for iy in 0..=ny {
            for ix in 0..=nx {
                let p = Vector3::new(at(ix, 0, nx), at(iy, 1, ny), at(iz, 2, nz));
                let inside = ws.contains(&p, 1e-12);
                let kappa = condition_at(kin, &Pose::from_rpy(p, rpy));
                if inside {
                    report.cube_points += 1;
                    match kappa {
                        Some(k) => {
                            if k > report.worst.0 {
                                report.worst = (k, p);
                            }
                            report.best = report.best.min(k);
                        }
                        None => {
                            report.cube_unreachable += 1;
                            report.worst = (f64::INFINITY, p);
                        }
                    }
                } else {
                    report.band_points += 1;
                    report.band_unreachable += usize::from(kappa.is_none());
                }
            }
        }
    }
    // Slices at the cube's bottom, centre and top and at the band's edges.
    let cz = ws.center_m.z;
    let hz = ws.half_extent_m.z;
    let mut levels = vec![-hz - band_m, -hz, 0.0, hz, hz + band_m];
    levels.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    let maps: Vec<HeatMap> = levels
        .iter()
        .map(|dz| {
            let values = (0..=ny)
                .map(|iy| {
                    (0..=nx)
                        .map(|ix| {
                            condition_at(kin, &Pose::from_rpy(Vector3::new(at(ix, 0, nx), at(iy, 1, ny), cz + dz), rpy))
                        })
                        .collect()
                })
                .collect();
            let c = ws.center_m * 1e3;
            let (hx, hy) = (ws.half_extent_m.x * 1e3, ws.half_extent_m.y * 1e3);
            HeatMap {
                title: format!("z = {:+.1} mm from the centre", dz * 1e3),
                x_range: ((ws.center_m.x - half.x) * 1e3, (ws.center_m.x + half.x) * 1e3),
                y_range: ((ws.center_m.y - half.y) * 1e3, (ws.center_m.y + half.y) * 1e3),
                values,
                outline: (dz.abs() <= hz + 1e-12).then_some((c.x - hx, c.y - hy, c.x + hx, c.y + hy)),
            }
        })
        .collect();
    let title = format!(
        "TAU workspace: condition number of the normalised Jacobian (L_c = {} mm), orientation rpy = ({:.3}, {:.3}, {:.3}) rad; dashed: the cube",
        kin.geometry().solver.characteristic_length_m * 1e3,
        rpy.x,
        rpy.y,
        rpy.z
    );
    let shown = maps.iter().flat_map(|m| m.values.iter().flatten().flatten().copied()).filter(|k| k.is_finite());
    let (lo, hi) = shown.fold((f64::INFINITY, 0.0_f64), |(lo, hi), k| (lo.min(k), hi.max(k)));
    let scale = if lo.is_finite() { ((lo * 10.0).floor() / 10.0, (hi * 10.0).ceil() / 10.0) } else { (1.0, 10.0) };
    report.svg = tau_plot::heat_maps(&title, &maps, ("x (mm)", "y (mm)"), scale, "condition");
    report
}
