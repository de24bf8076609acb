//! `tau linearize`, `tau design`, `tau equilibrium`, `tau validate-linear`: the thesis's ADAMS/Linear and
//! MATLAB steps at the command line. Human-readable text by default, JSON with `--json`.
//!
//! Not here: the model (`tau-dynamics`), the design math (`tau-control`), the chain (`tau-design`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use nalgebra::{DMatrix, Vector3};
use serde_json::json;
use tau_config::Config;
use tau_design::{dyn_matrix, rows};
use tau_dynamics::{Dynamics, LinearModel, Pulse};
use tau_kinematics::{Joints, Pose};
use tau_plot::{Panel, Series};

use crate::{ConfigArg, Failure, print_json};

/// Where to linearize or balance: joint angles, a TCP pose, or (default) the operating point.
#[derive(clap::Args, Clone)]
pub struct PointArg {
    /// Joint angles q1..q6 (rad), comma-separated.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, conflicts_with = "pose")]
    joints: Option<Vec<f64>>,
    /// TCP pose x,y,z (m),roll,pitch,yaw (rad), comma-separated.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pose: Option<Vec<f64>>,
}

impl PointArg {
    /// The platform pose to work at.
    fn platform(&self, config: &Config, model: &Dynamics) -> Result<Pose, Failure> {
        let kin = &config.kinematics;
        let tcp = match (&self.joints, &self.pose) {
            (Some(q), _) => {
                if q.len() != 6 || !q.iter().all(|x| x.is_finite()) {
                    return Err(Failure::Input(format!("--joints takes six finite angles (rad), got {}", q.len())));
                }
                let q = Joints::from_column_slice(q);
                kin.forward(&q, &kin.geometry().home).map_err(|e| Failure::Input(e.to_string()))?.tcp
            }
            (None, Some(p)) => {
                if p.len() != 6 || !p.iter().all(|x| x.is_finite()) {
                    return Err(Failure::Input(format!(
                        "--pose takes x,y,z (m),roll,pitch,yaw (rad), got {} numbers",
                        p.len()
                    )));
                }
                let pose = Pose::from_rpy(Vector3::new(p[0], p[1], p[2]), Vector3::new(p[3], p[4], p[5]));
                kin.inverse(&pose, &kin.home_joints()).map_err(|e| Failure::Input(e.to_string()))?;
                pose
            }
            (None, None) => kin.geometry().home,
        };
        Ok(model.platform_pose(&tcp))
    }
}

