//! Reading back the ROS 2 messages the recorder writes (`dexmouse_recorder::ros2`): a little-endian CDR reader and
//! the three message types an export needs. Every read is bounds-checked: a short or corrupt message is an error,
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
