//! An MP4 (ISO/IEC 14496-12 and -15) muxer for one H.264 video track at a constant frame rate, as LeRobot's
//! decoders need it: sample i is presented at exactly i/fps (a timescale of fps × 1000 and every `stts` delta 1000),
//! every sample lasts 1/fps (the last too), no edit list, no B-frames (so no `ctts`), a sync-sample table naming the
//! IDR frames.
//!
//! The box code does no I/O: [`header`] is the file's start (`ftyp` and a 64-bit `mdat` header whose size is
//! patched at the end), [`Track::moov`] the closing `moov`. [`Mp4File`] is the thin adapter that streams samples
//! into a file, so memory holds the sample table (12 bytes a frame), not the video.

use std::fs::File;
use std::io::{Seek, SeekFrom, Write};
use std::path::Path;

/// Bytes of [`header`]: `ftyp` (32) and the `mdat` header with a 64-bit size (16).
pub const HEADER_LEN: u64 = 48;

/// What the muxer refuses.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MuxError {
    /// A sample came before the stream's parameter sets (its first frame must be an IDR with SPS and PPS).
    #[error("a frame before the stream's SPS and PPS")]
    NoParameterSets,
    /// An SPS or PPS differs from the file's first (the sample entry holds one of each).
    #[error("the stream's {0} changed within a file")]
    ParameterSetChanged(&'static str),
    /// An SPS too short to carry profile and level.
    #[error("an SPS of {0} bytes")]
    ShortSps(usize),
    /// A frame with no coded slice.
    #[error("a frame with no picture in it")]
    EmptySample,
    /// The track's duration does not fit the boxes' 32-bit fields.
    #[error("a video of {0} frames is too long for one file")]
    TooLong(usize),
}

fn push_box(out: &mut Vec<u8>, kind: &[u8; 4], body: impl FnOnce(&mut Vec<u8>)) {
    let start = out.len();
    out.extend_from_slice(&[0; 4]);
    out.extend_from_slice(kind);
    body(out);
    let size = (out.len() - start) as u32;
    out[start..start + 4].copy_from_slice(&size.to_be_bytes());
}

fn full_box(out: &mut Vec<u8>, kind: &[u8; 4], version: u8, flags: u32, body: impl FnOnce(&mut Vec<u8>)) {
    push_box(out, kind, |out| {
        out.extend_from_slice(&((u32::from(version) << 24) | (flags & 0x00ff_ffff)).to_be_bytes());
        body(out);
    });
}

fn u16be(out: &mut Vec<u8>, v: u16) {
    out.extend_from_slice(&v.to_be_bytes());
}

fn u32be(out: &mut Vec<u8>, v: u32) {
    out.extend_from_slice(&v.to_be_bytes());
}

/// The unity transformation matrix of `mvhd` and `tkhd`.
fn matrix(out: &mut Vec<u8>) {
    for v in [0x0001_0000u32, 0, 0, 0, 0x0001_0000, 0, 0, 0, 0x4000_0000] {
        u32be(out, v);
    }
}

/// The file's first bytes: `ftyp`, then the header of an `mdat` box with a 64-bit size of 16 (empty), which
/// [`Mp4File::finish`] patches once the samples are in.
pub fn header() -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN as usize);
    push_box(&mut out, b"ftyp", |out| {
        out.extend_from_slice(b"isom");
        u32be(out, 0x200);
        for brand in [b"isom", b"iso2", b"avc1", b"mp41"] {
            out.extend_from_slice(brand);
        }
    });
    u32be(&mut out, 1);
    out.extend_from_slice(b"mdat");
    out.extend_from_slice(&16u64.to_be_bytes());
    out
}

/// NAL unit types this muxer tells apart (H.264 Table 7-1).
const NAL_IDR: u8 = 5;
const NAL_SPS: u8 = 7;
const NAL_PPS: u8 = 8;
const NAL_AUD: u8 = 9;

