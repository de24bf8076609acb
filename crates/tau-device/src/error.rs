//! [`DeviceError`]: what can go wrong at the hardware boundary, as a small `Copy` enum with a human message,
//! cheap enough to return from the real-time cycle.
//!
//! Not here: I/O error details (errno, frame dumps): an implementation logs those from its non-real-time side.

use std::fmt;

/// A failure at the hardware boundary. `Copy`, no allocation, one-byte code for telemetry.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DeviceError {
    /// The CAN controller went bus-off (too many transmit errors); nothing reaches the drives.
    BusOff,
    /// The CAN controller is error-passive: the bus is unreliable.
    ErrorPassive,
    /// A command could not be sent (transmit queue full, write refused by the interface).
    WriteFailed,
    /// The device did not answer within its deadline.
    Timeout,
    /// A non-zero torque was written while the drives are disabled.
    NotEnabled,
    /// A torque command was not a finite number.
    InvalidCommand,
    /// A drive reported a fault (over-current, over-temperature, encoder error); `joint` is 0-based.
    DriveFault {
        /// 0-based joint index.
        joint: u8,
    },
    /// The interface or the device went away.
    Disconnected,
    /// A frame was malformed or unexpected.
    Protocol,
}

impl DeviceError {
    /// Every variant with a representative payload, for exhaustive tests.
    pub const ALL: [DeviceError; 9] = [
        DeviceError::BusOff,
        DeviceError::ErrorPassive,
        DeviceError::WriteFailed,
        DeviceError::Timeout,
        DeviceError::NotEnabled,
        DeviceError::InvalidCommand,
        DeviceError::DriveFault { joint: 0 },
        DeviceError::Disconnected,
        DeviceError::Protocol,
    ];

    /// A one-byte code for telemetry records: the variant in the high nibble, the joint (if any) in the low one.
    pub fn code(self) -> u8 {
        match self {
            DeviceError::BusOff => 0x10,
            DeviceError::ErrorPassive => 0x20,
            DeviceError::WriteFailed => 0x30,
            DeviceError::Timeout => 0x40,
            DeviceError::NotEnabled => 0x50,
            DeviceError::InvalidCommand => 0x60,
            DeviceError::DriveFault { joint } => 0x70 | (joint & 0x0f),
            DeviceError::Disconnected => 0x80,
            DeviceError::Protocol => 0x90,
        }
    }

    /// Inverse of [`DeviceError::code`]; `None` for a code no variant has.
    pub fn from_code(code: u8) -> Option<DeviceError> {
        Some(match code >> 4 {
            0x1 => DeviceError::BusOff,
            0x2 => DeviceError::ErrorPassive,
            0x3 => DeviceError::WriteFailed,
            0x4 => DeviceError::Timeout,
            0x5 => DeviceError::NotEnabled,
            0x6 => DeviceError::InvalidCommand,
            0x7 => DeviceError::DriveFault { joint: code & 0x0f },
            0x8 => DeviceError::Disconnected,
            0x9 => DeviceError::Protocol,
            _ => return None,
        })
        .filter(|e| e.code() == code)
    }
}

impl fmt::Display for DeviceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            DeviceError::BusOff => f.write_str("CAN bus-off: the controller stopped transmitting"),
            DeviceError::ErrorPassive => f.write_str("CAN error-passive: the bus is unreliable"),
            DeviceError::WriteFailed => f.write_str("a command could not be sent to the drives"),
            DeviceError::Timeout => f.write_str("the device did not answer in time"),
            DeviceError::NotEnabled => f.write_str("torque requested while the drives are disabled"),
            DeviceError::InvalidCommand => f.write_str("a torque command was not a finite number"),
            DeviceError::DriveFault { joint } => write!(f, "drive of joint {} reported a fault", joint + 1),
            DeviceError::Disconnected => f.write_str("the device or its interface went away"),
            DeviceError::Protocol => f.write_str("a malformed or unexpected frame arrived"),
        }
    }
}

impl std::error::Error for DeviceError {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip_and_are_distinct() {
        let mut seen = std::collections::HashSet::new();
        for e in DeviceError::ALL {
            assert_eq!(DeviceError::from_code(e.code()), Some(e), "{e:?}");
            assert!(seen.insert(e.code()), "duplicate code for {e:?}");
        }
        for joint in 0..6 {
            let e = DeviceError::DriveFault { joint };
            assert_eq!(DeviceError::from_code(e.code()), Some(e));
        }
        assert_eq!(DeviceError::from_code(0), None);
        assert_eq!(DeviceError::from_code(0x11), None);
    }

    #[test]
    fn display_is_a_sentence_not_debug() {
        for e in DeviceError::ALL {
            let s = e.to_string();
            assert!(!s.contains('{') && !s.is_empty(), "{s}");
        }
        assert_eq!(DeviceError::DriveFault { joint: 2 }.to_string(), "drive of joint 3 reported a fault");
    }
}
