//! The TAU configuration: `config/tau.toml` is read as raw TOML (unknown keys rejected), then validated into
//! domain types. Every rejection is a [`ConfigError`] naming the file, line, column and key, and what is allowed.
//!
//! Not here: defaults of the physics (they live with the models, e.g. `tau_kinematics::Geometry::g0`); the file
//! documents every key.

mod error;
mod lower;
pub mod raw;

use std::path::{Path, PathBuf};

pub use error::ConfigError;
use tau_kinematics::Kinematics;

/// The default configuration file, relative to the repository root (or the working directory).
pub const DEFAULT_PATH: &str = "config/tau.toml";

/// A validated configuration.
#[derive(Clone, Debug)]
pub struct Config {
    /// Where it was read from.
    pub source: PathBuf,
    /// The validated kinematic model (geometry, workspace, solver settings).
    pub kinematics: Kinematics,
}

impl Config {
    /// Reads and validates a configuration file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.to_path_buf(),
            position: None,
            key: String::new(),
            message: format!("cannot read the file: {e}"),
        })?;
        Config::parse(&text, path)
    }

    /// Validates configuration text; `name` is used in error messages as the file.
    pub fn parse(text: &str, name: &Path) -> Result<Config, ConfigError> {
        let map = error::SourceMap::new(name, text);
        let raw: raw::RawConfig = toml::from_str(text).map_err(|e| map.toml_error(&e))?;
        let kinematics = lower::lower(&map, &raw)?;
        Ok(Config { source: name.to_path_buf(), kinematics })
    }
}
