//! The `[device.can]` configuration: raw serde types (unknown keys rejected) and [`validate`], which lowers them
//! into [`CanSettings`] (a [`Plan`] plus the device's bounds) or the list of every problem with its key path
//! (`device.can.axis[3].counts_per_rev`, elements numbered from 1).
//!
//! The plan is refused when its worst-case bus load is above the budget; the message prints both.
//!
//! Not here: reading files and turning key paths into line numbers (`tau_config::can`), sockets (`tau-can`).

use serde::Deserialize;

use crate::plan::{AXES, AxisScaling, BusKind, Direction, Plan, PlanSpec};

/// Key path of the table.
pub const PREFIX: &str = "device.can";
/// Default worst-case bus-load budget (%).
pub const BUDGET_PCT_DEFAULT: f64 = 70.0;
/// Default bound on frames read per cycle.
pub const FRAMES_PER_READ_DEFAULT: u32 = 64;
/// Default number of consecutive cycles with a failed write tolerated before the device faults.
pub const WRITE_FAILURES_DEFAULT: u32 = 3;
/// Default drive-side watchdog (s): zero torque when no torque frame came for this long.
pub const DRIVE_WATCHDOG_S_DEFAULT: f64 = 0.02;

/// `[device.can]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCan {
    /// Network interface, e.g. `can0` or `vcan0`.
    pub interface: String,
    /// `"classic"` or `"fd"`.
    pub bus: RawBus,
    /// Nominal (arbitration) bit rate (bit/s).
    pub bitrate_bps: u32,
    /// CAN FD data-phase bit rate (bit/s); FD only.
    pub data_bitrate_bps: Option<u32>,
    /// Cycle period (s).
    pub period_s: f64,
    /// Worst-case bus-load budget (%).
    pub bus_load_budget_pct: Option<f64>,
    /// SYNC identifier.
    pub sync_id: u16,
    /// Encoder frame identifiers, joint order.
    pub encoder_ids: Vec<u16>,
    /// Torque frame identifiers, joint order.
    pub torque_ids: Vec<u16>,
    /// Joints per classic frame.
    pub axes_per_frame: Option<u8>,
    /// Encoder field width (bits).
    pub encoder_bits: u8,
    /// Torque field width (bits).
    pub torque_bits: u8,
    /// Bound on frames read per cycle.
    pub frames_per_read_max: Option<u32>,
    /// Consecutive cycles with a failed write before the device faults.
    pub write_failures_max: Option<u32>,
    /// Drive-side watchdog (s).
    pub drive_watchdog_s: Option<f64>,
    /// Six joints.
    pub axis: Vec<RawAxis>,
}

/// `bus = "classic" | "fd"`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RawBus {
    /// Classic CAN.
    Classic,
    /// CAN FD.
    Fd,
}

/// `[[device.can.axis]]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawAxis {
    /// Encoder counts per joint revolution.
    pub counts_per_rev: f64,
    /// The count that reads as zero angle.
    #[serde(default)]
    pub offset_counts: i64,
    /// `1` or `-1`.
    pub direction: i8,
    /// Torque units per N·m on the wire.
    pub torque_units_per_nm: f64,
}

/// A file holding only `[device.can]` (e.g. `config/can-classic.toml`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCanFile {
    /// `[device]`.
    pub device: RawCanDevice,
}

/// `[device]` of such a file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCanDevice {
    /// `[device.can]`.
    pub can: RawCan,
}

/// The validated `[device.can]`.
#[derive(Clone, Debug, PartialEq)]
pub struct CanSettings {
    /// Network interface.
    pub interface: String,
    /// The frame plan.
    pub plan: Plan,
    /// Worst-case bus-load budget (fraction of the bus, 0..1).
    pub bus_load_budget: f64,
    /// Bound on frames read per cycle.
    pub frames_per_read_max: u32,
    /// Consecutive cycles with a failed write before the device faults.
    pub write_failures_max: u32,
    /// Drive-side watchdog (s).
    pub drive_watchdog_s: f64,
}

/// One rejected key.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct KeyError {
    /// Dotted key path with 1-based indices, e.g. `device.can.encoder_ids[2]`.
    pub key: String,
    /// What is wrong and how to fix it.
    pub message: String,
}

