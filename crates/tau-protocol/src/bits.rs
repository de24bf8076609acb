//! Little-endian ("Intel") bit fields inside a frame's data bytes, as a DBC `@1` signal lays them out: bit `b`
//! of the field is bit `(start + b) % 8` of byte `(start + b) / 8`.
//!
//! Not here: which field is where (`plan.rs`).

/// Writes the low `width` bits of `value` at bit `start`. The caller guarantees the field fits in `data`.
pub(crate) fn put(data: &mut [u8], start: u32, width: u32, value: u64) {
    debug_assert!(width <= 64 && (start + width) as usize <= data.len() * 8);
    for b in 0..width {
        let bit = start + b;
        let byte = (bit / 8) as usize;
        let mask = 1u8 << (bit % 8);
        if (value >> b) & 1 == 1 {
            data[byte] |= mask;
        } else {
            data[byte] &= !mask;
        }
    }
}

/// Reads `width` bits at bit `start` as an unsigned number. The caller guarantees the field fits in `data`.
pub(crate) fn get(data: &[u8], start: u32, width: u32) -> u64 {
    debug_assert!(width <= 64 && (start + width) as usize <= data.len() * 8);
    let mut value = 0u64;
    for b in 0..width {
        let bit = start + b;
        if (data[(bit / 8) as usize] >> (bit % 8)) & 1 == 1 {
            value |= 1 << b;
        }
    }
    value
}

/// Reads a two's-complement signed field.
pub(crate) fn get_signed(data: &[u8], start: u32, width: u32) -> i64 {
    let raw = get(data, start, width);
    let shift = 64 - width;
    ((raw << shift) as i64) >> shift
}

/// The range of a signed field of `width` bits.
pub(crate) fn signed_range(width: u32) -> (i64, i64) {
    let half = 1i64 << (width - 1);
    (-half, half - 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_round_trip_across_byte_boundaries() {
        let mut data = [0u8; 8];
        put(&mut data, 0, 20, 0xABCDE);
        put(&mut data, 20, 20, 0x12345);
        put(&mut data, 60, 4, 0x9);
        assert_eq!(get(&data, 0, 20), 0xABCDE);
        assert_eq!(get(&data, 20, 20), 0x12345);
        assert_eq!(get(&data, 60, 4), 0x9);
        // Intel order: the first field's low byte is byte 0.
        assert_eq!(data[0], 0xDE);
        assert_eq!(data[7] >> 4, 0x9);
    }

    #[test]
    fn signed_fields_sign_extend() {
        let mut data = [0u8; 4];
        put(&mut data, 3, 16, (-2i64) as u64);
        assert_eq!(get_signed(&data, 3, 16), -2);
        put(&mut data, 3, 16, 32767);
        assert_eq!(get_signed(&data, 3, 16), 32767);
        assert_eq!(signed_range(20), (-524_288, 524_287));
    }
}
