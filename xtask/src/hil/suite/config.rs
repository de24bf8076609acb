//! The configurations the guest's `taud` and drives run with, written under `target/hil-config/` before the
//! boot: the shipped CAN configurations with the guest's edits (`vcan0`, armed by itself, degraded real time
//! allowed, the guest's drive watchdog), `taud-stale`'s at the guest period with gains designed for it, and
//! `taud-wall`'s with the wall scenario's walls.
//!
//! Not here: what runs with them (`table`, `guest/tests.sh`), the checks (`check_*`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

use super::table::{GUEST_WATCHDOG_S, TAUD_GUEST_PERIOD_S, WALL_SCENARIO};
use super::tau_binary;

/// The daemon's configuration in `taud-stale`, relative to the workspace root (written by [`write_taud_config`]).
pub(super) const TAUD_CONFIG: &str = "target/hil-config/taud-classic.toml";
/// `taud-wall`'s configuration (classic plan), relative to the workspace root (written by
/// [`write_taud_wall_config`]); also that of the `taud` fault, watchdog and flood tests.
pub(super) const TAUD_WALL_CONFIG: &str = "target/hil-config/taud-wall.toml";
/// `taud-wall-fd`'s configuration (the FD plan).
pub(super) const TAUD_WALL_FD_CONFIG: &str = "target/hil-config/taud-wall-fd.toml";

/// `config/can-classic.toml` for the guest: `vcan0`, the guest period with gains designed for it (`tau design`;
/// the gain file's hash covers the period), armed by itself, degraded real time allowed, the guest's drive
/// watchdog.
pub(super) fn write_taud_config(root: &Path) -> Result<PathBuf> {
    let path = root.join(TAUD_CONFIG);
    let gains = path.with_file_name("gains.json");
    let period = format!("period_s = {TAUD_GUEST_PERIOD_S} ");
    let text = guest_can_config(
        root,
        "config/can-classic.toml",
        &[
            ("period_s = 0.001 ", period.clone()),
            ("period_s = 0.001 ", period),
            ("gain_file = \"gains.json\"", format!("gain_file = {:?}", gains.display().to_string())),
        ],
    )?;
    write_file(&path, &text)?;
    // The gains for the guest period (the gain file's hash covers the period): `tau design`, well under a second.
    let o = Command::new(tau_binary(root))
        .args(["design", "--config"])
        .arg(&path)
        .arg("--out")
        .arg(&gains)
        .output()
        .context("running tau design")?;
    if !o.status.success() {
        bail!("tau design for the guest period failed: {}", String::from_utf8_lossy(&o.stderr));
    }
    Ok(path)
}

/// `source` (a CAN configuration, relative to the root) with the edits every guest copy needs (`vcan0`, degraded
/// real time allowed, armed by itself, the guest's drive watchdog, no soft start) and then `edits`, each `(text, replacement)`
/// replacing its first match.
fn guest_can_config(root: &Path, source: &str, edits: &[(&str, String)]) -> Result<String> {
    let mut text = std::fs::read_to_string(root.join(source)).with_context(|| source.to_owned())?;
    let common = [
        ("interface = \"can0\"", "interface = \"vcan0\"".to_owned()),
        ("\nrequired = true ", "\nrequired = false ".to_owned()),
        ("\nauto_arm = false ", "\nauto_arm = true ".to_owned()),
        ("drive_watchdog_s = 0.02 ", format!("drive_watchdog_s = {GUEST_WATCHDOG_S} ")),
        // The shipped rigs soft-start for 1 s; the guest's simulated drives start at rest, held, and its tests
        // measure from the first armed cycles, as they did before the rigs' soft start was turned on.
        ("\nsoft_start_s = 1.0 ", "\nsoft_start_s = 0.0 ".to_owned()),
        // auto_arm waits until the device has been still for still_cycles (the simulated drives hold the tool
        // until the first torque): 20 cycles, not the rigs' 200, which under time dilation 200 would be 40 s of
        // wall clock before the first armed cycle.
        ("\nstill_cycles = 200 ", "\nstill_cycles = 20 ".to_owned()),
    ];
    for (from, to) in common.iter().chain(edits) {
        if !text.contains(from) {
            bail!("{source}: `{from}` not found for the guest's copy");
        }
        text = text.replacen(from, to, 1);
    }
    Ok(text)
}

