//! The gain file written by `tau design` and read by the co-simulator and the daemon: the LQR-with-integral-action
//! gains and everything needed to audit them, tied to the configuration they were designed for by `model_hash`.
//!
//! Not here: the design itself (`tau-control`, driven by `tau design`).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::{Config, ConfigError};

/// Version of the gain-file format.
pub const GAIN_FILE_VERSION: u32 = 2;

/// The largest magnitude of an entry of the runtime matrices (`L`, `l_i`, `l_u`, `observer_*`). Above it a gain
/// turns one encoder count (2π/81 920 ≈ 7.7e-5 rad) into 7.7e4 N·m, thousands of times
/// [`crate::TORQUE_NM_PHYSICAL_MAX`]: no design for this device comes near (the shipped `config/gains.json`'s
/// largest entry is 1.3e4, in `l_i`), and entries towards the float range (1e308) overflow the law's products
/// to infinity. A bound on sense, not on stability: the closed loop's spectral radius is recomputed from the model
/// when the gains are loaded (`tau_setup::Setup::new`).
pub const GAIN_ENTRY_MAX: f64 = 1e9;

/// The operating point the gains were designed at.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperatingPoint {
    /// TCP position (m).
    pub tcp_position_m: [f64; 3],
    /// Roll, pitch, yaw (rad).
    pub rpy_rad: [f64; 3],
    /// Joint angles (rad), thesis order.
    pub joints_rad: [f64; 6],
}

/// The gain file (`config/gains.json`). Matrices are arrays of rows. State order x̃ = [q̇₁…q̇₆, q₁…q₆], the
/// integral state i = ∫(r − q) dt; the law is `u = u_eq − L x̃ − l_i i` on deviations from the reference.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainFile {
    /// Format version ([`GAIN_FILE_VERSION`]).
    pub version: u32,
    /// Hash of the configuration the gains belong to ([`model_hash`]).
    pub model_hash: String,
    /// State feedback gain (6 × 12), N·m per (rad/s, rad).
    #[serde(rename = "L")]
    pub l: Vec<Vec<f64>>,
    /// Integral gain (6 × 6), N·m per (rad·s).
    pub l_i: Vec<Vec<f64>>,
    /// Gain on the previous command's deviation from u_eq (6 × 6, dimensionless); zero without transport delay.
    pub l_u: Vec<Vec<f64>>,
    /// Control periods of transport delay the design assumed (0 or 1).
    pub transport_delay_periods: u32,
    /// Joint-state observer: ZOH of the gravity-compensated joint model with a constant torque disturbance,
    /// Φ (18 × 18) over [q̇, q, d].
    pub observer_phi: Vec<Vec<f64>>,
    /// Observer Γ (18 × 6), per N·m of torque deviation.
    pub observer_gamma: Vec<Vec<f64>>,
    /// Observer Kalman gain K (18 × 6), current-estimator form.
    pub observer_k: Vec<Vec<f64>>,
    /// Equilibrium (gravity-holding) torques at the operating point (N·m).
    pub u_eq_nm: [f64; 6],
    /// Control period (s).
    pub period_s: f64,
    /// LQR state weight over [q̇, q, u_prev (with delay only), i] (18 × 18, or 24 × 24 with delay).
    #[serde(rename = "Q")]
    pub q: Vec<Vec<f64>>,
    /// LQR input weight (6 × 6).
    #[serde(rename = "R")]
    pub r: Vec<Vec<f64>>,
    /// Discrete plant Φ (12 × 12).
    #[serde(rename = "Phi")]
    pub phi: Vec<Vec<f64>>,
    /// Discrete plant Γ (12 × 6).
    #[serde(rename = "Gamma")]
    pub gamma: Vec<Vec<f64>>,
    /// Riccati solution of the augmented problem (as Q).
    #[serde(rename = "P")]
    pub p: Vec<Vec<f64>>,
    /// Largest closed-loop eigenvalue modulus of the augmented linear system.
    pub spectral_radius: f64,
    /// Closed-loop eigenvalues as [re, im].
    pub closed_loop_eigenvalues: Vec<[f64; 2]>,
    /// Relative residual of the Riccati equation.
    pub riccati_residual_rel: f64,
    /// The operating point.
    pub operating_point: OperatingPoint,
    /// The gain schedule (with `control.schedule_points_per_axis ≥ 2`): designs at a grid of TCP positions
    /// over the workspace box, the one above (at the operating point) among them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<GainSchedule>,
}

