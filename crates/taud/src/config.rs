//! Loading the daemon's configuration file: the model sections through `tau_config` (with the daemon's tables
//! blanked out so its unknown-key check and line numbers hold) and the daemon's own tables through
//! [`crate::settings`]. Both report file, line and key. The loop period is `[control] period_s` (the period the
//! controller was designed for), checked here against what the loop supports.
//!
//! Not here: the schemas (`tau-config`, `settings.rs`).

use std::path::Path;

use tau_config::{Config, ConfigError};
use tau_loop::{LoopSettings, WorkspaceBox};

use crate::settings::{Settings, SettingsError, key_position, strip_own_tables};

/// The loop periods the daemon supports (ns).
pub const PERIOD_NS_RANGE: std::ops::RangeInclusive<u64> = 100_000..=10_000_000;

/// A validated configuration for the daemon.
#[derive(Clone, Debug)]
pub struct DaemonConfig {
    /// Kinematics, workspace, dynamics, control, torque limits (`tau-config`).
    pub tau: Config,
    /// `[rt]`, `[safety]`.
    pub settings: Settings,
    /// The loop period (ns), from `[control] period_s`.
    pub period_ns: u64,
}

/// Why a configuration was rejected.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The file could not be read.
    #[error("{}: cannot read the file: {source}", .path.display())]
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A section was rejected (the device's or the daemon's own `[rt]`, `[safety]`).
    #[error(transparent)]
    Config(#[from] ConfigError),
}

impl DaemonConfig {
    /// Reads and validates `path`.
    pub fn load(path: &Path) -> Result<DaemonConfig, LoadError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| LoadError::Read { path: path.to_path_buf(), source })?;
        DaemonConfig::parse(&text, path)
    }

    /// Validates configuration text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<DaemonConfig, LoadError> {
        let settings = Settings::parse(text, path)?;
        let tau = Config::parse(&strip_own_tables(text), path)?;
        let period_ns = (tau.control.period_s * 1e9).round() as u64;
        if !PERIOD_NS_RANGE.contains(&period_ns) {
            return Err(SettingsError {
                file: path.to_path_buf(),
                position: key_position(text, "control", "period_s"),
                key: "control.period_s".into(),
                message: format!(
                    "{} s is outside the periods the real-time loop supports ({} ..= {} s)",
                    tau.control.period_s,
                    *PERIOD_NS_RANGE.start() as f64 * 1e-9,
                    *PERIOD_NS_RANGE.end() as f64 * 1e-9
                ),
            }
            .into());
        }
        Ok(DaemonConfig { tau, settings, period_ns })
    }

    /// The loop's settings: period and torque limits from `tau-config`, the rest from `[safety]`.
    pub fn loop_settings(&self) -> LoopSettings {
        self.settings.loop_settings(self.period_ns, self.tau.torque_nm_max, self.workspace())
    }

    /// The workspace box from the kinematic configuration.
    pub fn workspace(&self) -> WorkspaceBox {
        let w = &self.tau.kinematics.geometry().workspace;
        WorkspaceBox { center_m: w.center_m.into(), half_extent_m: w.half_extent_m.into() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn repo_text() -> String {
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/tau.toml")).unwrap()
    }

    #[test]
    fn the_repository_configuration_loads_with_the_daemon_tables_added() {
        let text = format!("{}\n[rt]\npriority = 70\n[safety]\nauto_arm = true\n", repo_text());
        let c = DaemonConfig::parse(&text, Path::new("tau.toml")).unwrap();
        assert_eq!((c.period_ns, c.settings.rt.priority, c.settings.safety.auto_arm), (1_000_000, 70, true));
        let l = c.loop_settings();
        assert_eq!(l.torque_nm_max, c.tau.torque_nm_max, "torque limits are tau-config's [limits]");
        assert_eq!(l.safety.workspace.half_extent_m, [0.025; 3]);
    }

    #[test]
    fn a_period_the_loop_cannot_run_is_rejected_at_its_line() {
        let text = repo_text();
        let line = text.lines().position(|l| l.starts_with("period_s =")).unwrap() + 1;
        let fast = text.replacen("\nperiod_s = 0.001 ", "\nperiod_s = 0.00005 ", 1);
        let e = DaemonConfig::parse(&fast, Path::new("tau.toml")).unwrap_err().to_string();
        assert_eq!(
            e,
            format!(
                "tau.toml:{line}:1: `control.period_s`: 0.00005 s is outside the periods the real-time loop supports \
                 (0.0001 ..= 0.01 s)"
            )
        );
    }
}
