//! The payloads as bytes, for the two channels that are not iceoryx2: the command socket (requests and
//! responses) and the daemon's private channel to its gateway process (states). Every type here is
//! `#[repr(C)]` of plain numbers with no implicit padding (the layout tests check offsets and sizes), so every
//! byte pattern of the right length is a valid value and every value's bytes are initialised.
//!
//! Not here: what the bytes mean (`command.rs`, `state.rs`).

#![allow(unsafe_code)] // Reading and writing plain-number `repr(C)` structs as bytes; see `Plain`.

use crate::command::{CommandRequest, CommandResponse};
use crate::state::State;

/// A `#[repr(C)]` struct of plain numbers without implicit padding.
///
/// # Safety
/// Implement only for such types: every bit pattern valid, no padding bytes.
pub unsafe trait Plain: Copy + 'static {}

// SAFETY: `#[repr(C)]`, u32/u64/f64/u8 fields only, padding explicit (docs/ipc.md tables; tests/layout.rs).
unsafe impl Plain for CommandRequest {}
// SAFETY: as above (u32, u32, u64, u32, u32, [u8; 240]: 264 bytes, no gap).
unsafe impl Plain for CommandResponse {}
// SAFETY: as above (`_pad0`, `_pad1` explicit).
unsafe impl Plain for State {}

const _: () = assert!(size_of::<CommandRequest>() == 72 && size_of::<CommandResponse>() == 264);
const _: () = assert!(size_of::<State>() == 528);

/// The bytes of `v`.
pub fn bytes<T: Plain>(v: &T) -> &[u8] {
    // SAFETY: `T: Plain`: no padding, so all `size_of::<T>()` bytes are initialised; the slice borrows `v`.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()) }
}

/// The value in `b`, if `b` has exactly its size.
pub fn from_bytes<T: Plain>(b: &[u8]) -> Option<T> {
    (b.len() == size_of::<T>()).then(|| {
        // SAFETY: the length matches, `read_unaligned` needs no alignment, and `T: Plain` accepts every pattern.
        unsafe { std::ptr::read_unaligned(b.as_ptr().cast::<T>()) }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_payloads_round_trip_and_a_wrong_length_is_refused() {
        let req = CommandRequest::move_wall(3, [0.1, -0.2, 0.3], [0.0, 0.0, 1.0]);
        assert_eq!(from_bytes::<CommandRequest>(bytes(&req)), Some(req));
        let resp = CommandResponse::new(1, 7, 2, "index: 4 is not a wall");
        let back = from_bytes::<CommandResponse>(bytes(&resp)).unwrap();
        assert_eq!((back.status, back.accepted, back.message()), (1, 7, "index: 4 is not a wall"));
        let s = State { cycle: 42, penetration_m: 1e-3, ..State::default() };
        assert_eq!(from_bytes::<State>(bytes(&s)), Some(s));
        assert_eq!(from_bytes::<State>(&bytes(&s)[..527]), None);
        assert_eq!(from_bytes::<CommandRequest>(&[0u8; 73]), None);
        // Any bytes of the right length are a value (a hostile peer cannot make an invalid one).
        let junk: Vec<u8> = (0..72u8).map(|i| i.wrapping_mul(37)).collect();
        assert!(from_bytes::<CommandRequest>(&junk).is_some());
    }
}
