//! The safety state machine: a closed [`Mode`] enum, the [`Event`]s that move it, and one pure
//! [`transition`] function. Every (mode, event) pair is in the table test below.
//!
//! ```text
//!  Init ──DeviceReady──► Ready ──Arm──► Free ◄──ContactLeft── Contact
//!   ▲                       ▲            └──ContactEntered──►─┘
//!   │                       └──Disarm── Free | Contact (output off: torque zero, bumpless re-arm)
//!   └──ClearRequested{still}── Fault(cause) ◄──FaultDetected── Init | Ready | Free | Contact
//!  every mode ──ShutdownRequested──► SafeStop (terminal)
//! ```
//!
//! Not here: when events happen (the detectors in `detect.rs`, the cycle in `loop_core.rs`); what each mode does
//! with the torque (`loop_core.rs`: zero except in `Free` and `Contact`).

use std::fmt;

use tau_device::DeviceError;

/// Why the loop went to [`Mode::Fault`]. The first cause is latched until the fault is cleared.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultCause {
    /// The encoder counter did not advance for more than `stale_cycles_max` cycles.
    StaleEncoder,
    /// A joint angle changed by more than `encoder_jump_rad_max` per cycle; `joint` is 0-based.
    EncoderJump {
        /// 0-based joint index.
        joint: u8,
    },
    /// Forward kinematics did not converge (reported by the cycle function).
    FkNotConverged,
    /// The TCP left the workspace box by more than the margin.
    OutsideWorkspace,
    /// A joint angle is outside its configured range; `joint` is 0-based.
    JointLimit {
        /// 0-based joint index.
        joint: u8,
    },
    /// A joint velocity is above its limit; `joint` is 0-based.
    JointVelocity {
        /// 0-based joint index.
        joint: u8,
    },
    /// The TCP's linear speed is above its limit.
    TcpVelocity,
    /// `overruns_max` deadline overruns within `overrun_window_cycles`.
    Overruns,
    /// The device reported an error.
    Device(DeviceError),
    /// A joint angle from the device or a torque from the cycle function was NaN or infinite.
    NonFinite,
    /// The cycle function could not compute torques (e.g. gravity compensation or the control law refused);
    /// `code` is its own, from [`crate::Telemetry::cycle_fn_fault`].
    CycleFn {
        /// The cycle function's fault code (non-zero).
        code: u8,
    },
}

impl FaultCause {
    /// Every variant with a representative payload, for exhaustive tests.
    pub const ALL: [FaultCause; 11] = [
        FaultCause::StaleEncoder,
        FaultCause::EncoderJump { joint: 2 },
        FaultCause::FkNotConverged,
        FaultCause::OutsideWorkspace,
        FaultCause::JointLimit { joint: 4 },
        FaultCause::JointVelocity { joint: 1 },
        FaultCause::TcpVelocity,
        FaultCause::Overruns,
        FaultCause::Device(DeviceError::BusOff),
        FaultCause::NonFinite,
        FaultCause::CycleFn { code: 3 },
    ];

    /// Telemetry code: (cause 1..=11, detail: the joint, the device error code or the cycle function's code).
    pub fn code(self) -> (u8, u8) {
        match self {
            FaultCause::StaleEncoder => (1, 0),
            FaultCause::EncoderJump { joint } => (2, joint),
            FaultCause::FkNotConverged => (3, 0),
            FaultCause::OutsideWorkspace => (4, 0),
            FaultCause::JointLimit { joint } => (5, joint),
            FaultCause::JointVelocity { joint } => (6, joint),
            FaultCause::TcpVelocity => (7, 0),
            FaultCause::Overruns => (8, 0),
            FaultCause::Device(e) => (9, e.code()),
            FaultCause::NonFinite => (10, 0),
            FaultCause::CycleFn { code } => (11, code),
        }
    }

