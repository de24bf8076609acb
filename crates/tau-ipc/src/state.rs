//! The state payload ([`State`]) published every cycle, the statistics payload ([`Stats`]) published at a
//! lower rate, and the codes they carry (modes, fault causes, flags). Both are `#[repr(C)]`, fixed-size, plain
//! numbers with explicit padding, so a C, C++ or Python reader can map them; `docs/ipc.md` has the layout table,
//! and a test compares it with these definitions field by field.
//!
//! Versioning: the type names carry the layout version (`tau::State.v1`, `tau::Stats.v1`) so a reader built
//! for another layout fails to open the service (iceoryx2 compares type name and size) instead of reading
//! garbage; the first field repeats it ([`STATE_VERSION`]) for readers that do not check names.
//!
//! Not here: building a `State` from the loop's telemetry (`taud`'s `bridge.rs`), the services (`services.rs`).
#![allow(unsafe_code)] // The `ZeroCopySend` derive emits `unsafe impl`; the payloads are plain numbers.

use iceoryx2::prelude::ZeroCopySend;

/// Joints in the payload layout (`tau::State.v1`): a constant of the versioned wire layout, which clients read
/// without linking the robot's model; equal to `tau_kinematics::JOINTS` (checked at compile time in taud's
/// `bridge.rs`).
pub const PAYLOAD_JOINTS: usize = 6;
/// Number of timed phases of a cycle (read, fk, collide, ik, control, write, cycle, wakeup).
pub const PHASES: usize = 8;
/// Names of the phases, in index order (`State::phase_ns`, `Stats::phases`).
pub const PHASE_NAMES: [&str; PHASES] = ["read", "fk", "collide", "ik", "control", "write", "cycle", "wakeup"];

/// Layout version of [`State`] (its first field, and the `.v1` of its type name).
pub const STATE_VERSION: u32 = 1;
/// Layout version of [`Stats`].
pub const STATS_VERSION: u32 = 1;
/// Size of [`State`] in bytes (fixed; checked at compile time and against `docs/ipc.md`).
pub const STATE_BYTES: usize = 528;
/// Size of [`Stats`] in bytes.
pub const STATS_BYTES: usize = 256;

/// Bits of [`State::flags`].
pub mod flags {
    /// A new encoder sample arrived this cycle.
    pub const FRESH: u32 = 1 << 0;
    /// In contact with a virtual wall.
    pub const CONTACT: u32 = 1 << 1;
    /// The previous cycle missed its next deadline.
    pub const OVERRAN: u32 = 1 << 2;
    /// At least one torque was cut by the (soft-started) limits.
    pub const TORQUE_LIMITED: u32 = 1 << 3;
    /// The cycle function (FK → collide → IK → law) ran.
    pub const CYCLE_FN_RAN: u32 = 1 << 4;
    /// The cycle re-armed from the present pose (a `Ready` cycle).
    pub const REARM: u32 = 1 << 5;
}