fn write_file(path: &Path, text: &str) -> Result<()> {
    std::fs::create_dir_all(path.parent().unwrap_or(Path::new(".")))?;
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// `source` (`config/can-classic.toml` or `config/can-fd.toml`) for `taud-wall` at `dest`: the guest's edits, the
/// shipped period (1 ms) and gains (`config/gains.json`), and the walls of [`WALL_SCENARIO`] as `[[wall]]` tables
/// (the CAN device has no scenario: its hand is in the simulated drives).
pub(super) fn write_taud_wall_config(root: &Path, source: &str, dest: &str) -> Result<PathBuf> {
    let gains = root.join("config/gains.json");
    let mut text = guest_can_config(
        root,
        source,
        &[("gain_file = \"gains.json\"", format!("gain_file = {:?}", gains.display().to_string()))],
    )?;
    text.push_str(&scenario_walls(root)?);
    let path = root.join(dest);
    write_file(&path, &text)?;
    Ok(path)
}

/// The `[[wall]]` tables of [`WALL_SCENARIO`], as the daemon's configuration spells them.
fn scenario_walls(root: &Path) -> Result<String> {
    let path = root.join(WALL_SCENARIO);
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let v: toml::Table = text.parse().with_context(|| format!("{}: not TOML", path.display()))?;
    let walls = v.get("wall").and_then(|w| w.as_array()).filter(|w| !w.is_empty());
    let Some(walls) = walls else { bail!("{}: no [[wall]] table: taud-wall needs a wall", path.display()) };
    let mut out = format!("\n# The walls of {WALL_SCENARIO} (written by cargo xtask hil).\n");
    for (i, w) in walls.iter().enumerate() {
        let (Some(p), Some(n)) = (w.get("point_offset_m"), w.get("normal")) else {
            bail!("{}: [[wall]] {}: needs point_offset_m and normal", path.display(), i + 1);
        };
        let _ = write!(out, "[[wall]]\npoint_offset_m = {p}\nnormal = {n}\n");
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::super::table::TAUD_WALL_DILATION;
    use super::super::workspace_root;
    use super::*;

    #[test]
    fn the_wall_config_is_the_guests_with_the_scenarios_wall_and_the_shipped_gains() {
        let root = workspace_root();
        let walls = scenario_walls(&root).unwrap();
        assert!(walls.contains("[[wall]]\npoint_offset_m = [-0.01, 0.0, 0.0]\nnormal = [1.0, 0.0, 0.0]\n"), "{walls}");
        let text = guest_can_config(&root, "config/can-fd.toml", &[]).unwrap();
        assert!(text.contains("interface = \"vcan0\"") && text.contains("\nauto_arm = true "));
        assert!(text.contains("\nsoft_start_s = 0.0 "), "the guest's copy starts without a soft start");
        assert!(text.contains("\nstill_cycles = 20 "), "the guest's copy arms after 20 still cycles");
        assert!(text.contains(&format!("drive_watchdog_s = {GUEST_WATCHDOG_S} ")));
        let e = guest_can_config(&root, "config/can-classic.toml", &[("no such line", String::new())])
            .unwrap_err()
            .to_string();
        assert!(e.contains("config/can-classic.toml: `no such line` not found"), "{e}");
        // The drives' watchdog must outlast the dilated period, or they would zero the torque between frames.
        assert!(GUEST_WATCHDOG_S > 2.0 * f64::from(TAUD_WALL_DILATION) * 1e-3);
    }
}
