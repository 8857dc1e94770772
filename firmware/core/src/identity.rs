//! Who the glove is: the device id from the chip's unique id, and the firmware version from the crate's.

/// The device id reported in the handshake, from the STM32's 96-bit unique id (the 12 bytes at `UID_BASE`).
///
/// FNV-1a (32-bit) over the 12 bytes: every step is a bijection of the state, so two ids that differ in one byte
/// (neighbouring dies on a wafer) always give different device ids. 0 is mapped to 1: the host uses 0 for "no
/// device".
pub const fn device_id_from_uid(uid: &[u8; 12]) -> u32 {
    match fnv1a32(uid) {
        0 => 1,
        id => id,
    }
}

/// FNV-1a, 32 bits.
const fn fnv1a32(bytes: &[u8]) -> u32 {
    let mut hash = 0x811C_9DC5u32;
    let mut i = 0;
    while i < bytes.len() {
        hash ^= bytes[i] as u32;
        hash = hash.wrapping_mul(0x0100_0193);
        i += 1;
    }
    hash
}

/// A `MAJOR.MINOR.PATCH` version (e.g. `env!("CARGO_PKG_VERSION")`) as the handshake's three bytes; anything after
/// the patch number (`-rc.1`, `+build`) is ignored. `None` if a part is missing, not a number, or above 255.
pub const fn firmware_version(text: &str) -> Option<[u8; 3]> {
    let bytes = text.as_bytes();
    let mut out = [0u8; 3];
    let mut part = 0;
    let mut i = 0;
    while part < 3 {
        let mut value: u32 = 0;
        let start = i;
        while i < bytes.len() && bytes[i].is_ascii_digit() {
            value = value * 10 + (bytes[i] - b'0') as u32;
            if value > 255 {
                return None;
            }
            i += 1;
        }
        if i == start {
            return None;
        }
        out[part] = value as u8;
        part += 1;
        if part < 3 {
            if i >= bytes.len() || bytes[i] != b'.' {
                return None;
            }
            i += 1;
        }
    }
    if i < bytes.len() && bytes[i] != b'-' && bytes[i] != b'+' {
        return None;
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_matches_the_reference_vectors() {
        assert_eq!(fnv1a32(b""), 0x811C_9DC5);
        assert_eq!(fnv1a32(b"a"), 0xE40C_292C);
        assert_eq!(fnv1a32(b"foobar"), 0xBF9C_F968);
    }

    #[test]
    fn neighbouring_chips_get_different_ids() {
        let uid = [0x2A, 0x00, 0x37, 0x00, 0x13, 0x51, 0x34, 0x38, 0x39, 0x36, 0x30, 0x32];
        let id = device_id_from_uid(&uid);
        assert_ne!(id, 0);
        for i in 0..12 {
            for delta in [1u8, 2, 0x80, 0xFF] {
                let mut other = uid;
                other[i] = other[i].wrapping_add(delta);
                assert_ne!(device_id_from_uid(&other), id, "byte {i} + {delta}");
            }
        }
        assert_eq!(device_id_from_uid(&uid), id, "deterministic");
    }

    #[test]
    fn versions_parse_like_cargo_writes_them() {
        assert_eq!(firmware_version("0.1.0"), Some([0, 1, 0]));
        assert_eq!(firmware_version("1.22.255"), Some([1, 22, 255]));
        assert_eq!(firmware_version("2.0.1-rc.1"), Some([2, 0, 1]));
        assert_eq!(firmware_version("2.0.1+abc"), Some([2, 0, 1]));
        for bad in ["", "1", "1.2", "1.2.", "1.256.0", "a.b.c", "1.2.3x", "1..3"] {
            assert_eq!(firmware_version(bad), None, "{bad:?}");
        }
        const PARSED: Option<[u8; 3]> = firmware_version(env!("CARGO_PKG_VERSION"));
        assert!(PARSED.is_some());
    }
}
