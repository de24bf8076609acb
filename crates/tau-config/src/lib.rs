//! The TAU configuration: `config/tau.toml` is read as raw TOML (unknown keys rejected), then validated into
//! domain types. Every rejection is a [`ConfigError`] naming the file, line, column and key, and what is allowed.
//!
//! Not here: defaults of the physics (they live with the models, e.g. `tau_kinematics::Geometry::g0`); the file
//! documents every key.

pub mod can;
mod daemon;
mod error;
pub mod gains;
pub mod ipc;
mod lower;
pub mod raw;

use std::path::{Path, PathBuf};

pub use daemon::{
    DaemonSettings, DeviceSettings, OVERRUNS_MAX_LIMIT, RtSettings, START_INSIDE_WALL_FIX, Safety, SimDeviceSettings,
    WallSettings, depth_inside_wall_m,
};
pub use error::{ConfigError, SourceMap, num, num_mm};
pub use gains::{GainFile, GainSchedule, OperatingPoint, ScheduleNode, model_hash, schedule_axis};
pub use ipc::IpcSettings;
use tau_kinematics::Kinematics;

/// Default observer process noise (rad/s², 1σ): see `config/tau.toml`.
pub const OBSERVER_PROCESS_NOISE_RAD_PER_S2_DEFAULT: f64 = 1000.0;
/// Default observer measurement noise (rad, 1σ): the quantization of 81 920 counts per revolution, 2π/81920/√12.
pub const OBSERVER_MEASUREMENT_NOISE_RAD_DEFAULT: f64 = 2.214e-5;

/// The largest torque limit a joint may have (N·m, `[limits] torque_nm_max`): twice what the TAU's joints can
/// take from a small DC motor (≲ 0.5 N·m peak) through the ~10:1 capstan (docs/modelling.md); a larger value is a
/// typo (the thesis works in N·mm) or a different machine. `config/tau.toml` says so beside the key.
pub const TORQUE_NM_PHYSICAL_MAX: f64 = 10.0;

/// The default configuration file, relative to the repository root (or the working directory).
pub const DEFAULT_PATH: &str = "config/tau.toml";

/// Controller design settings (`[control]`).
#[derive(Clone, Debug, PartialEq)]
pub struct ControlSettings {
    /// Control period h (s).
    pub period_s: f64,
    /// LQR weight on each joint velocity: Q = blockdiag(q_velocity·I₆, q_angle·I₆, q_integral·I₆).
    pub q_velocity: f64,
    /// LQR weight on each joint angle.
    pub q_angle: f64,
    /// LQR weight on each integral state.
    pub q_integral: f64,
    /// LQR weight on each torque: R = r_torque·I₆ (torques in N·m).
    pub r_torque: f64,
    /// Control periods between sampling the encoders and the computed torque acting on the motors (0 or 1).
    /// 1 for the CAN drives: the sample answering one SYNC is read in the next cycle, whose torque frames the
    /// drives apply on receipt, just before that cycle's SYNC, one period after the sample; the design then
    /// includes the delay
    /// (`tau_control::design_lqi_delayed`) and the law feeds back the previous command.
    pub transport_delay_periods: u32,
    /// With a transport delay and `> 0`: the LQR weighs each torque's change per period by this ((N·m)⁻²) and
    /// the torque itself by `r_torque` (`tau_control::design_lqi_delayed` with `InputCost::TorqueRate`); 0: the torque only.
    pub r_torque_rate: f64,
    /// Joint-state observer (steady-state Kalman filter): joint acceleration not explained by the commanded torque
    /// (the hand, model error; rad/s², 1σ).
    pub observer_process_noise_rad_per_s2: f64,
    /// Joint-state observer: encoder angle noise (rad, 1σ; a quantizing encoder of N counts/rev: 2π/N/√12).
    pub observer_measurement_noise_rad: f64,
    /// Gain schedule (`schedule_points_per_axis`): 0 for one design at the operating point, otherwise `n ≥ 2`
    /// design points per axis of the workspace box, from one face to the other (`n³` designs at the level
    /// orientation, blended trilinearly in the TCP position at run time: `tau_cycle::Schedule`).
    pub schedule_points_per_axis: u32,
    /// Gain file as written in the configuration (relative to the configuration's folder unless absolute).
    pub gain_file: PathBuf,
}

/// The most design points per axis a gain schedule may have: 9³ = 729 designs (a design takes ≈ 0.1 s, the
/// runtime tables ≈ 5 kB each).
pub const SCHEDULE_POINTS_PER_AXIS_MAX: u32 = 9;

/// A validated configuration.
#[derive(Clone, Debug)]
pub struct Config {
    /// Where it was read from.
    pub source: PathBuf,
    /// The validated kinematic model (geometry, workspace, solver settings).
    pub kinematics: Kinematics,
    /// Mass, inertia and friction parameters.
    pub dynamics: tau_dynamics::DynamicsParams,
    /// Controller design settings.
    pub control: ControlSettings,
    /// Largest torque per joint (N·m).
    pub torque_nm_max: [f64; 6],
    /// The daemon's sections: `[rt]`, `[safety]`, `[device]`, `[[wall]]`.
    pub daemon: DaemonSettings,
}

impl Config {
    /// Reads and validates a configuration file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        Config::parse(&Config::read(path)?, path)
    }

    /// Reads a configuration file's text (for a caller that validates more of it than [`Config::parse`] does and
    /// positions its own errors in the same text: the file is read once).
    pub fn read(path: &Path) -> Result<String, ConfigError> {
        std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.to_path_buf(),
            position: None,
            key: String::new(),
            message: format!("cannot read the file: {e}"),
        })
    }

    /// Validates configuration text; `name` is used in error messages as the file.
    pub fn parse(text: &str, name: &Path) -> Result<Config, ConfigError> {
        let map = error::SourceMap::new(name, text);
        let raw: raw::RawConfig = toml::from_str(text).map_err(|e| map.toml_error(&e))?;
        let l = lower::lower_all(&map, &raw)?;
        let daemon = daemon::lower(&map, &raw, name.parent().unwrap_or(Path::new(".")))?;
        Ok(Config {
            daemon,
            source: name.to_path_buf(),
            kinematics: l.kinematics,
            dynamics: l.dynamics,
            control: l.control,
            torque_nm_max: l.torque_nm_max,
        })
    }

    /// An error about `key` (a dotted path such as `control.period_s`) of configuration `text`, positioned at
    /// that key: for checks made outside this crate (e.g. the periods the daemon's loop supports).
    pub fn error_at(text: &str, file: &Path, key: &str, message: impl Into<String>) -> ConfigError {
        error::SourceMap::new(file, text).error(key, message)
    }

    /// The gain file's path, resolved against the configuration file's folder.
    pub fn gain_file(&self) -> PathBuf {
        if self.control.gain_file.is_absolute() {
            self.control.gain_file.clone()
        } else {
            self.source.parent().unwrap_or(Path::new(".")).join(&self.control.gain_file)
        }
    }
}
