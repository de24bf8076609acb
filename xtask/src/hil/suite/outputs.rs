//! Reading what a test left in its results folder: files, its `exit` status, `taud`'s summary, the driver's
//! report, and the guest harness's `timeouts.txt`.
//!
//! Not here: what the outputs must say (`check_*`), the candump log (`candump`).

use std::path::Path;

pub(super) fn read(path: &Path) -> Result<String, String> {
    std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))
}

pub(super) fn exit_code(dir: &Path) -> Result<i32, String> {
    read(&dir.join("exit"))?.trim().parse().map_err(|e| format!("{}/exit: {e}", dir.display()))
}

/// `taud`'s `--summary-json` of a test and its mode transitions `(cycle, mode)`; an error names the log's tail.
pub(super) fn taud_summary(dir: &Path) -> Result<(serde_json::Value, Vec<(u64, String)>), String> {
    let log = read(&dir.join("taud.log")).unwrap_or_default();
    let tail = log.lines().rev().take(4).collect::<Vec<_>>().join(" | ");
    let text = read(&dir.join("summary.json")).map_err(|e| format!("{e}; taud.log: {tail}"))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| format!("summary.json: {e}"))?;
    let transitions = v["transitions"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|t| Some((t[0].as_u64()?, t[1].as_str()?.to_owned())))
        .collect();
    Ok((v, transitions))
}

/// The driver's `key=value` report.
pub(super) fn report_value<'a>(report: &'a str, key: &str) -> Option<&'a str> {
    report.lines().find_map(|l| l.strip_prefix(key)?.strip_prefix('='))
}

/// The waits of the guest's harness that gave up in a test (its `timeouts.txt`), one line each joined by ` | `;
/// `None` when there were none.
pub(super) fn timeouts(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(dir.join("timeouts.txt")).ok()?;
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    (!lines.is_empty()).then(|| lines.join(" | "))
}
