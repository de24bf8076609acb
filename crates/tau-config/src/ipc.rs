//! `[ipc]`: the daemon's inter-process interface (the iceoryx2 services of `tau-ipc`) — whether it runs, the
//! instance name that prefixes the services, and the limits the command channel enforces that are not already
//! in another section (the wall box is the `[workspace]` box, the wall count `tau_haptics::MAX_WALLS`).
//!
//! Not here: the services themselves (`tau-ipc`), what the daemon does with them (`taud`).

use serde::Deserialize;

use crate::ConfigError;
use crate::error::{SourceMap, num};

/// `[ipc]` as written (every key optional).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawIpc {
    /// Create the services and serve commands.
    pub enabled: Option<bool>,
    /// Service name prefix (`<instance>/state`, …).
    pub instance: Option<String>,
    /// Smallest stiffness scale a command may set.
    pub stiffness_scale_min: Option<f64>,
    /// Largest stiffness scale a command may set.
    pub stiffness_scale_max: Option<f64>,
    /// See [`IpcSettings::command_group`].
    pub command_group: Option<String>,
}

/// `[ipc]`, validated.
#[derive(Clone, Debug, PartialEq)]
pub struct IpcSettings {
    /// Create the services and serve commands (false: no iceoryx2 at all).
    pub enabled: bool,
    /// Service name prefix: 1 ..= 32 of `A-Z a-z 0-9 _ -`.
    pub instance: String,
    /// Smallest stiffness scale a command may set (0 < min ≤ max).
    pub stiffness_scale_min: f64,
    /// Largest stiffness scale a command may set (≤ 1: the designed gains).
    pub stiffness_scale_max: f64,
    /// A group whose members may command the daemon besides its own user (and root); `None`: nobody else.
    pub command_group: Option<String>,
}

impl Default for IpcSettings {
    fn default() -> Self {
        IpcSettings {
            enabled: true,
            instance: "taud".into(),
            stiffness_scale_min: 0.1,
            stiffness_scale_max: 1.0,
            command_group: None,
        }
    }
}

/// Longest instance name.
pub const INSTANCE_CHARS_MAX: usize = 32;

/// The rule for an instance name, wherever it comes from (`[ipc] instance`, `taud --ipc-instance`): 1 ..=
/// [`INSTANCE_CHARS_MAX`] of `A-Z a-z 0-9 _ -`, so that it is one path component of the iceoryx2 service names
/// (no `/`, no `..`, never empty). `Err` says what is wrong and what is allowed.
pub fn check_instance(instance: &str) -> Result<(), String> {
    let ok_char = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-';
    if instance.is_empty() || instance.len() > INSTANCE_CHARS_MAX || !instance.chars().all(ok_char) {
        return Err(format!("{instance:?} is not allowed; must be 1 ..= {INSTANCE_CHARS_MAX} of A-Z a-z 0-9 _ -"));
    }
    Ok(())
}

/// A POSIX group name as `groupadd` takes it: 1 ..= 32 of a-z 0-9 _ -, not starting with a digit or `-`.
pub fn check_group(name: &str) -> Result<(), String> {
    let ok_char = |c: char| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '-';
    let first_ok = name.chars().next().is_some_and(|c| c.is_ascii_lowercase() || c == '_');
    if !first_ok || name.len() > 32 || !name.chars().all(ok_char) {
        return Err(format!(
            "{name:?} is not a group name; allowed: 1 ..= 32 of a-z 0-9 _ -, starting with a letter or _ (e.g. \"taud\")"
        ));
    }
    Ok(())
}

pub(crate) fn lower(map: &SourceMap<'_>, raw: &RawIpc) -> Result<IpcSettings, ConfigError> {
    let d = IpcSettings::default();
    let instance = raw.instance.clone().unwrap_or(d.instance);
    check_instance(&instance).map_err(|message| map.error("ipc.instance", message))?;
    let scale = |v: Option<f64>, key: &str, default: f64| -> Result<f64, ConfigError> {
        let x = v.unwrap_or(default);
        if !(x.is_finite() && x > 0.0 && x <= 1.0) {
            return Err(map.error(key, format!("{} is out of range; allowed 0 < scale <= 1", num(x))));
        }
        Ok(x)
    };
    let min = scale(raw.stiffness_scale_min, "ipc.stiffness_scale_min", d.stiffness_scale_min)?;
    let max = scale(raw.stiffness_scale_max, "ipc.stiffness_scale_max", d.stiffness_scale_max)?;
    if min > max {
        return Err(map.error(
            "ipc.stiffness_scale_max",
            format!("{} is below stiffness_scale_min = {}; allowed stiffness_scale_min ..= 1", num(max), num(min)),
        ));
    }
    if let Some(g) = &raw.command_group {
        check_group(g).map_err(|message| map.error("ipc.command_group", message))?;
    }
    Ok(IpcSettings {
        command_group: raw.command_group.clone(),
        enabled: raw.enabled.unwrap_or(d.enabled),
        instance,
        stiffness_scale_min: min,
        stiffness_scale_max: max,
    })
}
