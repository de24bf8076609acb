//! [`DaemonConfig`]: the daemon's configuration file read once and validated through `tau_config` (one loader,
//! one error path: file, line, key), plus the one check that is the loop's own: the loop period (`[control]
//! period_s`, the period the controller was designed for) must be one the real-time loop supports. The daemon,
//! `taud --check` and `tau replay` start from it.
//!
//! Not here: the schema and its validation (`tau-config`: `[rt]`, `[safety]`, `[device]`, `[[wall]]` beside the
//! model's sections).

use std::path::Path;

use tau_config::{Config, ConfigError};
use tau_loop::{LoopSettings, SafetyLimits, WorkspaceBox};

/// The loop periods the daemon supports (ns).
pub const PERIOD_NS_RANGE: std::ops::RangeInclusive<u64> = 100_000..=10_000_000;

/// A validated configuration for the daemon.
#[derive(Clone, Debug)]
pub struct DaemonConfig {
    /// Everything validated by `tau-config`, the daemon's sections in `tau.daemon`.
    pub tau: Config,
    /// The loop period (ns), from `[control] period_s`.
    pub period_ns: u64,
}

/// Why a configuration was rejected (file, line, column, key, message).
pub type LoadError = ConfigError;

impl DaemonConfig {
    /// Reads and validates `path`.
    pub fn load(path: &Path) -> Result<DaemonConfig, LoadError> {
        // Read once: the same text is parsed and, for an error about the period, searched for its line.
        DaemonConfig::parse(&Config::read(path)?, path)
    }

    /// Validates configuration text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<DaemonConfig, LoadError> {
        DaemonConfig::checked(Config::parse(text, path)?, text, path)
    }

    fn checked(tau: Config, text: &str, path: &Path) -> Result<DaemonConfig, LoadError> {
        let period_ns = (tau.control.period_s * 1e9).round() as u64;
        if !PERIOD_NS_RANGE.contains(&period_ns) {
            return Err(Config::error_at(
                text,
                path,
                "control.period_s",
                format!(
                    "{} s is outside the periods the real-time loop supports ({} ..= {} s)",
                    tau.control.period_s,
                    *PERIOD_NS_RANGE.start() as f64 * 1e-9,
                    *PERIOD_NS_RANGE.end() as f64 * 1e-9
                ),
            ));
        }
        Ok(DaemonConfig { tau, period_ns })
    }

    /// The loop's settings: period and torque limits from `tau-config`, the rest from `[safety]`.
    pub fn loop_settings(&self) -> LoopSettings {
        let s = &self.tau.daemon.safety;
        LoopSettings {
            period_ns: self.period_ns,
            torque_nm_max: self.tau.torque_nm_max,
            soft_start_ns: (s.soft_start_s * 1e9).round() as u64,
            // Arming by command (or after a cleared fault) never steps the torque: at least the ramp the
            // commands' own rate comes from (docs/rendering.md, "Commands at run time").
            rearm_soft_start_ns_min: (crate::CommandRamp::DEFAULT_RAMP_S * 1e9).round() as u64,
            auto_arm: s.auto_arm,
            auto_arm_without_stillness: false,
            safety: SafetyLimits {
                period_s: self.period_ns as f64 * 1e-9,
                stale_cycles_max: s.stale_cycles_max,
                encoder_jump_rad_max: s.encoder_jump_rad_max,
                joint_rad_min: s.joint_rad_min,
                joint_rad_max: s.joint_rad_max,
                joint_velocity_rad_per_s_max: s.joint_velocity_rad_per_s_max,
                tcp_velocity_m_per_s_max: s.tcp_velocity_m_per_s_max,
                workspace: self.workspace(),
                workspace_margin_m: s.workspace_margin_m,
                overruns_max: s.overruns_max,
                overrun_window_cycles: s.overrun_window_cycles,
                still_rad_per_s_max: s.still_rad_per_s_max,
                still_cycles: s.still_cycles,
            },
        }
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
    fn the_repository_configuration_loads_with_its_daemon_tables_changed() {
        let text = repo_text().replacen("\npriority = 80 ", "\npriority = 70 ", 1).replacen(
            "\nauto_arm = false ",
            "\nauto_arm = true ",
            1,
        );
        let c = DaemonConfig::parse(&text, Path::new("tau.toml")).unwrap();
        assert_eq!((c.period_ns, c.tau.daemon.rt.priority, c.tau.daemon.safety.auto_arm), (1_000_000, 70, true));
        let l = c.loop_settings();
        assert_eq!(l.torque_nm_max, c.tau.torque_nm_max, "torque limits are tau-config's [limits]");
        assert_eq!(l.safety.workspace.half_extent_m, [0.025; 3]);
        assert_eq!(l.soft_start_ns, (c.tau.daemon.safety.soft_start_s * 1e9).round() as u64);
        assert_eq!(l.rearm_soft_start_ns_min, 1_000_000_000, "a re-arm ramps for 1 s at least");
    }

    #[test]
    fn the_overrun_history_bound_is_the_loops() {
        assert_eq!(tau_config::OVERRUNS_MAX_LIMIT, tau_loop::detect::OVERRUNS_MAX_LIMIT);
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
