//! Reading back the ROS 2 messages the recorder writes (`dexmouse_recorder::ros2`): a little-endian CDR reader and
//! the message types the export and the plots read. Every read is bounds-checked: a short or corrupt message is an error,
//! never a panic.

/// Why a message did not decode.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("CDR: {0}")]
pub struct CdrError(pub String);

/// A little-endian CDR reader (encapsulation `00 01 00 00`; primitives aligned to their size relative to the payload
/// after the 4-byte header).
pub struct CdrReader<'a> {
    payload: &'a [u8],
    pos: usize,
}

impl<'a> CdrReader<'a> {
    /// A reader of `message` (header included).
    pub fn new(message: &'a [u8]) -> Result<Self, CdrError> {
        match message {
            [0x00, 0x01, _, _, payload @ ..] => Ok(Self { payload, pos: 0 }),
            _ => Err(CdrError("not little-endian CDR (encapsulation 00 01)".into())),
        }
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], CdrError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.payload.len());
        let end = end.ok_or_else(|| CdrError(format!("{n} bytes past the end at offset {}", self.pos)))?;
        let bytes = &self.payload[self.pos..end];
        self.pos = end;
        Ok(bytes)
    }

    fn align(&mut self, size: usize) -> Result<(), CdrError> {
        let pad = (size - self.pos % size) % size;
        self.take(pad).map(drop)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], CdrError> {
        self.align(N)?;
        Ok(self.take(N)?.try_into().unwrap_or([0; N]))
    }

    /// A `uint8` (or a `bool`).
    pub fn u8(&mut self) -> Result<u8, CdrError> {
        self.array::<1>().map(|[b]| b)
    }

    /// A `uint16`.
    pub fn u16(&mut self) -> Result<u16, CdrError> {
        self.array::<2>().map(u16::from_le_bytes)
    }

    /// A `uint64`.
    pub fn u64(&mut self) -> Result<u64, CdrError> {
        self.array::<8>().map(u64::from_le_bytes)
    }

    /// A `uint32`.
    pub fn u32(&mut self) -> Result<u32, CdrError> {
        self.array::<4>().map(u32::from_le_bytes)
    }

    /// An `int32`.
    pub fn i32(&mut self) -> Result<i32, CdrError> {
        self.array::<4>().map(i32::from_le_bytes)
    }

    /// A `float64`.
    pub fn f64(&mut self) -> Result<f64, CdrError> {
        self.array::<8>().map(f64::from_le_bytes)
    }

    /// A `string` (its length counts the NUL).
    pub fn string(&mut self) -> Result<String, CdrError> {
        let n = self.u32()? as usize;
        let bytes = self.take(n)?;
        let text = bytes.strip_suffix(&[0]).unwrap_or(bytes);
        String::from_utf8(text.to_vec()).map_err(|e| CdrError(format!("a string that is not UTF-8: {e}")))
    }

    fn count(&mut self) -> Result<usize, CdrError> {
        let n = self.u32()? as usize;
        // Every element takes at least one byte: a count beyond what is left is corrupt (and must not allocate).
        if n > self.payload.len() - self.pos.min(self.payload.len()) {
            return Err(CdrError(format!(
                "a sequence of {n} elements with {} bytes left",
                self.payload.len() - self.pos
            )));
        }
        Ok(n)
    }

    /// A `string[]`.
    pub fn strings(&mut self) -> Result<Vec<String>, CdrError> {
        let n = self.count()?;
        (0..n).map(|_| self.string()).collect()
    }

    /// A `float64[]`.
    pub fn f64s(&mut self) -> Result<Vec<f64>, CdrError> {
        let n = self.count()?;
        (0..n).map(|_| self.f64()).collect()
    }

    /// A `uint8[]`.
    pub fn bytes(&mut self) -> Result<&'a [u8], CdrError> {
        let n = self.count()?;
        self.take(n)
    }

    /// A `std_msgs/Header`: its stamp (ns since the Unix epoch) and frame id.
    pub fn header(&mut self) -> Result<(u64, String), CdrError> {
        let sec = self.i32()?;
        let nanosec = self.u32()?;
        let frame_id = self.string()?;
        Ok((u64::try_from(sec).unwrap_or(0) * 1_000_000_000 + u64::from(nanosec), frame_id))
    }
}

/// A `sensor_msgs/msg/JointState`'s names and positions.
#[derive(Debug, Clone, PartialEq)]
pub struct JointState {
    /// Joint names.
    pub names: Vec<String>,
    /// Positions (rad).
    pub positions: Vec<f64>,
}

/// Decodes a `sensor_msgs/msg/JointState`.
pub fn joint_state(message: &[u8]) -> Result<JointState, CdrError> {
    let mut r = CdrReader::new(message)?;
    r.header()?;
    let names = r.strings()?;
    let positions = r.f64s()?;
    Ok(JointState { names, positions })
}

/// Decodes a `sensor_msgs/msg/CompressedImage`: its format and bytes.
pub fn compressed_image(message: &[u8]) -> Result<(String, &[u8]), CdrError> {
    let mut r = CdrReader::new(message)?;
    r.header()?;
    let format = r.string()?;
    Ok((format, r.bytes()?))
}

