//! [`Setup`]: what every run of one configuration shares — the validated configuration, the nonlinear model, the
//! committed gains (the gain file, hash-checked against the configuration and turned into a [`Tuning`] once) and,
//! on demand, the linearization a redesign starts from. [`Setup::gains_for`] gives the gains for a period and a
//! set of weight overrides: the committed ones when they match, otherwise a redesign exactly as `tau design`
//! would make it.
//!
//! Not here: the file formats (`tau-config`), the design chain (`tau-design`), the cycle built from the gains
//! (`rig.rs`).

use std::path::Path;
use std::sync::{Arc, OnceLock};

use nalgebra::DMatrix;
use tau_config::{Config, GainFile, GainSchedule};
use tau_cycle::{DesignMatrices, GainRows, Tuning};
use tau_design::Weights;
use tau_dynamics::{Dynamics, LinearModel, LinearizeOptions};
use tau_kinematics::{JOINTS, Pose};
use tau_law::{GainsError, Schedule};

use crate::SetupError;

/// Everything shared by the runs of one configuration: the model, the committed gains and (on demand) the
/// linearization a redesign starts from.
#[derive(Debug)]
pub struct Setup {
    /// The validated configuration.
    pub config: Config,
    /// The nonlinear model.
    pub model: Dynamics,
    /// The committed gains (config/gains.json, hash-checked): law and observer.
    pub gains: Tuning,
    linear: OnceLock<LinearModel>,
}

impl Setup {
    /// Reads and validates the configuration at `config_path`, then [`Setup::new`].
    ///
    /// # Errors
    /// [`SetupError::Config`] for a rejected file, as [`Setup::new`] otherwise.
    pub fn load(config_path: &Path) -> Result<Setup, SetupError> {
        Setup::new(Config::load(config_path)?)
    }

    /// The model and the hash-checked gain file of an already validated configuration (read once, here).
    ///
    /// The gains' closed loop is checked on the model's own linearization at the operating point: its spectral
    /// radius, recomputed from the loaded `L`, `l_i`, `l_u`, must be at most
    /// [`tau_design::spectral_radius_max`] (the file's own `spectral_radius` is what the design claimed, and a file
    /// edited under a matching hash would still claim it).
    ///
    /// # Errors
    /// [`SetupError::Config`] for a rejected gain file, [`SetupError::Model`] for a model that cannot be built,
    /// [`SetupError::Linearize`] when the operating point cannot be linearized, [`SetupError::Unstable`] for gains
    /// whose closed loop is not stable enough, [`SetupError::Gains`] for gains the law or the observer refuses.
    pub fn new(config: Config) -> Result<Setup, SetupError> {
        let path = config.gain_file();
        let file = GainFile::load(&path, &config)?;
        let model = tau_design::model(&config).map_err(SetupError::Model)?;
        let home = model.platform_pose(&config.kinematics.geometry().home);
        let linear =
            tau_dynamics::linearize(&model, &home, &LinearizeOptions::default()).map_err(SetupError::Linearize)?;
        let radius = tau_design::gain_file_spectral_radius(&linear, &file)
            .map_err(|source| SetupError::Check { path: path.clone(), source })?;
        let max = tau_design::spectral_radius_max(file.period_s);
        if !(radius <= max) {
            return Err(SetupError::Unstable {
                path,
                config: config.source.clone(),
                radius,
                max,
                claimed: file.spectral_radius,
            });
        }
        let mut gains = tuning_from_file(&file, config.torque_nm_max)
            .map_err(|source| SetupError::Gains { path: path.clone(), source })?;
        if let Some(schedule) = &file.schedule {
            gains.schedule = Some(Arc::new(checked_schedule(&config, &model, &file, schedule, &path)?));
        }
        Ok(Setup { config, model, gains, linear: OnceLock::from(linear) })
    }