/// The model subcommands.
#[derive(clap::Subcommand)]
pub enum ModelCommand {
    /// Linearize the nonlinear model (inputs: motor torques, outputs: [q̇, q]) and write A, B, C, D, Ã, B̃, Φ, Γ.
    Linearize {
        #[command(flatten)]
        config: ConfigArg,
        #[command(flatten)]
        point: PointArg,
        /// Output folder (created if missing).
        #[arg(long)]
        out: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Design the discrete LQR with integral action at the operating point and write the gain file.
    Design {
        #[command(flatten)]
        config: ConfigArg,
        /// Gain file to write (JSON).
        #[arg(long)]
        out: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Motor torques that hold the device still (default: at the operating point, beside thesis Table 4).
    Equilibrium {
        #[command(flatten)]
        config: ConfigArg,
        #[command(flatten)]
        point: PointArg,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// The same torque pulse on the nonlinear and the linear model (thesis 4.1.2), two pulse sizes, with a plot.
    ValidateLinear {
        #[command(flatten)]
        config: ConfigArg,
        /// SVG plot of both responses.
        #[arg(long, default_value = "validate-linear.svg")]
        out: PathBuf,
        /// Joint (1..6) the pulse is applied to.
        #[arg(long, default_value_t = 6)]
        joint: usize,
        /// The two pulse sizes (N·m).
        #[arg(long, value_delimiter = ',', default_value = "0.01,0.1")]
        pulses_nm: Vec<f64>,
        /// Pulse duration (s).
        #[arg(long, default_value_t = 0.01)]
        duration_s: f64,
        /// Simulated time (s).
        #[arg(long, default_value_t = 0.1)]
        horizon_s: f64,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

fn write_csv(path: &Path, m: &DMatrix<f64>) -> Result<(), Failure> {
    let mut text = String::new();
    for i in 0..m.nrows() {
        let row: Vec<String> = m.row(i).iter().map(|x| format!("{x:e}")).collect();
        let _ = writeln!(text, "{}", row.join(","));
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// The cell-centre check of a freshly designed schedule (none without one).
fn schedule_cells(
    config: &Config,
    model: &Dynamics,
    design: &tau_design::Design,
    nodes: &[tau_design::Design],
    threads: usize,
) -> Result<Vec<tau_setup::schedule::CellCheck>, Failure> {
    if nodes.is_empty() {
        return Ok(Vec::new());
    }
    let points = config.control.schedule_points_per_axis;
    let schedule =
        tau_setup::schedule::from_designs(config, points, nodes).map_err(|e| Failure::Other(anyhow::anyhow!(e)))?;
    let one_point =
        tau_setup::schedule::from_designs_one(config, design).map_err(|e| Failure::Other(anyhow::anyhow!(e)))?;
    tau_setup::schedule::check_cells(config, model, &schedule, &one_point, threads)
        .map_err(|e| Failure::Other(anyhow::anyhow!("{e}")))
}

/// Lines on a schedule: its nodes' radii and, at the cell centres, the blend's radius and distance from a design
/// made there against the single design's.
fn schedule_summary(nodes: &[tau_design::Design], cells: &[tau_setup::schedule::CellCheck]) -> String {
    if nodes.is_empty() {
        return "no gain schedule (control.schedule_points_per_axis = 0): one design everywhere\n".to_string();
    }
    let max = |f: &dyn Fn(&tau_setup::schedule::CellCheck) -> f64| cells.iter().map(f).fold(f64::NAN, f64::max);
    format!(
        "gain schedule: {} designs (node spectral radius ≤ {:.6}); at the {} cell centres the blended gains' \
         spectral radius ≤ {:.6} (limit {:.7}; the single design's there ≤ {:.6}), their L within {:.1} % of a design \
         made there (the single design's: within {:.1} %)\n",
        nodes.len(),
        nodes.iter().map(|d| d.lqi.spectral_radius).fold(f64::NAN, f64::max),
        cells.len(),
        max(&|c| c.spectral_radius),
        max(&|c| c.spectral_radius_max),
        max(&|c| c.one_point_spectral_radius),
        100.0 * max(&|c| c.blend_error_rel),
        100.0 * max(&|c| c.one_point_error_rel),
    )
}

fn design_error(e: tau_design::DesignError) -> Failure {
    Failure::Other(anyhow::anyhow!("{e}"))
}

#[allow(clippy::print_stdout)]
fn say(text: &str) {
    print!("{text}");
}

/// Runs one model subcommand.
pub fn run(cmd: ModelCommand) -> Result<(), Failure> {
    match cmd {
        ModelCommand::Linearize { config, point, out, json } => {
            let config = config.load()?;
            let model = tau_design::model(&config).map_err(design_error)?;
            let platform = point.platform(&config, &model)?;
            let weights = tau_design::Weights::of(&config);
            let design = tau_design::design_at(&model, &platform, &weights).map_err(design_error)?;
            let lin = &design.linear;
            std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
            let files: [(&str, DMatrix<f64>); 8] = [
                ("A.csv", dyn_matrix(&lin.a)),
                ("B.csv", dyn_matrix(&lin.b)),
                ("C.csv", dyn_matrix(&lin.c)),
                ("D.csv", dyn_matrix(&lin.d)),
                ("A_tilde.csv", dyn_matrix(&lin.a_tilde)),
                ("B_tilde.csv", dyn_matrix(&lin.b_tilde)),
                ("Phi.csv", design.discrete.phi.clone()),
                ("Gamma.csv", design.discrete.gamma.clone()),
            ];
            for (name, m) in &files {
                write_csv(&out.join(name), m)?;
            }
            let summary = linear_summary(lin, &design, weights.period_s, &config);
            let text = serde_json::to_string_pretty(&summary).map_err(|e| Failure::Other(e.into()))?;
            std::fs::write(out.join("model.json"), text + "\n").with_context(|| "cannot write model.json")?;
            if json {
                print_json(&summary)
            } else {
                let s = &lin.step_agreement;
                say(&format!(
                    "linearized at TCP {:?} m, joints {:?} deg\nwrote A B C D A_tilde B_tilde Phi Gamma (.csv) and model.json to {}\n\
                     step-size agreement (h vs h/2, max relative difference): A {:.2e}, B {:.2e}, A_tilde {:.2e}, B_tilde {:.2e}\n",
                    config.kinematics.geometry().home.position_m.as_slice(),
                    lin.joints_rad.map(f64::to_degrees).as_slice(),
                    out.display(),
                    s.a,
                    s.b,
                    s.a_tilde,
                    s.b_tilde
                ));
                Ok(())
            }
        }
        ModelCommand::Design { config, out, json } => {
            let config = config.load()?;
            let design = tau_design::design(&config).map_err(design_error)?;
            let model = tau_design::model(&config).map_err(design_error)?;
            let threads = std::thread::available_parallelism().map_or(1, usize::from);
            let points = config.control.schedule_points_per_axis as usize;
            let nodes = tau_design::design_schedule(&config, &model, &design.weights, points, threads)
                .map_err(|(i, e)| Failure::Other(anyhow::anyhow!("schedule node {i}: {e}")))?;
            let gains = design.scheduled_gain_file(&config, &nodes).map_err(|e| Failure::Other(anyhow::anyhow!(e)))?;
            let cells = schedule_cells(&config, &model, &design, &nodes, threads)?;
            let text = serde_json::to_string_pretty(&gains).map_err(|e| Failure::Other(e.into()))?;
            std::fs::write(&out, text + "\n").with_context(|| format!("cannot write {}", out.display()))?;
            let schedule_text = schedule_summary(&nodes, &cells);
            let summary = json!({
                "schedule_nodes": nodes.len(),
                "schedule_node_spectral_radius_max": nodes.iter().map(|d| d.lqi.spectral_radius).fold(f64::NAN, f64::max),
                "schedule_cells": cells.iter().map(|c| json!({
                    "position_m": c.position_m.as_slice(),
                    "spectral_radius": c.spectral_radius,
                    "one_point_spectral_radius": c.one_point_spectral_radius,
                    "blend_error_rel": c.blend_error_rel,
                    "one_point_error_rel": c.one_point_error_rel,
                })).collect::<Vec<_>>(),
                "gain_file": out.display().to_string(),
                "model_hash": gains.model_hash,
                "spectral_radius": design.lqi.spectral_radius,
                "riccati_residual_rel": design.lqi.residual_rel,
                "riccati_iterations": design.lqi.iterations,
                "period_s": design.weights.period_s,
                "L_diag_angle_nm_per_rad": (0..6).map(|i| design.lqi.l[(i, i + 6)]).collect::<Vec<_>>(),
                "L_diag_velocity_nm_s_per_rad": (0..6).map(|i| design.lqi.l[(i, i)]).collect::<Vec<_>>(),
                "l_i_diag_nm_per_rad_s": (0..6).map(|i| design.lqi.l_i[(i, i)]).collect::<Vec<_>>(),
                "u_eq_nm": gains.u_eq_nm,
            });
            if json {
                print_json(&summary)
            } else {
                say(&format!(
                    "wrote {}\nclosed-loop spectral radius {:.9} (< 1: stable)\nrelative Riccati residual {:.2e} after {} iterations\nmodel hash {}\n{schedule_text}",
                    out.display(),
                    design.lqi.spectral_radius,
                    design.lqi.residual_rel,
                    design.lqi.iterations,
                    gains.model_hash
                ));
                Ok(())
            }
        }
        ModelCommand::Equilibrium { config, point, json } => {
            let config = config.load()?;
            let model = tau_design::model(&config).map_err(design_error)?;
            let platform = point.platform(&config, &model)?;
            let tau = model.equilibrium_torques(&platform).map_err(|e| Failure::Other(anyhow::anyhow!("{e}")))?;
            let at_home = point.joints.is_none() && point.pose.is_none();
            let table4 = tau_dynamics::TABLE4_NMM;
            let ratio: Vec<Option<f64>> =
                (0..6).map(|j| (at_home && table4[j] != 0.0).then(|| tau[j] * 1e3 / table4[j])).collect();
            if json {
                print_json(&json!({
                    "torques_nm": tau.as_slice(),
                    "torques_nmm": tau.map(|t| t * 1e3).as_slice(),
                    "table4_nmm": if at_home { Some(table4) } else { None },
                    "ratio_to_table4": if at_home { Some(ratio) } else { None },
                }))
            } else {
                let mut s = String::from("joint   ours (N*mm)   Table 4 (N*mm)   ratio\n");
                for j in 0..6 {
                    let r = ratio[j].map_or("-".to_string(), |r| format!("{r:.4}"));
                    let t4 = if at_home { format!("{:.4}", table4[j]) } else { "-".into() };
                    let _ = writeln!(s, "{:>5} {:>13.4} {:>16} {:>7}", j + 1, tau[j] * 1e3, t4, r);
                }
                say(&s);
                Ok(())
            }
        }
        ModelCommand::ValidateLinear { config, out, joint, pulses_nm, duration_s, horizon_s, json } => {
            if !(1..=6).contains(&joint)
                || pulses_nm.len() != 2
                || !pulses_nm.iter().all(|p| p.is_finite() && *p != 0.0)
            {
                return Err(Failure::Input("--joint takes 1..6 and --pulses-nm two non-zero torques".into()));
            }
            let config = config.load()?;
            let model = tau_design::model(&config).map_err(design_error)?;
            let home = model.platform_pose(&config.kinematics.geometry().home);
            let lin = tau_dynamics::linearize(&model, &home, &Default::default())
                .map_err(|e| Failure::Other(anyhow::anyhow!("{e}")))?;
            let mut results = Vec::new();
            let mut panels = Vec::new();
            for &p in &pulses_nm {
                let pulse = Pulse::on_joint(joint, p, duration_s, horizon_s, 1e-4);
                let r = tau_dynamics::validate_linear(&model, &lin, &pulse)
                    .map_err(|e| Failure::Other(anyhow::anyhow!("{e}")))?;
                let j = joint - 1;
                let nl: Vec<(f64, f64)> = r
                    .time_s
                    .iter()
                    .zip(&r.q_nonlinear_rad)
                    .map(|(t, q)| (*t, (q[j] - lin.joints_rad[j]) * 1e3))
                    .collect();
                let li: Vec<(f64, f64)> =
                    r.time_s.iter().zip(&r.q_linear_rad).map(|(t, q)| (*t, (q[j] - lin.joints_rad[j]) * 1e3)).collect();
                panels.push(Panel {
                    title: format!(
                        "{p} N*m for {} ms on joint {joint}: max error {:.3e} rad ({:.2} % of the response)",
                        duration_s * 1e3,
                        r.max_error_rad,
                        100.0 * r.relative_error()
                    ),
                    x_label: "time (s)".into(),
                    y_label: format!("q{joint} - q{joint},eq (mrad)"),
                    series: vec![Series::new("nonlinear", nl), Series::new("linear", li).dashed()],
                    ..Panel::default()
                });
                results.push(json!({
                    "pulse_nm": p,
                    "max_error_rad": r.max_error_rad,
                    "rms_error_rad": r.rms_error_rad,
                    "max_response_rad": r.max_response_rad,
                    "relative_error": r.relative_error(),
                }));
            }
            let svg = tau_plot::line_panels(
                "Linear vs nonlinear model: torque pulse from the equilibrium",
                &panels,
                900.0,
                260.0,
            );
            std::fs::write(&out, svg).with_context(|| format!("cannot write {}", out.display()))?;
            if json {
                print_json(
                    &json!({ "joint": joint, "duration_s": duration_s, "horizon_s": horizon_s, "pulses": results, "plot": out.display().to_string() }),
                )
            } else {
                for r in &results {
                    say(&format!(
                        "pulse {} N*m: joint-angle error max {:.3e} rad, RMS {:.3e} rad, {:.3} % of the largest response\n",
                        r["pulse_nm"],
                        r["max_error_rad"].as_f64().unwrap_or(f64::NAN),
                        r["rms_error_rad"].as_f64().unwrap_or(f64::NAN),
                        100.0 * r["relative_error"].as_f64().unwrap_or(f64::NAN)
                    ));
                }
                say(&format!("plot: {}\n", out.display()));
                Ok(())
            }
        }
    }
}

fn linear_summary(lin: &LinearModel, design: &tau_design::Design, period_s: f64, config: &Config) -> serde_json::Value {
    let tcp = config.kinematics.geometry().home;
    json!({
        "operating_point": {
            "platform_position_m": lin.operating_point.position_m.as_slice(),
            "platform_rpy_rad": lin.operating_point.rpy_rad().as_slice(),
            "joints_rad": lin.joints_rad.as_slice(),
            "tcp_home_position_m": tcp.position_m.as_slice(),
        },
        "period_s": period_s,
        "equilibrium_torques_nm": lin.equilibrium_torques_nm.as_slice(),
        "state_names": lin.state_names,
        "input_names": lin.input_names,
        "output_names": lin.output_names,
        "joint_state_order": ["qd1_rad_per_s","qd2_rad_per_s","qd3_rad_per_s","qd4_rad_per_s","qd5_rad_per_s","qd6_rad_per_s","q1_rad","q2_rad","q3_rad","q4_rad","q5_rad","q6_rad"],
        "units": { "inputs": "N*m", "outputs": "rad/s (q_dot), rad (q)", "time": "s" },
        "files": { "A": "A.csv", "B": "B.csv", "C": "C.csv", "D": "D.csv", "A_tilde": "A_tilde.csv", "B_tilde": "B_tilde.csv", "Phi": "Phi.csv", "Gamma": "Gamma.csv" },
        "step_sizes": {
            "m": lin.step_sizes.step_m, "rad": lin.step_sizes.step_rad, "m_per_s": lin.step_sizes.step_m_per_s,
            "rad_per_s": lin.step_sizes.step_rad_per_s, "nm": lin.step_sizes.step_nm,
        },
        "step_agreement": {
            "A": lin.step_agreement.a, "B": lin.step_agreement.b, "C": lin.step_agreement.c,
            "A_tilde": lin.step_agreement.a_tilde, "B_tilde": lin.step_agreement.b_tilde,
        },
        "phi_rows": rows(&design.discrete.phi).len(),
    })
}
