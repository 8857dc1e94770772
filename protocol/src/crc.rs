//! CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor), the serial link's frame check.
//! The `crc` crate's catalogue calls it CRC-16/IBM-3740.
//!
//! Check value: `crc16(b"123456789") == 0x29B1`.

/// CRC-16/CCITT-FALSE from the `crc` crate. Its 256-entry table is computed at compile time and, being a
/// `static`, lives once in read-only memory (a `const` could be copied to the stack at each use); nothing allocates.
static CRC: crc::Crc<u16> = crc::Crc::<u16>::new(&crc::CRC_16_IBM_3740);

/// CRC-16/CCITT-FALSE of `data`.
pub fn crc16(data: &[u8]) -> u16 {
    CRC.checksum(data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_value() {
        assert_eq!(crc16(b"123456789"), 0x29B1);
        assert_eq!(crc16(b""), 0xFFFF);
        assert_eq!(crc16(&[0x00]), 0xE1F0);
    }
}
