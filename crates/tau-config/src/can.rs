//! The hook for `[device.can]`: lowers that table with [`tau_protocol::validate`], placing every error at its
//! file, line, column and key like the rest of the configuration. The daemon's loader embeds it (`[device] kind =
//! "can"`); [`load_can`] reads only the table from a file (`config/can-classic.toml`, `config/can-fd.toml`: full
//! daemon configurations; the other sections are not looked at) for the tools that need the plan alone
//! (`tau-simdev`, the HIL checks).
//!
//! Not here: the schema and the checks (`tau_protocol::config`), the daemon's `[device]` selection (`daemon.rs`).

use std::path::Path;

use serde::Deserialize;
use tau_protocol::CanSettings;
use tau_protocol::config::RawCan;

use crate::ConfigError;
use crate::error::SourceMap;

/// Reads and validates a `[device.can]` file.
pub fn load_can(path: &Path) -> Result<CanSettings, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
        file: path.to_path_buf(),
        position: None,
        key: String::new(),
        message: format!("cannot read the file: {e}"),
    })?;
    parse_can(&text, path)
}

/// Any file with a `[device.can]` table; the other keys are ignored here (the full loader checks them).
#[derive(Deserialize)]
struct AnyWithCan {
    device: AnyDevice,
}

#[derive(Deserialize)]
struct AnyDevice {
    can: RawCan,
}

/// Validates the `[device.can]` table of configuration text; `name` is the file in messages. The first problem
/// is returned.
pub fn parse_can(text: &str, name: &Path) -> Result<CanSettings, ConfigError> {
    let map = SourceMap::new(name, text);
    let raw: AnyWithCan = toml::from_str(text).map_err(|e| map.toml_error(&e))?;
    lower_can(&map, &raw.device.can)
}

/// Lowers a parsed `[device.can]` table; errors are placed in `map`'s text.
pub(crate) fn lower_can(map: &SourceMap<'_>, raw: &RawCan) -> Result<CanSettings, ConfigError> {
    tau_protocol::validate(raw).map_err(|errors| {
        let first = &errors[0];
        let mut e = map.error(&first.key, first.message.clone());
        if errors.len() > 1 {
            e.message.push_str(&format!(" (and {} more problems)", errors.len() - 1));
        }
        e
    })
}