/// Decodes a `geometry_msgs/msg/PoseStamped`: position x, y, z and orientation x, y, z, w.
pub fn pose_stamped(message: &[u8]) -> Result<[f64; 7], CdrError> {
    let mut r = CdrReader::new(message)?;
    r.header()?;
    let mut pose = [0.0; 7];
    for v in &mut pose {
        *v = r.f64()?;
    }
    Ok(pose)
}

/// A baseline or progressive JPEG's width and height, from its start-of-frame marker.
pub fn jpeg_size(data: &[u8]) -> Option<(u32, u32)> {
    if data.get(..2)? != [0xFF, 0xD8] {
        return None;
    }
    let mut i = 2;
    while i + 4 <= data.len() {
        if data[i] != 0xFF {
            return None;
        }
        let marker = data[i + 1];
        let len = usize::from(u16::from_be_bytes([data[i + 2], data[i + 3]]));
        // SOF0..SOF15 but DHT (C4), JPG (C8) and DAC (CC): precision, height, width.
        if (0xC0..=0xCF).contains(&marker) && !matches!(marker, 0xC4 | 0xC8 | 0xCC) {
            let h = u16::from_be_bytes([*data.get(i + 5)?, *data.get(i + 6)?]);
            let w = u16::from_be_bytes([*data.get(i + 7)?, *data.get(i + 8)?]);
            return (w > 0 && h > 0).then_some((u32::from(w), u32::from(h)));
        }
        i += 2 + len;
    }
    None
}

#[cfg(test)]
mod tests {
    use dexmouse_protocol::net::Header;

    use super::*;
    use crate::ros2;

    const H: Header = Header { seq: 7, stamp_ns: 1_800_000_000_123_456_789 };

    #[test]
    fn the_recorders_messages_decode_back() {
        let js = ros2::joint_state(&H, "base", &["a", "bb"], &[0.5, -1.25], &[1.0, 2.0], &[]);
        let back = joint_state(&js).unwrap();
        assert_eq!((back.names, back.positions), (vec!["a".to_owned(), "bb".to_owned()], vec![0.5, -1.25]));
        let image = ros2::compressed_image(&H, "wrist", "jpeg", &[0xFF, 0xD8, 1, 2, 3]);
        assert_eq!(compressed_image(&image).unwrap(), ("jpeg".to_owned(), &[0xFF, 0xD8, 1, 2, 3][..]));
        let pose = ros2::pose_stamped(&H, "base", [0.1, 0.2, 0.3], [0.0, 0.0, 0.6, 0.8]);
        assert_eq!(pose_stamped(&pose).unwrap(), [0.1, 0.2, 0.3, 0.0, 0.0, 0.6, 0.8]);
        let mut r = CdrReader::new(&js).unwrap();
        assert_eq!(r.header().unwrap(), (H.stamp_ns, "base".to_owned()));
    }

    #[test]
    fn short_or_corrupt_messages_are_errors_not_panics() {
        let js = ros2::joint_state(&H, "base", &["a", "bb"], &[0.5, -1.25], &[], &[]);
        // Cut anywhere before the positions end (the last 8 bytes are the empty velocity and effort counts, which the
        // export does not read).
        for n in 0..js.len() - 8 {
            assert!(joint_state(&js[..n]).is_err(), "cut at {n}");
        }
        // A sequence count far beyond the message.
        let mut huge = js.clone();
        // The names' count: after the encapsulation (4), the stamp (8), frame_id's length (4) and "base\0" (5),
        // aligned to 4.
        huge[24..28].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(joint_state(&huge).is_err());
        assert!(compressed_image(&[0, 0, 0, 0]).is_err(), "big-endian CDR is not ours");
        let mut rng = fastrand::Rng::with_seed(11);
        for _ in 0..2000 {
            let junk: Vec<u8> = (0..rng.usize(0..80)).map(|_| rng.u8(..)).collect();
            let _ = (joint_state(&junk), compressed_image(&junk), pose_stamped(&junk), jpeg_size(&junk));
        }
    }

    #[test]
    fn a_jpegs_size_is_read_from_its_frame_header() {
        // SOI, an APP0 of 16 bytes, a DQT of 4, then SOF0: precision 8, height 240, width 320.
        let mut j = vec![0xFF, 0xD8, 0xFF, 0xE0, 0x00, 0x10];
        j.extend([0u8; 14]);
        j.extend([0xFF, 0xDB, 0x00, 0x04, 0, 0]);
        j.extend([0xFF, 0xC0, 0x00, 0x11, 8, 0x00, 0xF0, 0x01, 0x40, 3]);
        assert_eq!(jpeg_size(&j), Some((320, 240)));
        j[27] = 0xC2; // progressive
        assert_eq!(jpeg_size(&j), Some((320, 240)));
        assert_eq!(jpeg_size(&j[..10]), None);
        let mut no_height = j.clone();
        no_height[31..33].copy_from_slice(&[0, 0]);
        assert_eq!(jpeg_size(&no_height), None, "a frame of height 0 is no image to export");
        assert_eq!(jpeg_size(b"not a jpeg"), None);
    }
}
