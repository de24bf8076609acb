//! [`Setup`]: what every run of one configuration shares — the validated configuration, the nonlinear model, the
//! committed gains (the gain file, hash-checked against the configuration and turned into a [`Tuning`] once) and,
//! on demand, the linearization a redesign starts from. [`Setup::gains_for`] gives the gains for a period and a
//! set of weight overrides: the committed ones when they match, otherwise a redesign exactly as `tau design`
//! would make it.
//!
//! Not here: the file formats (`tau-config`), the design chain (`tau-design`), the cycle built from the gains
//! (`rig.rs`).

use std::path::Path;
use std::sync::OnceLock;

use tau_config::{Config, GainFile};
use tau_cycle::{DesignMatrices, GainRows, Tuning};
use tau_design::Weights;
use tau_dynamics::{Dynamics, LinearModel, LinearizeOptions};
use tau_kinematics::{JOINTS, Pose};
use tau_law::GainsError;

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
        let gains =
            tuning_from_file(&file, config.torque_nm_max).map_err(|source| SetupError::Gains { path, source })?;
        Ok(Setup { config, model, gains, linear: OnceLock::from(linear) })
    }

    /// The gains for a period and joint-angle weight: the committed ones when they match the configuration,
    /// otherwise a redesign on the (cached) linearization at the operating point.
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
        let matrices = DesignMatrices {
            l: &design.lqi.l,
            l_i: &design.lqi.l_i,
            l_u: &design.lqi.l_u,
            observer_phi: &design.observer.phi,
            observer_gamma: &design.observer.gamma,
            observer_k: &design.observer.k,
            period_s,
            delay_periods: weights.transport_delay_periods,
        };
        Tuning::from_matrices(&matrices, self.config.torque_nm_max).map_err(SetupError::DesignedGains)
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
