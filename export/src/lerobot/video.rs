//! A camera's recorded JPEGs to H.264 (yuv420p, Constrained Baseline, no B-frames) with OpenH264, and the
//! per-channel image statistics LeRobot keeps, taken from the same decoded pictures.

use openh264::OpenH264API;
use openh264::encoder::{
    Encoder, EncoderConfig, FrameRate, FrameType, IntraFramePeriod, QpRange, RateControlMode, UsageType, VuiConfig,
};
use openh264::formats::{RgbSliceU8, YUVBuffer};
use zune_jpeg::JpegDecoder;
use zune_jpeg::zune_core::bytestream::ZCursor;
use zune_jpeg::zune_core::colorspace::ColorSpace;
use zune_jpeg::zune_core::options::DecoderOptions;

/// How the video is encoded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VideoConfig {
    /// Frames a second (the export's rate).
    pub fps: u32,
    /// A keyframe every `gop` frames (LeRobot's `g`; its default is 2, for fast seeking), and at every episode's
    /// first frame.
    pub gop: u32,
    /// The quantiser of every frame, 0 (best) to 51: H.264's QP, about as x264's CRF of the same number.
    pub qp: u8,
}

impl Default for VideoConfig {
    fn default() -> Self {
        Self { fps: 30, gop: 2, qp: 23 }
    }
}

/// Why a frame could not be encoded.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    /// A recorded frame is no JPEG this decoder reads.
    #[error("frame {frame}: not a readable JPEG ({reason})")]
    Jpeg {
        /// Its row in the episode.
        frame: usize,
        /// The decoder's reason.
        reason: String,
    },
    /// A frame's size differs from the camera's.
    #[error("frame {frame} is {got:?}, the camera's frames {want:?}")]
    Size {
        /// Its row in the episode.
        frame: usize,
        /// Its width and height.
        got: (usize, usize),
        /// The camera's.
        want: (usize, usize),
    },
    /// OpenH264 failed.
    #[error("H.264 encoder: {0}")]
    Encoder(String),
}

/// Per-channel statistics of a camera's pixels over one episode, from a 256-bin histogram of every 4th pixel in
/// each direction of every frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageHistogram {
    /// Per channel (R, G, B): how many sampled pixels have each value.
    pub bins: [[u64; 256]; 3],
    /// Frames seen.
    pub frames: u64,
}

impl Default for ImageHistogram {
    fn default() -> Self {
        Self { bins: [[0; 256]; 3], frames: 0 }
    }
}

impl ImageHistogram {
    /// Adds one RGB picture.
    pub fn add(&mut self, rgb: &[u8], width: usize, height: usize) {
        for y in (0..height).step_by(4) {
            for x in (0..width).step_by(4) {
                let p = (y * width + x) * 3;
                for c in 0..3 {
                    self.bins[c][usize::from(rgb[p + c])] += 1;
                }
            }
        }
        self.frames += 1;
    }

    /// Channel `c`'s quantile `q` (0..=1) of the values divided by 255, numpy's linear interpolation.
    pub fn quantile(&self, c: usize, q: f64) -> f64 {
        let n: u64 = self.bins[c].iter().sum();
        if n == 0 {
            return 0.0;
        }
        let pos = q * (n - 1) as f64;
        let (lo, frac) = (pos.floor() as u64, pos - pos.floor());
        let at = |rank: u64| -> f64 {
            let mut seen = 0;
            for (v, &count) in self.bins[c].iter().enumerate() {
                seen += count;
                if seen > rank {
                    return v as f64;
                }
            }
            255.0
        };
        let (a, b) = (at(lo), at((lo + 1).min(n - 1)));
        (a + (b - a) * frac) / 255.0
    }

    /// Channel `c`'s count, min, max, mean and std of the values divided by 255.
    pub fn moments(&self, c: usize) -> (u64, f64, f64, f64, f64) {
        let bins = &self.bins[c];
        let n: u64 = bins.iter().sum();
        if n == 0 {
            return (0, 0.0, 0.0, 0.0, 0.0);
        }
        let min = bins.iter().position(|&k| k > 0).unwrap_or(0) as f64 / 255.0;
        let max = bins.iter().rposition(|&k| k > 0).unwrap_or(0) as f64 / 255.0;
        let mean = bins.iter().enumerate().map(|(v, &k)| v as f64 * k as f64).sum::<f64>() / n as f64 / 255.0;
        let var =
            bins.iter().enumerate().map(|(v, &k)| (v as f64 / 255.0 - mean).powi(2) * k as f64).sum::<f64>() / n as f64;
        (n, min, max, mean, var.sqrt())
    }
}

