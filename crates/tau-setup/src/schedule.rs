//! The check of a gain schedule between its nodes: at the centre of every grid cell — the point farthest from
//! its designs — the blended gains (the runtime blend of `tau_law::Schedule`, the numbers the cycle uses) must
//! close a stable loop on the model's own linearization there, and how far they are from a design made right
//! there says whether the grid is fine enough where the model changes. `tau design` prints it; a test asserts it.
//!
//! Not here: the nodes' own check (`setup.rs`, at load), designing (`tau-design`).

use nalgebra::{DMatrix, Vector3};
use tau_config::Config;
use tau_design::{DesignError, Weights};
use tau_dynamics::{Dynamics, LinearizeOptions};
use tau_kinematics::Pose;
use tau_law::Schedule;

/// The check at one cell centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellCheck {
    /// The cell's centre (m, world).
    pub position_m: Vector3<f64>,
    /// Spectral radius of the loop the blended gains close on the linearization at the centre.
    pub spectral_radius: f64,
    /// The largest accepted (`tau_design::spectral_radius_max`).
    pub spectral_radius_max: f64,
    /// The same for the operating point's single design at the centre (what the unscheduled loop has there).
    pub one_point_spectral_radius: f64,
    /// `‖L_blend − L_direct‖_F / ‖L_direct‖_F` against a design made at the centre.
    pub blend_error_rel: f64,
    /// `‖L_one_point − L_direct‖_F / ‖L_direct‖_F`: how far the single design is there.
    pub one_point_error_rel: f64,
}

/// Why a cell could not be checked.
#[derive(Debug, thiserror::Error)]
#[error("schedule cell at {position_m:?} m: {source}")]
pub struct CellCheckError {
    /// The cell's centre (m).
    pub position_m: [f64; 3],
    /// Why.
    pub source: DesignError,
}

/// Checks every cell of `schedule` for `config` (its weights, period and delay) against `one_point`, the
/// operating point's single design. Cells run on `threads` threads.
///
/// # Errors
/// The first cell whose linearization, design or analysis fails.
pub fn check_cells(
    config: &Config,
    model: &Dynamics,
    schedule: &Schedule,
    one_point: &tau_cycle::Tuning,
    threads: usize,
) -> Result<Vec<CellCheck>, CellCheckError> {
    let axes = schedule.axes_m();
    let mut centres = Vec::new();
    for k in 0..axes[2].len() - 1 {
        for j in 0..axes[1].len() - 1 {
            for i in 0..axes[0].len() - 1 {
                let mid = |a: &Vec<f64>, n: usize| 0.5 * (a[n] + a[n + 1]);
                centres.push(Vector3::new(mid(&axes[0], i), mid(&axes[1], j), mid(&axes[2], k)));
            }
        }
    }
    let weights = Weights::of(config);
    let home = config.kinematics.geometry().home;
    let law = &one_point.law;
    let one_l = DMatrix::from_fn(6, 12, |r, c| law.l[r][c]);
    let one_li = DMatrix::from_fn(6, 6, |r, c| law.l_i[r][c]);
    let one_lu = DMatrix::from_fn(6, 6, |r, c| law.l_u[r][c]);
    let check = |position_m: &Vector3<f64>| -> Result<CellCheck, CellCheckError> {
        let fail = |source| CellCheckError { position_m: [position_m.x, position_m.y, position_m.z], source };
        let blend = schedule.blend(position_m).unwrap_or_else(|| unreachable!("cell centres are finite"));
        let platform = model.platform_pose(&Pose::new(*position_m, home.orientation));
        let linear = tau_dynamics::linearize(model, &platform, &LinearizeOptions::default())
            .map_err(|e| fail(DesignError::Model(e)))?;
        let (l, l_i, l_u) = (
            DMatrix::from_column_slice(6, 12, blend.l.as_slice()),
            DMatrix::from_column_slice(6, 6, blend.l_i.as_slice()),
            DMatrix::from_column_slice(6, 6, blend.l_u.as_slice()),
        );
        let delay = weights.transport_delay_periods;
        let spectral_radius =
            tau_design::gains_spectral_radius(&linear, weights.period_s, &l, &l_i, &l_u, delay).map_err(fail)?;
        let one_point_spectral_radius =
            tau_design::gains_spectral_radius(&linear, weights.period_s, &one_l, &one_li, &one_lu, delay)
                .map_err(fail)?;
        let direct = tau_design::design_from_linear(linear, &weights).map_err(fail)?;
        let norm = direct.lqi.l.norm();
        Ok(CellCheck {
            position_m: *position_m,
            spectral_radius,
            spectral_radius_max: tau_design::spectral_radius_max(weights.period_s),
            one_point_spectral_radius,
            blend_error_rel: (&l - &direct.lqi.l).norm() / norm,
            one_point_error_rel: (&one_l - &direct.lqi.l).norm() / norm,
        })
    };
    tau_design::parallel_map(&centres, threads, check).into_iter().collect()
}

/// The runtime schedule of freshly designed nodes (`tau_design::design_schedule` at `points` per axis), under the
/// configuration's torque limits: what the cycle would load from the file they make.
///
/// # Errors
/// The node the law or the observer refuses, or a grid `tau_law::Schedule` refuses, as text.
pub fn from_designs(config: &Config, points: u32, designs: &[tau_design::Design]) -> Result<Schedule, String> {
    let mut nodes = Vec::with_capacity(designs.len());
    for (i, d) in designs.iter().enumerate() {
        let tuning = from_designs_one(config, d).map_err(|e| format!("schedule node {i}: {e}"))?;
        nodes.push((tuning.law, tuning.observer));
    }
    Schedule::new(tau_design::schedule_axes(config, points as usize), &nodes).map_err(|e| e.to_string())
}

/// The runtime tuning of one design (the operating point's), under the configuration's torque limits.
///
/// # Errors
/// As [`from_designs`].
pub fn from_designs_one(config: &Config, design: &tau_design::Design) -> Result<tau_cycle::Tuning, String> {
    crate::setup::tuning_of_design(design, config.torque_nm_max).map_err(|e| e.to_string())
}

/// A freshly designed runtime schedule of `points` per axis for `config` (whatever its own
/// `schedule_points_per_axis`), with the configuration's weights: for benchmarks, tests and comparisons that do
/// not go through a gain file.
///
/// # Errors
/// A node's design failure or refusal, as text.
pub fn design(config: &Config, points: u32) -> Result<Schedule, String> {
    design_with(config, points, &Weights::of(config))
}

/// [`design`] with other weights (and period): the schedule a redesign (`Setup::gains_for`) carries along.
///
/// # Errors
/// As [`design`].
pub fn design_with(config: &Config, points: u32, weights: &Weights) -> Result<Schedule, String> {
    let model = tau_design::model(config).map_err(|e| e.to_string())?;
    let threads = std::thread::available_parallelism().map_or(1, usize::from);
    let designs = tau_design::design_schedule(config, &model, weights, points as usize, threads)
        .map_err(|(i, e)| format!("schedule node {i}: {e}"))?;
    from_designs(config, points, &designs)
}