    /// Inverse of [`FaultCause::code`].
    pub fn from_code(cause: u8, detail: u8) -> Option<FaultCause> {
        let c = match cause {
            1 => FaultCause::StaleEncoder,
            2 => FaultCause::EncoderJump { joint: detail },
            3 => FaultCause::FkNotConverged,
            4 => FaultCause::OutsideWorkspace,
            5 => FaultCause::JointLimit { joint: detail },
            6 => FaultCause::JointVelocity { joint: detail },
            7 => FaultCause::TcpVelocity,
            8 => FaultCause::Overruns,
            9 => FaultCause::Device(DeviceError::from_code(detail)?),
            10 => FaultCause::NonFinite,
            11 if detail != 0 => FaultCause::CycleFn { code: detail },
            _ => return None,
        };
        (c.code() == (cause, detail)).then_some(c)
    }
}

impl fmt::Display for FaultCause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            FaultCause::StaleEncoder => f.write_str("encoder data stale"),
            FaultCause::EncoderJump { joint } => write!(f, "implausible encoder jump on joint {}", joint + 1),
            FaultCause::FkNotConverged => f.write_str("forward kinematics did not converge"),
            FaultCause::OutsideWorkspace => f.write_str("TCP outside the workspace"),
            FaultCause::JointLimit { joint } => write!(f, "joint {} outside its range", joint + 1),
            FaultCause::JointVelocity { joint } => write!(f, "joint {} too fast", joint + 1),
            FaultCause::TcpVelocity => f.write_str("TCP too fast"),
            FaultCause::Overruns => f.write_str("repeated deadline overruns"),
            FaultCause::Device(e) => write!(f, "device error: {e}"),
            FaultCause::NonFinite => f.write_str("a joint angle or torque was not finite"),
            FaultCause::CycleFn { code } => write!(f, "the cycle function could not compute torques (code {code})"),
        }
    }
}

/// The loop's mode. Torque is applied only in `Free` and `Contact`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Started, device being enabled, waiting for a first fresh sample. Zero torque.
    Init,
    /// Device enabled and healthy; the cycle function runs with `rearm` set (it takes the present pose as
    /// reference and resets its integrator) and its torque is discarded. Waits for `Arm`.
    Ready,
    /// Torque applied, no contact with a virtual wall.
    Free,
    /// Torque applied, in contact with a virtual wall.
    Contact,
    /// A fault was detected: zero torque, device disabled, until cleared (with a still device) or stopped.
    Fault(FaultCause),
    /// Shut down: zero torque, device disabled. Terminal.
    SafeStop,
}

impl Mode {
    /// Telemetry code of the mode alone (0..=5).
    pub fn code(self) -> u8 {
        match self {
            Mode::Init => 0,
            Mode::Ready => 1,
            Mode::Free => 2,
            Mode::Contact => 3,
            Mode::Fault(_) => 4,
            Mode::SafeStop => 5,
        }
    }

    /// The mode's name, as in `STATUS=` and the logs.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Init => "init",
            Mode::Ready => "ready",
            Mode::Free => "free",
            Mode::Contact => "contact",
            Mode::Fault(_) => "fault",
            Mode::SafeStop => "safe-stop",
        }
    }

    /// Whether torque is applied in this mode.
    pub fn applies_torque(self) -> bool {
        matches!(self, Mode::Free | Mode::Contact)
    }

    /// Rebuilds a mode from its code and the fault code (see [`FaultCause::code`]).
    pub fn from_codes(mode: u8, fault: (u8, u8)) -> Option<Mode> {
        Some(match mode {
            0 => Mode::Init,
            1 => Mode::Ready,
            2 => Mode::Free,
            3 => Mode::Contact,
            4 => Mode::Fault(FaultCause::from_code(fault.0, fault.1)?),
            5 => Mode::SafeStop,
            _ => return None,
        })
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Mode::Fault(c) => write!(f, "fault ({c})"),
            m => f.write_str(m.name()),
        }
    }
}