/// Decodes a JPEG to RGB: (pixels, width, height).
pub fn decode_jpeg(jpeg: &[u8]) -> Result<(Vec<u8>, usize, usize), String> {
    let options = DecoderOptions::default().jpeg_set_out_colorspace(ColorSpace::RGB);
    let mut d = JpegDecoder::new_with_options(ZCursor::new(jpeg), options);
    let rgb = d.decode().map_err(|e| e.to_string())?;
    let (w, h) = d.dimensions().ok_or("no dimensions")?;
    if rgb.len() != w * h * 3 {
        return Err(format!("{} bytes for {w}x{h} RGB", rgb.len()));
    }
    Ok((rgb, w, h))
}

/// One camera's encoder: JPEGs in, H.264 access units (Annex B) out.
pub struct VideoEncoder {
    encoder: Encoder,
    size: (usize, usize),
    yuv: YUVBuffer,
}

impl VideoEncoder {
    /// An encoder for `width` × `height` pictures (both even).
    pub fn new(config: VideoConfig, width: usize, height: usize) -> Result<Self, VideoError> {
        // A constant quantiser (rate control off): every frame coded at the same quality, none skipped (a skipped
        // frame would shift every later frame's time), whatever the scene does.
        let settings = EncoderConfig::new()
            .usage_type(UsageType::CameraVideoRealTime)
            .rate_control_mode(RateControlMode::Off)
            .qp(QpRange::new(config.qp, config.qp))
            .max_frame_rate(FrameRate::from_hz(config.fps as f32))
            .skip_frames(false)
            .intra_frame_period(IntraFramePeriod::from_num_frames(config.gop))
            .vui(VuiConfig::bt601())
            .num_threads(1);
        let encoder = Encoder::with_api_config(OpenH264API::from_source(), settings)
            .map_err(|e| VideoError::Encoder(e.to_string()))?;
        Ok(Self { encoder, size: (width, height), yuv: YUVBuffer::new(width, height) })
    }

    /// Makes the next frame an IDR frame (an episode's first, so each episode decodes on its own).
    pub fn keyframe_next(&mut self) {
        self.encoder.force_intra_frame();
    }

    /// Encodes one RGB picture: the access unit, Annex B.
    pub fn encode(&mut self, rgb: &[u8], frame: usize) -> Result<Vec<u8>, VideoError> {
        let (w, h) = self.size;
        if rgb.len() != w * h * 3 {
            return Err(VideoError::Size { frame, got: (rgb.len() / 3, 1), want: self.size });
        }
        self.yuv.read_rgb8(RgbSliceU8::new(rgb, (w, h)));
        let stream = self.encoder.encode(&self.yuv).map_err(|e| VideoError::Encoder(e.to_string()))?;
        match stream.frame_type() {
            FrameType::Skip | FrameType::Invalid => {
                Err(VideoError::Encoder(format!("frame {frame} was not coded ({:?})", stream.frame_type())))
            }
            _ => Ok(stream.to_vec()),
        }
    }

    /// Decodes `jpeg`, adds it to `stats` and encodes it.
    pub fn encode_jpeg(
        &mut self,
        jpeg: &[u8],
        frame: usize,
        stats: &mut ImageHistogram,
    ) -> Result<Vec<u8>, VideoError> {
        let (rgb, w, h) = decode_jpeg(jpeg).map_err(|reason| VideoError::Jpeg { frame, reason })?;
        if (w, h) != self.size {
            return Err(VideoError::Size { frame, got: (w, h), want: self.size });
        }
        stats.add(&rgb, w, h);
        self.encode(&rgb, frame)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_statistics_match_a_direct_computation() {
        let (w, h) = (8, 8);
        let rgb: Vec<u8> = (0..w * h).flat_map(|i| [(i * 3) as u8, 255 - i as u8, 7]).collect();
        let mut s = ImageHistogram::default();
        s.add(&rgb, w, h);
        // Every 4th pixel each way: (0,0), (0,4), (4,0), (4,4): pixels 0, 4, 32, 36.
        let red: Vec<f64> = [0usize, 4, 32, 36].iter().map(|&i| (i * 3) as f64 / 255.0).collect();
        let (n, min, max, mean, std) = s.moments(0);
        assert_eq!(n, 4);
        assert_eq!((min, max), (0.0, 108.0 / 255.0));
        let m = red.iter().sum::<f64>() / 4.0;
        assert!((mean - m).abs() < 1e-12);
        let sd = (red.iter().map(|v| (v - m).powi(2)).sum::<f64>() / 4.0).sqrt();
        assert!((std - sd).abs() < 1e-12);
        // numpy.quantile([0, 12, 96, 108], 0.5) = 54.
        assert!((s.quantile(0, 0.5) - 54.0 / 255.0).abs() < 1e-12);
        assert_eq!(s.quantile(2, 0.99), 7.0 / 255.0);
        assert_eq!(s.quantile(0, 0.0), 0.0);
        assert_eq!(s.quantile(0, 1.0), 108.0 / 255.0);
    }
}
