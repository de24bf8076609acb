//! The configuration hash of a recording's header ([`config_hash`]): FNV-1a 64 over every file the cycle is built
//! from — the configuration, the gain file and the simulated device's scenario ([`hashed_files`]). The recorder
//! (`taud --record`) writes it, `tau replay` compares it, both through here.
//!
//! Not here: the file format and the hash function (`tau-record`), the recorder (`taud`).

use std::path::PathBuf;

use tau_config::DeviceSettings;
use tau_record::{FNV_OFFSET, fnv1a_from};

use crate::config::DaemonConfig;

/// A file the configuration hash covers could not be read.
#[derive(Debug, thiserror::Error)]
#[error("--record: cannot read {path} for the configuration hash: {source}")]
pub struct HashError {
    /// The file.
    pub path: PathBuf,
    /// Why.
    pub source: std::io::Error,
}

/// The files the cycle is built from, in a fixed order: the configuration, the gain file, the scenario.
pub fn hashed_files(cfg: &DaemonConfig) -> Vec<PathBuf> {
    let mut files = vec![cfg.tau.source.clone(), cfg.tau.gain_file()];
    if let DeviceSettings::Sim(sim) = &cfg.tau.daemon.device
        && let Some(s) = &sim.scenario
    {
        files.push(s.clone());
    }
    files
}

/// FNV-1a 64 over the bytes of [`hashed_files`] (each preceded by its length, so no two sets collide by
/// concatenation).
///
/// # Errors
/// A file that cannot be read.
pub fn config_hash(cfg: &DaemonConfig) -> Result<u64, HashError> {
    let mut h = FNV_OFFSET;
    for path in hashed_files(cfg) {
        let bytes = std::fs::read(&path).map_err(|source| HashError { path: path.clone(), source })?;
        h = fnv1a_from(h, &(bytes.len() as u64).to_le_bytes());
        h = fnv1a_from(h, &bytes);
    }
    Ok(h)
}