/// A gain schedule: the same design chain (weights, delay, observer noise) run at every node of a grid of TCP
/// positions at the operating point's orientation. Node `(i, j, k)` is `nodes[i + nx (j + ny k)]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainSchedule {
    /// Grid positions along the world x axis (m), strictly increasing.
    pub x_m: Vec<f64>,
    /// Along y (m).
    pub y_m: Vec<f64>,
    /// Along z (m).
    pub z_m: Vec<f64>,
    /// The designs, x fastest, then y, then z.
    pub nodes: Vec<ScheduleNode>,
}

/// One design of a [`GainSchedule`]: the runtime matrices (shapes as [`GainFile`]'s) and where they were made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleNode {
    /// Where the model was linearized.
    pub operating_point: OperatingPoint,
    /// State feedback gain (6 × 12).
    #[serde(rename = "L")]
    pub l: Vec<Vec<f64>>,
    /// Integral gain (6 × 6).
    pub l_i: Vec<Vec<f64>>,
    /// Previous-command gain (6 × 6).
    pub l_u: Vec<Vec<f64>>,
    /// Observer Φ (18 × 18).
    pub observer_phi: Vec<Vec<f64>>,
    /// Observer Γ (18 × 6).
    pub observer_gamma: Vec<Vec<f64>>,
    /// Observer K (18 × 6).
    pub observer_k: Vec<Vec<f64>>,
    /// The design's closed-loop spectral radius at this node.
    pub spectral_radius: f64,
}

/// The `n` grid positions of a schedule axis: from `centre − half` to `centre + half` in equal steps (the
/// workspace box's faces and the planes between them).
pub fn schedule_axis(centre_m: f64, half_extent_m: f64, n: usize) -> Vec<f64> {
    let steps = n.saturating_sub(1).max(1) as f64;
    (0..n).map(|i| centre_m - half_extent_m + 2.0 * half_extent_m * i as f64 / steps).collect()
}

/// FNV-1a (64 bit): small, stable, dependency-free.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3))
}

/// Hash of everything the gains depend on: geometry and solver settings, mass properties, control period and
/// weights. Any change there makes a gain file stale.
pub fn model_hash(config: &Config) -> String {
    let c = &config.control;
    let text = format!(
        "v{GAIN_FILE_VERSION}|{:?}|{:?}|{:?}|{:?}|{:?}|{:?}|{:?}|{}|{:?}|{:?}|{:?}",
        config.kinematics.geometry(),
        config.dynamics,
        c.period_s,
        c.q_velocity,
        c.q_angle,
        c.q_integral,
        c.r_torque,
        c.transport_delay_periods,
        c.observer_process_noise_rad_per_s2,
        c.observer_measurement_noise_rad,
        c.r_torque_rate
    );
    // Appended only when scheduled, so that a one-point configuration keeps the hash its gain files carry.
    let text = match c.schedule_points_per_axis {
        0 => text,
        n => format!("{text}|schedule{n}"),
    };
    format!("fnv1a64:{:016x}", fnv1a(text.as_bytes()))
}

/// Line and column (1-based) of the JSON key `"key":` in `text`, to position an error; `None` if absent.
fn key_position(text: &str, key: &str) -> Option<(usize, usize)> {
    if key.is_empty() {
        return None;
    }
    let quoted = format!("\"{key}\"");
    let at = text
        .match_indices(&quoted)
        .map(|(i, _)| i)
        .find(|&i| text[i + quoted.len()..].trim_start().starts_with(':'))?;
    let line = text[..at].matches('\n').count() + 1;
    let column = at - text[..at].rfind('\n').map_or(0, |n| n + 1) + 1;
    Some((line, column))
}