    /// The gains for a period and joint-angle weight: the committed ones when they match the configuration,
    /// otherwise a redesign on the (cached) linearization at the operating point — and, when the gains in force
    /// are scheduled, of every node of the same grid.
    ///
    /// # Errors
    /// [`SetupError::Linearize`] or [`SetupError::Design`] when the linearization or the LQR design fails.
    pub fn gains_for(&self, period_s: f64, overrides: &WeightOverrides) -> Result<Tuning, SetupError> {
        let c = &self.config.control;
        let weights = Weights {
            period_s,
            q_angle: overrides.q_angle.unwrap_or(c.q_angle),
            q_velocity: overrides.q_velocity.unwrap_or(c.q_velocity),
            q_integral: overrides.q_integral.unwrap_or(c.q_integral),
            r_torque: c.r_torque,
            transport_delay_periods: c.transport_delay_periods,
            r_torque_rate: overrides.r_torque_rate.unwrap_or(c.r_torque_rate),
            observer_process_noise_rad_per_s2: overrides
                .observer_process_noise_rad_per_s2
                .unwrap_or(c.observer_process_noise_rad_per_s2),
            observer_measurement_noise_rad: c.observer_measurement_noise_rad,
        };
        if weights == Weights::of(&self.config) && period_s == self.gains.law.period_s {
            return Ok(self.gains.clone());
        }
        let q_angle = weights.q_angle;
        let linear = match self.linear.get() {
            Some(l) => l.clone(),
            None => {
                let home = self.model.platform_pose(&self.config.kinematics.geometry().home);
                let l = tau_dynamics::linearize(&self.model, &home, &LinearizeOptions::default())
                    .map_err(SetupError::Linearize)?;
                self.linear.get_or_init(|| l).clone()
            }
        };
        let design = tau_design::design_from_linear(linear, &weights).map_err(|source| SetupError::Design {
            period_s,
            q_angle,
            source,
        })?;
        let mut tuning = tuning_of_design(&design, self.config.torque_nm_max).map_err(SetupError::DesignedGains)?;
        // A scheduled tuning stays scheduled: the same grid, redesigned with these weights at this period.
        if let Some(schedule) = &self.gains.schedule {
            let points = schedule.axes_m()[0].len() as u32;
            let redesigned = crate::schedule::design_with(&self.config, points, &weights)
                .map_err(|reason| SetupError::ScheduleDesign { period_s, reason })?;
            tuning.schedule = Some(Arc::new(redesigned));
        }
        Ok(tuning)
    }

    /// The operating point (TCP at the workspace centre, platform level).
    pub fn origin(&self) -> Pose {
        self.config.kinematics.geometry().home
    }
}

/// LQR weights that override the configuration's (`None`: the configuration's).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WeightOverrides {
    /// Weight per joint angle.
    pub q_angle: Option<f64>,
    /// Weight per joint velocity.
    pub q_velocity: Option<f64>,
    /// Weight per integral state.
    pub q_integral: Option<f64>,
    /// Observer process noise (rad/s²).
    pub observer_process_noise_rad_per_s2: Option<f64>,
    /// Weight per torque change per period.
    pub r_torque_rate: Option<f64>,
}

/// The runtime gains of a fresh design under the torque limits `torque_nm_max`.
///
/// # Errors
/// As [`Tuning::from_matrices`].
pub(crate) fn tuning_of_design(
    design: &tau_design::Design,
    torque_nm_max: [f64; JOINTS],
) -> Result<Tuning, GainsError> {
    Tuning::from_matrices(
        &DesignMatrices {
            l: &design.lqi.l,
            l_i: &design.lqi.l_i,
            l_u: &design.lqi.l_u,
            observer_phi: &design.observer.phi,
            observer_gamma: &design.observer.gamma,
            observer_k: &design.observer.k,
            period_s: design.weights.period_s,
            delay_periods: design.weights.transport_delay_periods,
        },
        torque_nm_max,
    )
}

/// The runtime gains of a loaded (hash-checked) gain file under the configuration's torque limits.
///
/// # Errors
/// As [`Tuning::from_rows`]: a wrong shape or a non-finite entry, naming the matrix.
pub fn tuning_from_file(file: &GainFile, torque_nm_max: [f64; JOINTS]) -> Result<Tuning, GainsError> {
    Tuning::from_rows(
        &GainRows {
            l: &file.l,
            l_i: &file.l_i,
            l_u: &file.l_u,
            observer_phi: &file.observer_phi,
            observer_gamma: &file.observer_gamma,
            observer_k: &file.observer_k,
            period_s: file.period_s,
            delay_periods: file.transport_delay_periods,
        },
        torque_nm_max,
    )
}