/// The NAL units of an Annex-B byte stream, without their start codes.
pub fn annex_b_units(stream: &[u8]) -> impl Iterator<Item = &[u8]> {
    let mut starts = Vec::new();
    let mut i = 0;
    while i + 3 <= stream.len() {
        if stream[i] == 0 && stream[i + 1] == 0 && stream[i + 2] == 1 {
            starts.push(i + 3);
            i += 3;
        } else {
            i += 1;
        }
    }
    let ends: Vec<usize> = starts
        .iter()
        .skip(1)
        .map(|&s| {
            // The next unit's start code, and a fourth zero byte before it if there is one.
            let mut e = s - 3;
            while e > 0 && stream[e - 1] == 0 {
                e -= 1;
            }
            e
        })
        .chain(std::iter::once(stream.len()))
        .collect();
    starts.into_iter().zip(ends).filter(|(s, e)| e > s).map(move |(s, e)| &stream[s..e])
}

/// One video track's sample table, and its parameter sets.
#[derive(Debug, Clone)]
pub struct Track {
    fps: u32,
    width: u16,
    height: u16,
    sps: Option<Vec<u8>>,
    pps: Option<Vec<u8>>,
    /// Each sample's size and its offset from the file's start.
    samples: Vec<(u32, u64)>,
    /// 1-based numbers of the sync (IDR) samples.
    sync: Vec<u32>,
}

impl Track {
    /// A track of `width` × `height` pictures at `fps` frames a second.
    pub fn new(fps: u32, width: u16, height: u16) -> Self {
        Self { fps, width, height, sps: None, pps: None, samples: Vec::new(), sync: Vec::new() }
    }

    /// Frames so far.
    pub fn frames(&self) -> usize {
        self.samples.len()
    }

    /// Turns one encoded frame (an Annex-B access unit) into an MP4 sample: each NAL unit behind its 4-byte length,
    /// SPS, PPS and access-unit delimiters taken out (the sample entry holds the parameter sets). Records the
    /// sample at `offset` from the file's start.
    pub fn sample(&mut self, access_unit: &[u8], offset: u64) -> Result<Vec<u8>, MuxError> {
        let mut sample = Vec::with_capacity(access_unit.len() + 16);
        let mut idr = false;
        for unit in annex_b_units(access_unit) {
            match unit[0] & 0x1f {
                NAL_SPS => Self::parameter_set(&mut self.sps, unit, "SPS")?,
                NAL_PPS => Self::parameter_set(&mut self.pps, unit, "PPS")?,
                NAL_AUD => {}
                kind => {
                    idr |= kind == NAL_IDR;
                    u32be(&mut sample, unit.len() as u32);
                    sample.extend_from_slice(unit);
                }
            }
        }
        if self.sps.is_none() || self.pps.is_none() {
            return Err(MuxError::NoParameterSets);
        }
        if sample.is_empty() {
            return Err(MuxError::EmptySample);
        }
        if self.sps.as_ref().is_some_and(|s| s.len() < 4) {
            return Err(MuxError::ShortSps(self.sps.as_ref().map_or(0, Vec::len)));
        }
        self.samples.push((sample.len() as u32, offset));
        if idr {
            self.sync.push(self.samples.len() as u32);
        }
        Ok(sample)
    }

    fn parameter_set(slot: &mut Option<Vec<u8>>, unit: &[u8], what: &'static str) -> Result<(), MuxError> {
        match slot {
            None => *slot = Some(unit.to_vec()),
            Some(known) if known[..] == *unit => {}
            Some(_) => return Err(MuxError::ParameterSetChanged(what)),
        }
        Ok(())
    }