/// Lowers `[device.can]` into settings, or every problem found (at least one).
pub fn validate(raw: &RawCan) -> Result<CanSettings, Vec<KeyError>> {
    let mut errors = Vec::new();
    let mut bad = |key: &str, message: String| errors.push(KeyError { key: format!("{PREFIX}.{key}"), message });
    let bus = match raw.bus {
        RawBus::Classic => BusKind::Classic,
        RawBus::Fd => BusKind::Fd,
    };
    if raw.interface.is_empty() || raw.interface.len() > 15 {
        bad("interface", format!("`{}` is not an interface name (1 to 15 characters, e.g. can0)", raw.interface));
    }
    let data_bitrate_bps = match (bus, raw.data_bitrate_bps) {
        (BusKind::Classic, Some(_)) => {
            bad("data_bitrate_bps", "is for CAN FD only; remove it or set bus = \"fd\"".into());
            raw.bitrate_bps
        }
        (BusKind::Classic, None) => raw.bitrate_bps,
        (BusKind::Fd, Some(d)) => d,
        (BusKind::Fd, None) => {
            bad("data_bitrate_bps", "is required for bus = \"fd\" (e.g. 5000000)".into());
            raw.bitrate_bps
        }
    };
    if !(10_000..=1_000_000).contains(&raw.bitrate_bps) {
        bad("bitrate_bps", format!("{} bit/s is outside 10000..=1000000 (ISO 11898 nominal rates)", raw.bitrate_bps));
    }
    if bus == BusKind::Fd && data_bitrate_bps > 12_000_000 {
        bad("data_bitrate_bps", format!("{data_bitrate_bps} bit/s is above 12000000"));
    }
    let axes_per_frame = match (bus, raw.axes_per_frame) {
        (BusKind::Fd, Some(_)) => {
            bad("axes_per_frame", "is for classic CAN only (FD carries the six joints in one frame); remove it".into());
            6
        }
        (BusKind::Fd, None) => 6,
        (BusKind::Classic, n) => n.unwrap_or(3),
    };
    let budget_pct = raw.bus_load_budget_pct.unwrap_or(BUDGET_PCT_DEFAULT);
    if !(budget_pct > 0.0 && budget_pct <= 100.0) {
        bad("bus_load_budget_pct", format!("{budget_pct} % is outside (0, 100]"));
    }
    let frames_per_read_max = raw.frames_per_read_max.unwrap_or(FRAMES_PER_READ_DEFAULT);
    if !(1..=4096).contains(&frames_per_read_max) {
        bad("frames_per_read_max", format!("{frames_per_read_max} is outside 1..=4096"));
    }
    let write_failures_max = raw.write_failures_max.unwrap_or(WRITE_FAILURES_DEFAULT);
    if write_failures_max > 1000 {
        bad("write_failures_max", format!("{write_failures_max} is above 1000 cycles"));
    }
    let drive_watchdog_s = raw.drive_watchdog_s.unwrap_or(DRIVE_WATCHDOG_S_DEFAULT);
    if !(drive_watchdog_s > raw.period_s && drive_watchdog_s <= 1.0) {
        bad(
            "drive_watchdog_s",
            format!("{drive_watchdog_s} s must be longer than one period ({} s) and at most 1 s", raw.period_s),
        );
    }
    if raw.axis.len() != AXES {
        bad("axis", format!("{} [[device.can.axis]] tables given; the TAU has 6 joints: give 6", raw.axis.len()));
    }
    let mut axes = [AxisScaling {
        counts_per_rev: 1.0,
        offset_counts: 0,
        direction: Direction::Forward,
        torque_units_per_nm: 1.0,
    }; AXES];
    for (j, a) in raw.axis.iter().take(AXES).enumerate() {
        let direction = match a.direction {
            1 => Direction::Forward,
            -1 => Direction::Reverse,
            d => {
                bad(&format!("axis[{}].direction", j + 1), format!("{d} is neither 1 nor -1"));
                Direction::Forward
            }
        };
        axes[j] = AxisScaling {
            counts_per_rev: a.counts_per_rev,
            offset_counts: a.offset_counts,
            direction,
            torque_units_per_nm: a.torque_units_per_nm,
        };
    }
    if !errors.is_empty() {
        return Err(errors);
    }
    let spec = PlanSpec {
        bus,
        nominal_bitrate_bps: raw.bitrate_bps,
        data_bitrate_bps,
        period_s: raw.period_s,
        sync_id: raw.sync_id,
        encoder_ids: raw.encoder_ids.clone(),
        torque_ids: raw.torque_ids.clone(),
        axes_per_frame,
        encoder_bits: raw.encoder_bits,
        torque_bits: raw.torque_bits,
        axes,
    };
    let plan = Plan::new(spec).map_err(|e| {
        let key = match (e.field.split_once('.'), e.index) {
            (Some((list, field)), Some(i)) => format!("{list}[{}].{field}", i + 1),
            (_, Some(i)) => format!("{}[{}]", e.field, i + 1),
            (_, None) => e.field.to_string(),
        };
        vec![KeyError { key: format!("{PREFIX}.{key}"), message: e.message }]
    })?;
    let load = plan.bus_load();
    let budget = budget_pct / 100.0;
    if load.fraction() > budget {
        return Err(vec![KeyError {
            key: format!("{PREFIX}.bus_load_budget_pct"),
            message: format!(
                "the plan's worst-case bus load is {:.1} % ({} frames, {:.1} µs per {:.0} µs cycle), above the budget of \
                 {budget_pct} %: pack more joints per frame, use narrower fields, a faster bus or CAN FD, or a longer period",
                load.fraction() * 100.0,
                load.frames_per_cycle(),
                load.cycle_time_s * 1e6,
                load.period_s * 1e6,
            ),
        }]);
    }
    Ok(CanSettings {
        interface: raw.interface.clone(),
        plan,
        bus_load_budget: budget,
        frames_per_read_max,
        write_failures_max,
        drive_watchdog_s,
    })
}
