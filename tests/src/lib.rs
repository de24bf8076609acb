//! Helpers for the end-to-end tests in `tests/tests/`: locating and running the workspace's binaries.
//!
//! `layering`: the crate graph's rules and their checker (the test is `tests/tests/layering.rs`).
//!
//! Not here: unit tests of a crate's internals (they live beside the crate).

pub mod layering;

use std::path::PathBuf;
use std::process::{Command, Output};

/// Path of a binary built from this workspace (`cargo build` puts it next to the test executables).
pub fn binary(name: &str) -> PathBuf {
    let mut dir = std::env::current_exe().expect("test executable path");
    dir.pop();
    if dir.ends_with("deps") {
        dir.pop();
    }
    dir.join(name)
}

/// Runs a workspace binary with `args` and returns its output.
pub fn run(name: &str, args: &[&str]) -> Output {
    Command::new(binary(name))
        .args(args)
        .current_dir(workspace_root())
        .output()
        .unwrap_or_else(|e| panic!("cannot run {name}: {e} (was it built? `cargo build --workspace`)"))
}

/// The repository root.
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ has a parent").to_path_buf()
}

/// Parses a command's stdout as one JSON document.
pub fn json_stdout(out: &Output) -> serde_json::Value {
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("stdout is not JSON ({e}): {text}"))
}