    /// The `moov` box that describes the samples so far.
    pub fn moov(&self) -> Result<Vec<u8>, MuxError> {
        let (Some(sps), Some(pps)) = (&self.sps, &self.pps) else { return Err(MuxError::NoParameterSets) };
        let timescale = self.fps * 1000;
        let duration = u32::try_from(self.samples.len() as u64 * 1000).map_err(|_| MuxError::TooLong(self.frames()))?;
        let large = self.samples.last().is_some_and(|&(size, at)| at + u64::from(size) > u64::from(u32::MAX));
        let mut out = Vec::with_capacity(1024 + self.samples.len() * 12);
        push_box(&mut out, b"moov", |out| {
            full_box(out, b"mvhd", 0, 0, |out| {
                u32be(out, 0); // creation time
                u32be(out, 0); // modification time
                u32be(out, timescale);
                u32be(out, duration);
                u32be(out, 0x0001_0000); // rate 1.0
                u16be(out, 0x0100); // volume 1.0
                out.extend_from_slice(&[0; 10]);
                matrix(out);
                out.extend_from_slice(&[0; 24]);
                u32be(out, 2); // next track id
            });
            push_box(out, b"trak", |out| {
                // Flags: enabled, in the movie.
                full_box(out, b"tkhd", 0, 3, |out| {
                    u32be(out, 0);
                    u32be(out, 0);
                    u32be(out, 1); // track id
                    u32be(out, 0);
                    u32be(out, duration);
                    out.extend_from_slice(&[0; 8]);
                    u16be(out, 0); // layer
                    u16be(out, 0); // alternate group
                    u16be(out, 0); // volume: video
                    u16be(out, 0);
                    matrix(out);
                    u32be(out, u32::from(self.width) << 16);
                    u32be(out, u32::from(self.height) << 16);
                });
                push_box(out, b"mdia", |out| {
                    full_box(out, b"mdhd", 0, 0, |out| {
                        u32be(out, 0);
                        u32be(out, 0);
                        u32be(out, timescale);
                        u32be(out, duration);
                        u16be(out, 0x55c4); // language "und"
                        u16be(out, 0);
                    });
                    full_box(out, b"hdlr", 0, 0, |out| {
                        u32be(out, 0);
                        out.extend_from_slice(b"vide");
                        out.extend_from_slice(&[0; 12]);
                        out.extend_from_slice(b"VideoHandler\0");
                    });
                    push_box(out, b"minf", |out| {
                        full_box(out, b"vmhd", 0, 1, |out| out.extend_from_slice(&[0; 8]));
                        push_box(out, b"dinf", |out| {
                            full_box(out, b"dref", 0, 0, |out| {
                                u32be(out, 1);
                                // The media is in this file.
                                full_box(out, b"url ", 0, 1, |_| {});
                            });
                        });
                        push_box(out, b"stbl", |out| self.stbl(out, sps, pps, large));
                    });
                });
            });
        });
        Ok(out)
    }

    fn stbl(&self, out: &mut Vec<u8>, sps: &[u8], pps: &[u8], large: bool) {
        full_box(out, b"stsd", 0, 0, |out| {
            u32be(out, 1);
            push_box(out, b"avc1", |out| {
                out.extend_from_slice(&[0; 6]);
                u16be(out, 1); // data reference index
                out.extend_from_slice(&[0; 16]);
                u16be(out, self.width);
                u16be(out, self.height);
                u32be(out, 0x0048_0000); // 72 dpi
                u32be(out, 0x0048_0000);
                u32be(out, 0);
                u16be(out, 1); // frames per sample
                let mut name = [0u8; 32];
                let label = b"dexmouse h264";
                name[0] = label.len() as u8;
                name[1..=label.len()].copy_from_slice(label);
                out.extend_from_slice(&name);
                u16be(out, 0x0018); // depth: colour
                u16be(out, 0xffff); // pre-defined -1
                push_box(out, b"avcC", |out| {
                    out.push(1); // configuration version
                    out.extend_from_slice(&sps[1..4]); // profile, compatibility, level
                    out.push(0xff); // NAL lengths of 4 bytes
                    out.push(0xe1); // one SPS
                    u16be(out, sps.len() as u16);
                    out.extend_from_slice(sps);
                    out.push(1); // one PPS
                    u16be(out, pps.len() as u16);
                    out.extend_from_slice(pps);
                });
            });
        });
        full_box(out, b"stts", 0, 0, |out| {
            if self.samples.is_empty() {
                u32be(out, 0);
            } else {
                u32be(out, 1);
                u32be(out, self.samples.len() as u32);
                u32be(out, 1000);
            }
        });
        full_box(out, b"stss", 0, 0, |out| {
            u32be(out, self.sync.len() as u32);
            self.sync.iter().for_each(|&n| u32be(out, n));
        });
        // One sample per chunk: each sample's offset is in the chunk-offset table.
        full_box(out, b"stsc", 0, 0, |out| {
            u32be(out, 1);
            u32be(out, 1);
            u32be(out, 1);
            u32be(out, 1);
        });
        full_box(out, b"stsz", 0, 0, |out| {
            u32be(out, 0);
            u32be(out, self.samples.len() as u32);
            self.samples.iter().for_each(|&(size, _)| u32be(out, size));
        });
        if large {
            full_box(out, b"co64", 0, 0, |out| {
                u32be(out, self.samples.len() as u32);
                self.samples.iter().for_each(|&(_, at)| out.extend_from_slice(&at.to_be_bytes()));
            });
        } else {
            full_box(out, b"stco", 0, 0, |out| {
                u32be(out, self.samples.len() as u32);
                self.samples.iter().for_each(|&(_, at)| u32be(out, at as u32));
            });
        }
    }
}

