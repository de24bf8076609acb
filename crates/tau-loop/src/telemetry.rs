//! [`Telemetry`]: everything one cycle knows, as one fixed-size `#[repr(C)]` `Copy` value. The loop fills it
//! each cycle and hands a copy to the non-real-time side through the SPSC ring; the IPC state published to
//! monitors is built from it.
//!
//! **Plug-in point.** The fields marked *(cycle function)* are written by the caller-supplied cycle function
//! ([`crate::CycleFn`]) — FK, collision, IK and the control law when they are wired (`tau-kinematics`,
//! `tau-haptics`, `tau-law`). The loop reads back `fk_status`, `tcp_position_m`, `tcp_velocity_m_per_s` and
//! `contact` for its detectors and its mode; everything else is telemetry.
//!
//! Not here: the iceoryx2 payload type (`tau-ipc`; it can embed this struct: every field is a plain number).

use crate::Phase;
use tau_device::JOINTS;

/// What forward kinematics reported this cycle (written by the cycle function).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(u8)]
pub enum FkStatus {
    /// The cycle function did not compute FK (the TCP fields are not meaningful; no workspace check).
    #[default]
    NotRun = 0,
    /// FK converged; the TCP fields are valid and are checked against the workspace and the speed limit.
    Converged = 1,
    /// FK did not converge (or refused the configuration): a fault.
    Failed = 2,
}

/// One cycle, all of it. Plain numbers only (`#[repr(C)]`, no pointers), 8-byte aligned, fixed size.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct Telemetry {
    /// Cycle counter since start (1 for the first cycle).
    pub cycle: u64,
    /// The cycle's deadline on the loop's monotonic clock (ns).
    pub t_ns: u64,
    /// The encoder sample's rolling counter.
    pub encoder_counter: u32,
    /// [`crate::Mode::code`] at the end of the cycle.
    pub mode: u8,
    /// [`crate::FaultCause::code`] cause (0 = none) of the latched fault.
    pub fault: u8,
    /// [`crate::FaultCause::code`] detail (joint index, device error code).
    pub fault_detail: u8,
    /// [`FkStatus`] as written by the cycle function *(cycle function)*.
    pub fk_status: FkStatus,
    /// A new encoder sample arrived this cycle.
    pub fresh: bool,
    /// The cycle function must take the present pose as reference and reset its integrator (bumpless
    /// (re-)arming); set in every `Ready` cycle.
    pub rearm: bool,
    /// In contact with a virtual wall *(cycle function)*.
    pub contact: bool,
    /// The previous cycle missed its next deadline.
    pub overran: bool,
    /// At least one torque was cut by the (soft-started) limits this cycle.
    pub torque_limited: bool,
    /// The cycle function ran this cycle (`Ready`, `Free`, `Contact` without a fault found before it).
    pub cycle_fn_ran: bool,
    /// Non-zero: the cycle function could not compute torques, with its own code (a `CycleFn` fault)
    /// *(cycle function)*.
    pub cycle_fn_fault: u8,
    /// Padding, always zero.
    pub _pad: [u8; 1],
    /// Newton iterations of FK *(cycle function)*.
    pub fk_iterations: u32,
    /// Deadline overruns since start (saturating).
    pub overruns: u32,
    /// Joint angles (rad).
    pub q_rad: [f64; JOINTS],
    /// Joint velocities from encoder differences (rad/s).
    pub qd_rad_per_s: [f64; JOINTS],
    /// TCP position (m) *(cycle function)*.
    pub tcp_position_m: [f64; 3],
    /// TCP orientation as roll, pitch, yaw (rad) *(cycle function)*.
    pub tcp_rpy_rad: [f64; 3],
    /// TCP linear velocity (m/s) *(cycle function)*.
    pub tcp_velocity_m_per_s: [f64; 3],
    /// Platform angular velocity (rad/s) *(cycle function)*.
    pub tcp_angular_velocity_rad_per_s: [f64; 3],
    /// Reference TCP position (m) *(cycle function)*.
    pub reference_position_m: [f64; 3],
    /// Reference TCP orientation as roll, pitch, yaw (rad) *(cycle function)*.
    pub reference_rpy_rad: [f64; 3],
    /// Reference joint angles from IK (rad) *(cycle function)*.
    pub q_reference_rad: [f64; JOINTS],
    /// Torques the cycle function asked for (N·m).
    pub torque_request_nm: [f64; JOINTS],
    /// Torques written to the device after the safety clamp (N·m); zero outside `Free`/`Contact`.
    pub torque_nm: [f64; JOINTS],
    /// Soft-start scale of the torque limits, 0..=1. When the cycle function runs it holds the scale the loop
    /// will apply this cycle (so a law can scale its own limits and anti-windup alike); afterwards the scale
    /// applied (0 outside `Free`/`Contact`).
    pub torque_scale: f64,
    /// Penetration into the wall (m, ≥ 0) *(cycle function)*.
    pub penetration_m: f64,
    /// Rendered contact force on the TCP (N) *(cycle function)*.
    pub force_n: [f64; 3],
    /// Largest FK closure residual (m) *(cycle function)*.
    pub fk_residual_m: f64,
    /// Conditioning of the configuration (e.g. the smaller singularity ratio, 0 = singular) *(cycle function)*.
    pub condition: f64,
    /// Time spent per phase this cycle (ns), indexed by [`Phase`] (`Phase::Wakeup`: wake-up latency).
    pub phase_ns: [u32; Phase::COUNT],
}

/// Size of [`Telemetry`] in bytes (checked at compile time; the IPC payload relies on it).
pub const TELEMETRY_BYTES: usize = 512;
const _: () = assert!(std::mem::size_of::<Telemetry>() == TELEMETRY_BYTES);
const _: () = assert!(std::mem::align_of::<Telemetry>() == 8);
