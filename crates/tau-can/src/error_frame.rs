//! Kernel error frames (`linux/can/error.h`) decoded into what the loop must know: bus-off, error-passive and
//! controller problems become a [`DeviceError`] (the safety chain turns it into Fault); warnings, restarts and
//! single bus errors are only counted.
//!
//! Not here: reading them (the bus), counting them (the device).

use tau_device::DeviceError;

/// TX timeout (by netdevice driver).
pub const CAN_ERR_TX_TIMEOUT: u32 = 0x0001;
/// Lost arbitration.
pub const CAN_ERR_LOSTARB: u32 = 0x0002;
/// Controller problems (details in data byte 1).
pub const CAN_ERR_CRTL: u32 = 0x0004;
/// Protocol violations (details in data bytes 2 and 3).
pub const CAN_ERR_PROT: u32 = 0x0008;
/// Transceiver status.
pub const CAN_ERR_TRX: u32 = 0x0010;
/// No acknowledgement on transmission.
pub const CAN_ERR_ACK: u32 = 0x0020;
/// Bus off.
pub const CAN_ERR_BUSOFF: u32 = 0x0040;
/// Bus error (may flood).
pub const CAN_ERR_BUSERROR: u32 = 0x0080;
/// Controller restarted.
pub const CAN_ERR_RESTARTED: u32 = 0x0100;
/// RX buffer overflow (data byte 1).
pub const CAN_ERR_CRTL_RX_OVERFLOW: u8 = 0x01;
/// TX buffer overflow (data byte 1).
pub const CAN_ERR_CRTL_TX_OVERFLOW: u8 = 0x02;
/// Reached warning level for RX errors (data byte 1).
pub const CAN_ERR_CRTL_RX_WARNING: u8 = 0x04;
/// Reached warning level for TX errors (data byte 1).
pub const CAN_ERR_CRTL_TX_WARNING: u8 = 0x08;
/// Reached error-passive status for RX (data byte 1).
pub const CAN_ERR_CRTL_RX_PASSIVE: u8 = 0x10;
/// Reached error-passive status for TX (data byte 1).
pub const CAN_ERR_CRTL_TX_PASSIVE: u8 = 0x20;
/// Recovered to error-active state (data byte 1).
pub const CAN_ERR_CRTL_ACTIVE: u8 = 0x40;

/// What an error frame means for the loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorFrameVerdict {
    /// The device cannot be trusted any more.
    Fatal(DeviceError),
    /// Worth counting, not a fault (warning level, restart, back to error-active, a lost arbitration, one bus
    /// error the controller retried).
    Counted,
}

/// Decodes one error frame. The most severe cause wins: bus-off, then error-passive, then lost frames
/// (controller overflow), then no acknowledgement (nobody on the bus), then a transmit timeout.
pub fn classify_error_frame(class: u32, data: &[u8; 8]) -> ErrorFrameVerdict {
    let controller = if class & CAN_ERR_CRTL != 0 { data[1] } else { 0 };
    let verdict = if class & CAN_ERR_BUSOFF != 0 {
        DeviceError::BusOff
    } else if controller & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE) != 0 {
        DeviceError::ErrorPassive
    } else if controller & (CAN_ERR_CRTL_RX_OVERFLOW | CAN_ERR_CRTL_TX_OVERFLOW) != 0 {
        DeviceError::Protocol
    } else if class & CAN_ERR_ACK != 0 {
        DeviceError::Disconnected
    } else if class & CAN_ERR_TX_TIMEOUT != 0 {
        DeviceError::WriteFailed
    } else {
        return ErrorFrameVerdict::Counted;
    };
    ErrorFrameVerdict::Fatal(verdict)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_frames_map_to_device_errors_by_severity() {
        let crtl = |byte1: u8| [0, byte1, 0, 0, 0, 0, 0, 0];
        let cases = [
            (CAN_ERR_BUSOFF, [0; 8], ErrorFrameVerdict::Fatal(DeviceError::BusOff)),
            (
                CAN_ERR_BUSOFF | CAN_ERR_CRTL,
                crtl(CAN_ERR_CRTL_TX_PASSIVE),
                ErrorFrameVerdict::Fatal(DeviceError::BusOff),
            ),
            (CAN_ERR_CRTL, crtl(CAN_ERR_CRTL_RX_PASSIVE), ErrorFrameVerdict::Fatal(DeviceError::ErrorPassive)),
            (CAN_ERR_CRTL, crtl(CAN_ERR_CRTL_TX_PASSIVE), ErrorFrameVerdict::Fatal(DeviceError::ErrorPassive)),
            (CAN_ERR_CRTL, crtl(CAN_ERR_CRTL_RX_OVERFLOW), ErrorFrameVerdict::Fatal(DeviceError::Protocol)),
            (CAN_ERR_CRTL, crtl(CAN_ERR_CRTL_TX_WARNING), ErrorFrameVerdict::Counted),
            (CAN_ERR_CRTL, crtl(CAN_ERR_CRTL_ACTIVE), ErrorFrameVerdict::Counted),
            (CAN_ERR_ACK, [0; 8], ErrorFrameVerdict::Fatal(DeviceError::Disconnected)),
            (CAN_ERR_TX_TIMEOUT, [0; 8], ErrorFrameVerdict::Fatal(DeviceError::WriteFailed)),
            (CAN_ERR_RESTARTED, [0; 8], ErrorFrameVerdict::Counted),
            (CAN_ERR_PROT | CAN_ERR_BUSERROR, [0; 8], ErrorFrameVerdict::Counted),
            (CAN_ERR_LOSTARB, [0; 8], ErrorFrameVerdict::Counted),
            // Controller bits without the CRTL class are not controller status.
            (CAN_ERR_PROT, crtl(CAN_ERR_CRTL_TX_PASSIVE), ErrorFrameVerdict::Counted),
        ];
        for (class, data, want) in cases {
            assert_eq!(classify_error_frame(class, &data), want, "class 0x{class:X} data {data:?}");
        }
    }
}