/// The runtime schedule of a loaded gain file, each node's closed loop recomputed on the model's own
/// linearization at that node (as [`Setup::new`] does for the operating point), on two threads, and the blend at
/// every cell centre.
///
/// # Errors
/// [`SetupError::Schedule`] naming the first node that cannot be linearized, is not stable enough, or is refused.
fn checked_schedule(
    config: &Config,
    model: &Dynamics,
    file: &GainFile,
    schedule: &GainSchedule,
    path: &Path,
) -> Result<Schedule, SetupError> {
    let fail = |node: usize, reason: String| SetupError::Schedule {
        path: path.to_path_buf(),
        config: config.source.clone(),
        node,
        reason,
    };
    let max = tau_design::spectral_radius_max(file.period_s);
    let home = config.kinematics.geometry().home;
    let matrix = |rows: &[Vec<f64>]| DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j]);
    let check = |index: usize| -> Result<tau_cycle::Tuning, SetupError> {
        let node = &schedule.nodes[index];
        let p = node.operating_point.tcp_position_m;
        let pose = Pose::new(nalgebra::Vector3::new(p[0], p[1], p[2]), home.orientation);
        let linear = tau_dynamics::linearize(model, &model.platform_pose(&pose), &LinearizeOptions::default())
            .map_err(|e| fail(index, format!("cannot linearize the model at {p:?} m: {e}")))?;
        let radius = tau_design::gains_spectral_radius(
            &linear,
            file.period_s,
            &matrix(&node.l),
            &matrix(&node.l_i),
            &matrix(&node.l_u),
            file.transport_delay_periods,
        )
        .map_err(|e| fail(index, format!("cannot compute its closed loop: {e}")))?;
        if !(radius <= max) {
            return Err(fail(
                index,
                format!(
                    "the loop its gains close on the model's linearization at {p:?} m has spectral radius {}, \
                     above {} (the file claims {})",
                    tau_config::num(radius),
                    tau_config::num(max),
                    tau_config::num(node.spectral_radius)
                ),
            ));
        }
        Tuning::from_rows(
            &GainRows {
                l: &node.l,
                l_i: &node.l_i,
                l_u: &node.l_u,
                observer_phi: &node.observer_phi,
                observer_gamma: &node.observer_gamma,
                observer_k: &node.observer_k,
                period_s: file.period_s,
                delay_periods: file.transport_delay_periods,
            },
            config.torque_nm_max,
        )
        .map_err(|e| fail(index, e.to_string()))
    };
    let count = schedule.nodes.len();
    let indices: Vec<usize> = (0..count).collect();
    // The first node in order that fails is the one reported.
    let tunings = tau_design::parallel_map(&indices, 2, |&i| check(i)).into_iter().collect::<Result<Vec<_>, _>>()?;
    let nodes: Vec<_> = tunings.iter().map(|t| (t.law.clone(), t.observer.clone())).collect();
    let axes = [schedule.x_m.clone(), schedule.y_m.clone(), schedule.z_m.clone()];
    let runtime = Schedule::new(axes, &nodes).map_err(|e| fail(0, e.to_string()))?;
    // Between the nodes too: at every cell centre the blend of its corners' designs must close a stable loop on
    // the model's linearization there (nodes each stable on their own can still blend into an unstable loop).
    let centre = &tunings[count / 2];
    let cells = crate::schedule::check_cells(config, model, &runtime, centre, 2)
        .map_err(|e| fail(0, format!("cannot check the cells between the nodes: {e}")))?;
    if let Some(c) = cells.iter().find(|c| !(c.spectral_radius <= c.spectral_radius_max)) {
        let node = runtime.locate(&c.position_m).map_or(0, |b| b.nodes[0]);
        return Err(fail(
            node,
            format!(
                "between this node and its cell's other corners, at {:?} m, the blended gains' loop has spectral \
                 radius {} on the model's linearization there, above {}",
                c.position_m.as_slice(),
                tau_config::num(c.spectral_radius),
                tau_config::num(c.spectral_radius_max)
            ),
        ));
    }
    Ok(runtime)
}