/// What can happen to the loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Event {
    /// The device is enabled and a fresh, plausible sample arrived.
    DeviceReady,
    /// Take control: an explicit command, or automatic when configured (`safety.auto_arm`).
    Arm,
    /// The cycle function reports contact with a virtual wall.
    ContactEntered,
    /// The cycle function reports that contact ended.
    ContactLeft,
    /// Output off (an explicit command): back to `Ready`, torque zero; the next `Arm` starts bumplessly from the
    /// present pose (every `Ready` cycle re-arms the cycle function).
    Disarm,
    /// A detector fired.
    FaultDetected(FaultCause),
    /// The operator asks to clear a fault; `device_still` says whether the joints were still long enough.
    ClearRequested {
        /// All joint speeds below `still_rad_per_s_max` for `still_cycles` cycles.
        device_still: bool,
    },
    /// SIGINT/SIGTERM or an explicit stop.
    ShutdownRequested,
}

/// The one transition function. Pure; events that do not apply to a mode leave it unchanged.
pub fn transition(mode: Mode, event: Event) -> Mode {
    use Event as E;
    use Mode as M;
    match (mode, event) {
        (M::SafeStop, _) => M::SafeStop,
        (_, E::ShutdownRequested) => M::SafeStop,
        // The first cause is latched.
        (M::Fault(cause), E::FaultDetected(_)) => M::Fault(cause),
        (M::Init | M::Ready | M::Free | M::Contact, E::FaultDetected(cause)) => M::Fault(cause),
        (M::Fault(_), E::ClearRequested { device_still: true }) => M::Init,
        (M::Fault(cause), E::ClearRequested { device_still: false }) => M::Fault(cause),
        (M::Init, E::DeviceReady) => M::Ready,
        (M::Ready, E::Arm) => M::Free,
        (M::Free, E::ContactEntered) => M::Contact,
        (M::Contact, E::ContactLeft) => M::Free,
        (M::Free | M::Contact, E::Disarm) => M::Ready,
        (
            m @ (M::Init | M::Ready | M::Free | M::Contact | M::Fault(_)),
            E::DeviceReady | E::Arm | E::ContactEntered | E::ContactLeft | E::ClearRequested { .. } | E::Disarm,
        ) => m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Expected result of one (mode, event) pair.
    #[derive(Clone, Copy, Debug)]
    enum To {
        /// The mode stays.
        Same,
        /// Fault with the event's cause.
        FaultOfEvent,
        /// A fixed mode.
        M(Mode),
    }
    use To::*;

    /// Column of an event in [`TABLE`].
    fn column(event: Event) -> usize {
        match event {
            Event::DeviceReady => 0,
            Event::Arm => 1,
            Event::ContactEntered => 2,
            Event::ContactLeft => 3,
            Event::FaultDetected(_) => 4,
            Event::ClearRequested { device_still: true } => 5,
            Event::ClearRequested { device_still: false } => 6,
            Event::ShutdownRequested => 7,
            Event::Disarm => 8,
        }
    }

    const STOP: To = M(Mode::SafeStop);

    /// The table: one row per mode, one column per event. The `fault` row applies to every latched cause,
    /// the fault column to every detected cause.
    #[rustfmt::skip]
    const TABLE: [(&str, [To; 9]); 6] = [
        //            DeviceReady     Arm             ContactEntered     ContactLeft     FaultDetected Clear{still}   Clear{moving} Shutdown Disarm
        ("init",      [M(Mode::Ready), Same,           Same,              Same,           FaultOfEvent, Same,          Same,         STOP,    Same]),
        ("ready",     [Same,           M(Mode::Free),  Same,              Same,           FaultOfEvent, Same,          Same,         STOP,    Same]),
        ("free",      [Same,           Same,           M(Mode::Contact),  Same,           FaultOfEvent, Same,          Same,         STOP,    M(Mode::Ready)]),
        ("contact",   [Same,           Same,           Same,              M(Mode::Free),  FaultOfEvent, Same,          Same,         STOP,    M(Mode::Ready)]),
        ("fault",     [Same,           Same,           Same,              Same,           Same,         M(Mode::Init), Same,         STOP,    Same]),
        ("safe-stop", [Same,           Same,           Same,              Same,           Same,         Same,          Same,         Same,    Same]),
    ];

    fn modes() -> Vec<Mode> {
        let mut m = vec![Mode::Init, Mode::Ready, Mode::Free, Mode::Contact];
        m.extend(FaultCause::ALL.map(Mode::Fault));
        m.push(Mode::SafeStop);
        m
    }

    fn all_events() -> Vec<Event> {
        let mut e = vec![
            Event::DeviceReady,
            Event::Arm,
            Event::ContactEntered,
            Event::ContactLeft,
            Event::ClearRequested { device_still: true },
            Event::ClearRequested { device_still: false },
            Event::ShutdownRequested,
            Event::Disarm,
        ];
        e.extend(FaultCause::ALL.map(Event::FaultDetected));
        e
    }

    fn check(mode: Mode, event: Event, expected: Mode) {
        assert_eq!(transition(mode, event), expected, "{mode:?} + {event:?}");
    }

    #[test]
    fn every_transition_is_in_the_table() {
        let mut pairs = 0;
        for mode in modes() {
            let (_, row) = TABLE.iter().find(|(name, _)| *name == mode.name()).expect("a row per mode");
            for event in all_events() {
                let expected = match (row[column(event)], event) {
                    (Same, _) => mode,
                    (FaultOfEvent, Event::FaultDetected(cause)) => Mode::Fault(cause),
                    (FaultOfEvent, e) => panic!("table error: FaultOfEvent in the column of {e:?}"),
                    (M(m), _) => m,
                };
                check(mode, event, expected);
                pairs += 1;
            }
        }
        // 16 modes (4 + 11 faulted + SafeStop) × 19 events (8 without a cause + 11 fault causes).
        assert_eq!(pairs, 16 * 19);
    }

    #[test]
    fn the_first_fault_cause_is_latched() {
        let m = transition(Mode::Free, Event::FaultDetected(FaultCause::Overruns));
        let m = transition(m, Event::FaultDetected(FaultCause::StaleEncoder));
        assert_eq!(m, Mode::Fault(FaultCause::Overruns));
    }

    #[test]
    fn a_full_session() {
        let mut m = Mode::Init;
        for (event, expected) in [
            (Event::DeviceReady, Mode::Ready),
            (Event::Arm, Mode::Free),
            (Event::ContactEntered, Mode::Contact),
            (Event::ContactLeft, Mode::Free),
            (Event::FaultDetected(FaultCause::TcpVelocity), Mode::Fault(FaultCause::TcpVelocity)),
            (Event::ClearRequested { device_still: false }, Mode::Fault(FaultCause::TcpVelocity)),
            (Event::ClearRequested { device_still: true }, Mode::Init),
            (Event::DeviceReady, Mode::Ready),
            (Event::ShutdownRequested, Mode::SafeStop),
            (Event::DeviceReady, Mode::SafeStop),
        ] {
            m = transition(m, event);
            assert_eq!(m, expected, "after {event:?}");
        }
    }

    #[test]
    fn codes_round_trip() {
        for mode in modes() {
            let fault = match mode {
                Mode::Fault(c) => c.code(),
                _ => (0, 0),
            };
            assert_eq!(Mode::from_codes(mode.code(), fault), Some(mode));
        }
        for c in FaultCause::ALL {
            assert_eq!(FaultCause::from_code(c.code().0, c.code().1), Some(c));
            assert!(!c.to_string().contains('{'));
        }
        assert_eq!(Mode::from_codes(9, (0, 0)), None);
        assert_eq!(FaultCause::from_code(1, 3), None);
    }
}