impl GainFile {
    /// Reads a gain file and checks it belongs to `config` (hash, version, shapes, finite numbers).
    pub fn load(path: &Path, config: &Config) -> Result<GainFile, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.to_path_buf(),
            position: None,
            key: String::new(),
            message: format!("cannot read the gain file: {e}; write it with `tau design --out {}`", path.display()),
        })?;
        let err = |key: &str, message: String| ConfigError {
            file: path.to_path_buf(),
            position: key_position(&text, key),
            key: key.to_string(),
            message,
        };
        // The version first, so that an old file is told to be regenerated rather than what it lacks.
        #[derive(Deserialize)]
        struct Version {
            version: u32,
        }
        if let Ok(Version { version }) = serde_json::from_str::<Version>(&text)
            && version != GAIN_FILE_VERSION
        {
            return Err(err(
                "version",
                format!(
                    "is {version}, this program reads version {GAIN_FILE_VERSION}; regenerate the file with \
                     `tau design --out {}`",
                    path.display()
                ),
            ));
        }
        let g: GainFile = serde_json::from_str(&text).map_err(|e| ConfigError {
            file: path.to_path_buf(),
            position: Some((e.line(), e.column())),
            key: String::new(),
            message: format!("not a valid gain file: {e}"),
        })?;
        if g.version != GAIN_FILE_VERSION {
            return Err(err("version", format!("is {}, this program reads version {GAIN_FILE_VERSION}", g.version)));
        }
        // A schedule missing or unexpected: said as such, before the hash (which differs then too).
        let points = config.control.schedule_points_per_axis as usize;
        if (points > 0) != g.schedule.is_some() {
            return Err(err(
                if g.schedule.is_some() { "schedule" } else { "model_hash" },
                format!(
                    "the configuration's control.schedule_points_per_axis is {points} but the file has {} gain \
                     schedule; run `tau design --config {} --out {}`",
                    if g.schedule.is_some() { "a" } else { "no" },
                    config.source.display(),
                    path.display()
                ),
            ));
        }
        let expected = model_hash(config);
        if g.model_hash != expected {
            return Err(err(
                "model_hash",
                format!(
                    "is {} but the configuration {} hashes to {expected}: the gains were designed for another \
                     geometry, mass model or weights; run `tau design --config {} --out {}`",
                    g.model_hash,
                    config.source.display(),
                    config.source.display(),
                    path.display()
                ),
            ));
        }
        let shape = |key: &str, m: &Vec<Vec<f64>>, rows: usize, cols: usize| {
            if m.len() == rows && m.iter().all(|r| r.len() == cols && r.iter().all(|x| x.is_finite())) {
                Ok(())
            } else {
                Err(err(key, format!("must be a {rows} x {cols} matrix of finite numbers (array of rows)")))
            }
        };
        let bounded = |key: &str, m: &Vec<Vec<f64>>, rows: usize, cols: usize| {
            shape(key, m, rows, cols)?;
            for (i, row) in m.iter().enumerate() {
                if let Some(j) = row.iter().position(|x| x.abs() > GAIN_ENTRY_MAX) {
                    return Err(err(
                        key,
                        format!(
                            "row {}, column {} is {}, beyond ±{} (GAIN_ENTRY_MAX: a gain that large turns one \
                             encoder count into thousands of N·m); the file was edited or broken, regenerate it \
                             with `tau design --config {} --out {}`",
                            i + 1,
                            j + 1,
                            crate::num(row[j]),
                            crate::num(GAIN_ENTRY_MAX),
                            config.source.display(),
                            path.display()
                        ),
                    ));
                }
            }
            Ok(())
        };
        bounded("L", &g.l, 6, 12)?;
        bounded("l_i", &g.l_i, 6, 6)?;
        bounded("l_u", &g.l_u, 6, 6)?;
        bounded("observer_phi", &g.observer_phi, 18, 18)?;
        bounded("observer_gamma", &g.observer_gamma, 18, 6)?;
        bounded("observer_k", &g.observer_k, 18, 6)?;
        match (&g.schedule, points) {
            (None, _) | (Some(_), 0) => {}
            (Some(schedule), n) => {
                let expected = &config.kinematics.geometry().workspace;
                for (axis, values, centre, half) in [
                    ("x_m", &schedule.x_m, expected.center_m.x, expected.half_extent_m.x),
                    ("y_m", &schedule.y_m, expected.center_m.y, expected.half_extent_m.y),
                    ("z_m", &schedule.z_m, expected.center_m.z, expected.half_extent_m.z),
                ] {
                    let grid = schedule_axis(centre, half, n);
                    if values.len() != n || values.iter().zip(&grid).any(|(a, b)| !((a - b).abs() <= 1e-12)) {
                        return Err(err(
                            axis,
                            format!(
                                "must be the {n} positions {grid:?} m across the workspace box (its faces and \
                                 equal steps between); the file was edited or made for another configuration: run \
                                 `tau design --config {} --out {}`",
                                config.source.display(),
                                path.display()
                            ),
                        ));
                    }
                }
                if schedule.nodes.len() != n * n * n {
                    return Err(err(
                        "nodes",
                        format!(
                            "has {} designs, the grid needs {}; run `tau design --config {} --out {}`",
                            schedule.nodes.len(),
                            n * n * n,
                            config.source.display(),
                            path.display()
                        ),
                    ));
                }
                for (index, node) in schedule.nodes.iter().enumerate() {
                    let at = [index % n, (index / n) % n, index / (n * n)];
                    let want = [schedule.x_m[at[0]], schedule.y_m[at[1]], schedule.z_m[at[2]]];
                    let node_err = |what: String| {
                        err(
                            "nodes",
                            format!(
                                "node {index} (grid {at:?}): {what}; run `tau design --config {} --out {}`",
                                config.source.display(),
                                path.display()
                            ),
                        )
                    };
                    if node.operating_point.tcp_position_m.iter().zip(&want).any(|(a, b)| !((a - b).abs() <= 1e-12)) {
                        return Err(node_err(format!(
                            "was designed at {:?} m, its grid position is {want:?} m",
                            node.operating_point.tcp_position_m
                        )));
                    }
                    for (key, m, rows, cols) in [
                        ("L", &node.l, 6, 12),
                        ("l_i", &node.l_i, 6, 6),
                        ("l_u", &node.l_u, 6, 6),
                        ("observer_phi", &node.observer_phi, 18, 18),
                        ("observer_gamma", &node.observer_gamma, 18, 6),
                        ("observer_k", &node.observer_k, 18, 6),
                    ] {
                        let fits = m.len() == rows
                            && m.iter().all(|r| {
                                r.len() == cols && r.iter().all(|x| x.is_finite() && x.abs() <= GAIN_ENTRY_MAX)
                            });
                        if !fits {
                            return Err(node_err(format!(
                                "{key} must be a {rows} x {cols} matrix of finite numbers within ±{}",
                                crate::num(GAIN_ENTRY_MAX)
                            )));
                        }
                    }
                    if !(node.spectral_radius < 1.0) {
                        return Err(node_err(format!(
                            "spectral_radius is {}: not stable",
                            crate::num(node.spectral_radius)
                        )));
                    }
                }
            }
        }
        if g.transport_delay_periods != config.control.transport_delay_periods {
            return Err(err(
                "transport_delay_periods",
                format!(
                    "is {} but the configuration's control.transport_delay_periods is {}; run `tau design --out {}`",
                    g.transport_delay_periods,
                    config.control.transport_delay_periods,
                    path.display()
                ),
            ));
        }
        let augmented = 18 + 6 * g.transport_delay_periods as usize;
        shape("Q", &g.q, augmented, augmented)?;
        shape("R", &g.r, 6, 6)?;
        shape("Phi", &g.phi, 12, 12)?;
        shape("Gamma", &g.gamma, 12, 6)?;
        shape("P", &g.p, augmented, augmented)?;
        if (g.period_s - config.control.period_s).abs() > 1e-15 {
            return Err(err(
                "period_s",
                format!(
                    "is {} s, the configuration's period is {} s; run `tau design --out {}`",
                    crate::num(g.period_s),
                    crate::num(config.control.period_s),
                    path.display()
                ),
            ));
        }
        if !(g.spectral_radius < 1.0) {
            return Err(err(
                "spectral_radius",
                format!("is {}: the design is not stable", crate::num(g.spectral_radius)),
            ));
        }
        Ok(g)
    }
}
