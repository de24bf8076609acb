//! The hook for `[device.can]`: reads a file holding that table (`config/can-classic.toml`,
//! `config/can-fd.toml`), parses it with `tau-protocol`'s raw types and lowers it with [`tau_protocol::validate`],
//! placing every error at its file, line, column and key like the rest of the configuration.
//!
//! Not here: the schema and the checks (`tau_protocol::config`), the daemon's `[device]` selection.

use std::path::Path;

use tau_protocol::CanSettings;
use tau_protocol::config::RawCanFile;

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

/// Validates `[device.can]` text; `name` is the file in messages. The first problem is returned.
pub fn parse_can(text: &str, name: &Path) -> Result<CanSettings, ConfigError> {
    let map = SourceMap::new(name, text);
    let raw: RawCanFile = toml::from_str(text).map_err(|e| map.toml_error(&e))?;
    tau_protocol::validate(&raw.device.can).map_err(|errors| {
        let first = &errors[0];
        let mut e = map.error(&first.key, first.message.clone());
        if errors.len() > 1 {
            e.message.push_str(&format!(" (and {} more problems)", errors.len() - 1));
        }
        e
    })
}