/// The loop's state after one cycle. SI units; the unit is the last part of each name.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("tau::State.v1")]
pub struct State {
    /// [`STATE_VERSION`].
    pub version: u32,
    /// [`flags`] bits.
    pub flags: u32,
    /// Cycle counter since the daemon started (1 for the first cycle).
    pub cycle: u64,
    /// The cycle's deadline on the daemon's `CLOCK_MONOTONIC` (ns).
    pub t_ns: u64,
    /// Mode code: 0 init, 1 ready, 2 free, 3 contact, 4 fault, 5 safe-stop ([`mode_name`]).
    pub mode: u8,
    /// Fault cause code (0 none; [`fault_name`]) of the latched fault.
    pub fault_cause: u8,
    /// Fault detail (joint index 0..5, or the device error code).
    pub fault_detail: u8,
    /// Forward kinematics status: 0 not run, 1 converged, 2 failed.
    pub fk_status: u8,
    /// The cycle function's own failure code (0 none).
    pub cycle_fn_fault: u8,
    /// Padding, zero.
    pub _pad0: [u8; 3],
    /// The encoder sample's rolling counter.
    pub encoder_counter: u32,
    /// Newton iterations of forward kinematics.
    pub fk_iterations: u32,
    /// Deadline overruns since start (saturating).
    pub overruns: u32,
    /// Padding, zero.
    pub _pad1: u32,
    /// Records the loop could not hand to the publisher (ring full) since start, when this one was published.
    pub ring_dropped: u64,
    /// Measured joint angles (rad).
    pub q_rad: [f64; PAYLOAD_JOINTS],
    /// Joint velocities (rad/s).
    pub qd_rad_per_s: [f64; PAYLOAD_JOINTS],
    /// TCP position (m).
    pub tcp_position_m: [f64; 3],
    /// TCP orientation, roll, pitch, yaw (rad).
    pub tcp_rpy_rad: [f64; 3],
    /// TCP linear velocity (m/s).
    pub tcp_velocity_m_per_s: [f64; 3],
    /// Platform angular velocity (rad/s).
    pub tcp_angular_velocity_rad_per_s: [f64; 3],
    /// Reference TCP position (m).
    pub reference_position_m: [f64; 3],
    /// Reference TCP orientation, roll, pitch, yaw (rad).
    pub reference_rpy_rad: [f64; 3],
    /// Reference joint angles from inverse kinematics (rad).
    pub q_reference_rad: [f64; PAYLOAD_JOINTS],
    /// Torques the control law asked for (N·m).
    pub torque_request_nm: [f64; PAYLOAD_JOINTS],
    /// Torques written to the device after the safety clamp (N·m).
    pub torque_nm: [f64; PAYLOAD_JOINTS],
    /// Soft-start scale of the torque limits (0..=1).
    pub torque_scale: f64,
    /// Penetration into the wall (m, ≥ 0).
    pub penetration_m: f64,
    /// Interaction force estimate on the TCP (N).
    pub force_n: [f64; 3],
    /// Largest forward-kinematics closure residual (m).
    pub fk_residual_m: f64,
    /// Conditioning of the configuration (0 = singular).
    pub condition: f64,
    /// Time per phase this cycle (ns), in [`PHASE_NAMES`] order (`wakeup`: wake-up latency).
    pub phase_ns: [u32; PHASES],
}

const _: () = assert!(core::mem::size_of::<State>() == STATE_BYTES);
const _: () = assert!(core::mem::align_of::<State>() == 8);

/// One phase's timing over a statistics window.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("tau::PhaseSummary.v1")]
pub struct PhaseSummary {
    /// Values in the window.
    pub count: u64,
    /// Median (ns).
    pub p50_ns: u32,
    /// 99th percentile (ns).
    pub p99_ns: u32,
    /// 99.9th percentile (ns).
    pub p999_ns: u32,
    /// Maximum (ns).
    pub max_ns: u32,
}

/// Counters and timing summaries over one statistics window.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("tau::Stats.v1")]
pub struct Stats {
    /// [`STATS_VERSION`].
    pub version: u32,
    /// Padding, zero.
    pub _pad0: u32,
    /// Cycle counter of the last record in the window.
    pub cycle: u64,
    /// States published since start.
    pub published: u64,
    /// Records the loop dropped because the ring was full, since start.
    pub ring_dropped: u64,
    /// States that could not be published (loan or send failed), since start.
    pub publish_failed: u64,
    /// Deadline overruns since start (from the last record).
    pub overruns: u64,
    /// Length of the window (s).
    pub window_s: f64,
    /// Loop rate over the window from the cycle counters (Hz).
    pub rate_hz: f64,
    /// Per-phase timing over the window, in [`PHASE_NAMES`] order.
    pub phases: [PhaseSummary; PHASES],
}

const _: () = assert!(core::mem::size_of::<Stats>() == STATS_BYTES);

impl State {
    /// Whether a [`flags`] bit is set.
    pub fn flag(&self, bit: u32) -> bool {
        self.flags & bit != 0
    }