/// Why writing an MP4 file failed.
#[derive(Debug, thiserror::Error)]
pub enum Mp4FileError {
    /// The stream could not be muxed.
    #[error(transparent)]
    Mux(#[from] MuxError),
    /// The file could not be written.
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

/// An MP4 file being written: samples stream into its `mdat`; [`Mp4File::finish`] patches the `mdat` size and
/// appends the `moov`.
pub struct Mp4File {
    file: File,
    track: Track,
    end: u64,
}

impl Mp4File {
    /// Creates the file at `path` (which must not exist) for a track of `width` × `height` at `fps`.
    pub fn create(path: &Path, fps: u32, width: u16, height: u16) -> Result<Self, Mp4FileError> {
        let mut file = File::options().write(true).create_new(true).open(path)?;
        file.write_all(&header())?;
        Ok(Self { file, track: Track::new(fps, width, height), end: HEADER_LEN })
    }

    /// Frames written.
    pub fn frames(&self) -> usize {
        self.track.frames()
    }

    /// Bytes written so far.
    pub fn bytes(&self) -> u64 {
        self.end
    }

    /// Appends one encoded frame (an Annex-B access unit).
    pub fn push(&mut self, access_unit: &[u8]) -> Result<(), Mp4FileError> {
        let sample = self.track.sample(access_unit, self.end)?;
        self.file.write_all(&sample)?;
        self.end += sample.len() as u64;
        Ok(())
    }

    /// Completes the file and flushes it to disk.
    pub fn finish(mut self) -> Result<(), Mp4FileError> {
        let moov = self.track.moov()?;
        self.file.seek(SeekFrom::Start(HEADER_LEN - 8))?;
        self.file.write_all(&(self.end - (HEADER_LEN - 16)).to_be_bytes())?;
        self.file.seek(SeekFrom::End(0))?;
        self.file.write_all(&moov)?;
        self.file.sync_all()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reads the boxes at one level: (kind, body).
    fn boxes(mut data: &[u8]) -> Vec<([u8; 4], &[u8])> {
        let mut out = Vec::new();
        while data.len() >= 8 {
            let size = u32::from_be_bytes(data[..4].try_into().unwrap()) as usize;
            let kind: [u8; 4] = data[4..8].try_into().unwrap();
            let (head, size) =
                if size == 1 { (16, u64::from_be_bytes(data[8..16].try_into().unwrap()) as usize) } else { (8, size) };
            out.push((kind, &data[head..size]));
            data = &data[size..];
        }
        assert!(data.is_empty(), "bytes left after the boxes: {data:?}");
        out
    }

    fn child<'a>(data: &'a [u8], kind: &[u8; 4]) -> &'a [u8] {
        boxes(data).into_iter().find(|(k, _)| k == kind).map(|(_, b)| b).unwrap_or_else(|| panic!("no {kind:?}"))
    }

    const SPS: &[u8] = &[0x67, 0x42, 0xc0, 0x1e, 0xda, 0x02];
    const PPS: &[u8] = &[0x68, 0xce, 0x3c, 0x80];

    fn unit(start: &[u8], nal: &[u8]) -> Vec<u8> {
        [start, nal].concat()
    }

    #[test]
    fn annex_b_units_drop_every_start_code() {
        let stream = [unit(&[0, 0, 0, 1], SPS), unit(&[0, 0, 1], PPS), unit(&[0, 0, 0, 1], &[0x65, 1, 2, 0])].concat();
        let units: Vec<&[u8]> = annex_b_units(&stream).collect();
        // The last unit keeps its trailing zero: only the zeros before a start code belong to it.
        assert_eq!(units, vec![SPS, PPS, &[0x65, 1, 2, 0][..]]);
    }

    #[test]
    fn samples_are_length_prefixed_and_idr_frames_are_sync_samples() {
        let mut t = Track::new(30, 320, 240);
        let idr =
            [unit(&[0, 0, 0, 1], SPS), unit(&[0, 0, 0, 1], PPS), unit(&[0, 0, 0, 1], &[0x65, 0xaa, 0xbb])].concat();
        let s = t.sample(&idr, 48).unwrap();
        assert_eq!(s, [0, 0, 0, 3, 0x65, 0xaa, 0xbb]);
        let p = t.sample(&unit(&[0, 0, 0, 1], &[0x41, 0x9a]), 55).unwrap();
        assert_eq!(p, [0, 0, 0, 2, 0x41, 0x9a]);
        assert_eq!(t.sync, vec![1]);
        // A changed SPS within the file is refused; a repeated one is not.
        let again = [unit(&[0, 0, 0, 1], SPS), unit(&[0, 0, 0, 1], &[0x65, 1])].concat();
        t.sample(&again, 61).unwrap();
        assert_eq!(t.sync, vec![1, 3]);
        let other = [unit(&[0, 0, 0, 1], &[0x67, 0x4d, 0, 0x1f]), unit(&[0, 0, 0, 1], &[0x65, 1])].concat();
        assert_eq!(t.sample(&other, 67), Err(MuxError::ParameterSetChanged("SPS")));
        // A P frame before any parameter set is refused.
        assert_eq!(Track::new(30, 2, 2).sample(&unit(&[0, 0, 1], &[0x41, 1]), 48), Err(MuxError::NoParameterSets));
    }

    #[test]
    fn the_moov_gives_each_frame_one_over_fps_and_no_edit_list() {
        let mut t = Track::new(30, 640, 480);
        let idr = [unit(&[0, 0, 0, 1], SPS), unit(&[0, 0, 0, 1], PPS), unit(&[0, 0, 0, 1], &[0x65, 1])].concat();
        let mut at = HEADER_LEN;
        for k in 0..5 {
            let au = if k % 2 == 0 { idr.clone() } else { unit(&[0, 0, 0, 1], &[0x41, 2, 3]) };
            at += t.sample(&au, at).unwrap().len() as u64;
        }
        let moov = t.moov().unwrap();
        let top = boxes(&moov);
        assert_eq!(top.len(), 1);
        let moov = top[0].1;
        let mvhd = child(moov, b"mvhd");
        assert_eq!(u32::from_be_bytes(mvhd[12..16].try_into().unwrap()), 30_000, "timescale");
        assert_eq!(u32::from_be_bytes(mvhd[16..20].try_into().unwrap()), 5_000, "duration: 5 frames of 1/30 s");
        let trak = child(moov, b"trak");
        assert!(boxes(trak).iter().all(|(k, _)| k != b"edts"), "no edit list");
        let stbl = child(child(child(trak, b"mdia"), b"minf"), b"stbl");
        assert_eq!(child(stbl, b"stts"), [0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 5, 0, 0, 3, 0xe8]);
        assert_eq!(child(stbl, b"stss"), [0, 0, 0, 0, 0, 0, 0, 3, 0, 0, 0, 1, 0, 0, 0, 3, 0, 0, 0, 5]);
        let stco = child(stbl, b"stco");
        assert_eq!(
            u32::from_be_bytes(stco[8..12].try_into().unwrap()),
            48,
            "the first sample right after mdat's header"
        );
        let stsd = child(stbl, b"stsd");
        let avc1 = child(&stsd[8..], b"avc1");
        assert_eq!(u16::from_be_bytes(avc1[24..26].try_into().unwrap()), 640);
        assert_eq!(u16::from_be_bytes(avc1[26..28].try_into().unwrap()), 480);
        let avcc = child(&avc1[78..], b"avcC");
        assert_eq!(&avcc[..6], &[1, 0x42, 0xc0, 0x1e, 0xff, 0xe1]);
        assert_eq!(&avcc[8..14], SPS);
    }

    #[test]
    fn the_header_is_an_ftyp_and_an_empty_mdat() {
        let h = header();
        assert_eq!(h.len() as u64, HEADER_LEN);
        let b = boxes(&h);
        assert_eq!(b[0].0, *b"ftyp");
        assert_eq!(b[1], (*b"mdat", &[][..]));
    }
}