    /// In contact with a wall.
    pub fn contact(&self) -> bool {
        self.flag(flags::CONTACT)
    }
}

/// Name of a mode code (as the daemon logs it); `None` for an unknown code.
pub fn mode_name(code: u8) -> Option<&'static str> {
    Some(match code {
        0 => "init",
        1 => "ready",
        2 => "free",
        3 => "contact",
        4 => "fault",
        5 => "safe-stop",
        _ => return None,
    })
}

/// Mode code of `fault` (see [`State::mode`]).
pub const MODE_FAULT: u8 = 4;

/// A human description of a fault cause and detail (as the daemon logs it); `None` for an unknown cause.
/// Device error details are shown by number (their names belong to the device layer).
pub fn fault_name(cause: u8, detail: u8) -> Option<String> {
    let joint = u32::from(detail) + 1;
    Some(match cause {
        0 => "none".to_string(),
        1 => "encoder data stale".to_string(),
        2 => format!("implausible encoder jump on joint {joint}"),
        3 => "forward kinematics did not converge".to_string(),
        4 => "TCP outside the workspace".to_string(),
        5 => format!("joint {joint} outside its range"),
        6 => format!("joint {joint} too fast"),
        7 => "TCP too fast".to_string(),
        8 => "repeated deadline overruns".to_string(),
        9 => format!("device error (code {detail})"),
        10 => "a joint angle or torque was not finite".to_string(),
        11 => format!("the cycle function could not compute torques (code {detail})"),
        _ => return None,
    })
}

/// Field table of a payload: (name, offset, size) in declaration order, for the layout test and tools.
pub type Layout = &'static [(&'static str, usize, usize)];

macro_rules! layout {
    ($t:ty; $($f:ident),* $(,)?) => {
        &[$((stringify!($f), core::mem::offset_of!($t, $f), size_of_field(|s: &$t| &s.$f))),*]
    };
}

const fn size_of_field<T, F>(_: fn(&T) -> &F) -> usize {
    core::mem::size_of::<F>()
}

/// [`State`]'s fields.
pub const STATE_LAYOUT: Layout = layout!(State;
    version, flags, cycle, t_ns, mode, fault_cause, fault_detail, fk_status, cycle_fn_fault, _pad0,
    encoder_counter, fk_iterations, overruns, _pad1, ring_dropped, q_rad, qd_rad_per_s, tcp_position_m,
    tcp_rpy_rad, tcp_velocity_m_per_s, tcp_angular_velocity_rad_per_s, reference_position_m, reference_rpy_rad,
    q_reference_rad, torque_request_nm, torque_nm, torque_scale, penetration_m, force_n, fk_residual_m,
    condition, phase_ns);

/// [`Stats`]' fields.
pub const STATS_LAYOUT: Layout =
    layout!(Stats; version, _pad0, cycle, published, ring_dropped, publish_failed, overruns, window_s, rate_hz, phases);

#[cfg(test)]
mod tests {
    use super::*;

    /// The tables cover every byte exactly once, in order (so there is no implicit padding anywhere).
    #[test]
    fn layouts_are_gapless_and_complete() {
        for (layout, size) in [(STATE_LAYOUT, STATE_BYTES), (STATS_LAYOUT, STATS_BYTES)] {
            let mut end = 0;
            for &(name, offset, len) in layout {
                assert_eq!(offset, end, "{name} starts at {offset}, previous field ended at {end}");
                end = offset + len;
            }
            assert_eq!(end, size);
        }
        assert_eq!(core::mem::size_of::<PhaseSummary>() * PHASES, 192);
    }

    #[test]
    fn every_mode_and_cause_code_has_a_name() {
        assert_eq!((0..=5).filter_map(mode_name).count(), 6);
        assert_eq!(mode_name(6), None);
        assert_eq!((0..=11).filter_map(|c| fault_name(c, 0)).count(), 12);
        assert_eq!(fault_name(12, 0), None);
        assert_eq!(fault_name(5, 2).as_deref(), Some("joint 3 outside its range"));
    }
}
