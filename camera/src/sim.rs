//! The simulated camera: real JPEG frames of the experiment, drawn from the robot hand's state as it is published
//! (`hand/state`): the palm, one finger per joint group curling as its joints close, and the object they grasp.
//!
//! Frames come on a fixed schedule of `fps` slots; the device counter is the slot's number, so a slot the
//! camera could not serve in time (a busy machine) is a gap in the counter, as a real camera's dropped frame is.
//! The capture stamp is the slot's time (the simulated exposure, on the camera's own schedule, however late a busy
//! machine gets to drawing it); the receive stamp is after its encoding.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use dexmouse_net::{RigKeys, Shutdown, subscribe, unix_now_ns};
use dexmouse_protocol::net::HandState;

use crate::{CameraError, CameraSource, Frame};

/// How the simulated camera runs.
#[derive(Debug, Clone, PartialEq)]
pub struct SimCameraConfig {
    /// Image size, pixels.
    pub width: u32,
    /// See `width`.
    pub height: u32,
    /// Frames per second.
    pub fps: f64,
    /// JPEG quality, 1..=100.
    pub quality: u8,
    /// Leave out every n-th frame, as a camera dropping frames would (its counter shows the gap).
    pub drop_every: Option<u64>,
}

impl SimCameraConfig {
    /// 640x480 at 30 Hz, quality 80, no drops: the paper's camera.
    pub fn new() -> Self {
        Self { width: 640, height: 480, fps: 30.0, quality: 80, drop_every: None }
    }

    fn validate(&self) -> Result<(), CameraError> {
        let ok = (16..=4096).contains(&self.width)
            && (16..=4096).contains(&self.height)
            && self.fps.is_finite()
            && (0.5..=240.0).contains(&self.fps)
            && (1..=100).contains(&self.quality)
            && self.drop_every.is_none_or(|n| n >= 2);
        if ok {
            Ok(())
        } else {
            Err(CameraError::Config(
                "sim camera: size 16..=4096, 0.5..=240 fps, quality 1..=100, drop every >= 2".into(),
            ))
        }
    }
}

impl Default for SimCameraConfig {
    fn default() -> Self {
        Self::new()
    }
}

/// The simulated camera, watching the rig's hand.
pub struct SimCamera {
    config: SimCameraConfig,
    hand: Arc<Mutex<Option<Vec<f32>>>>,
    _subscriber: Box<dyn std::any::Any + Send>,
    /// When slot 0 was (the first frame asked for).
    start: Option<Instant>,
    slot: u64,
    rgb: Vec<u8>,
}

impl SimCamera {
    /// A camera that draws the hand of `keys`' rig as `session` receives its state.
    pub fn new(config: SimCameraConfig, session: &dexmouse_net::Session, keys: &RigKeys) -> Result<Self, CameraError> {
        config.validate()?;
        let hand = Arc::new(Mutex::new(None));
        let sink = hand.clone();
        let subscriber = subscribe::<HandState, _>(session, &keys.hand_state(), move |rx| {
            if let Ok(mut h) = sink.lock() {
                *h = Some(rx.msg.positions_rad);
            }
        })?;
        let rgb = vec![0; config.width as usize * config.height as usize * 3];
        Ok(Self { config, hand, _subscriber: Box::new(subscriber), start: None, slot: 0, rgb })
    }

    /// The hand's joints as last received (none yet: an open hand).
    fn joints(&self) -> Vec<f32> {
        self.hand.lock().ok().and_then(|h| h.clone()).unwrap_or_default()
    }
}

impl CameraSource for SimCamera {
    fn next_frame(&mut self, shutdown: &Shutdown) -> Result<Option<Frame>, CameraError> {
        let period = Duration::from_secs_f64(1.0 / self.config.fps);
        loop {
            // The slot now due (served late if its time has just passed); one whose successor's time has come too
            // was missed while the machine was busy: a dropped frame.
            let start = *self.start.get_or_insert_with(Instant::now);
            let due = (start.elapsed().as_secs_f64() / period.as_secs_f64()).floor() as u64;
            self.slot = self.slot.max(due);
            let slot = self.slot;
            self.slot += 1;
            let slot_at = start + period.mul_f64(slot as f64);
            if shutdown.sleep_until(slot_at) {
                return Ok(None);
            }
            if self.config.drop_every.is_some_and(|n| slot % n == n - 1) {
                continue;
            }
            // Exposed at its slot's time, as a camera's own clock exposes on its schedule however late the host
            // gets to the frame (a busy machine wakes this thread late): the stamp is the slot's, not the wake-up's.
            let late_ns = u64::try_from(slot_at.elapsed().as_nanos()).unwrap_or(u64::MAX);
            let capture_ns = unix_now_ns().saturating_sub(late_ns);
            let joints = self.joints();
            draw_scene(&mut self.rgb, self.config.width, self.config.height, &joints, slot);
            let data = encode_jpeg(&self.rgb, self.config.width, self.config.height, self.config.quality)?;
            return Ok(Some(Frame {
                data,
                format: "jpeg",
                width: self.config.width,
                height: self.config.height,
                device_sequence: slot,
                capture_ns,
                received_ns: unix_now_ns(),
            }));
        }
    }

    fn source(&self) -> (&'static str, String) {
        ("sim", "sim:hand".into())
    }

    fn format(&self) -> (u32, u32, f64) {
        (self.config.width, self.config.height, self.config.fps)
    }

    fn stamp_meaning(&self) -> &'static str {
        "sim: the frame's slot on the camera's schedule (the simulated exposure), on the Unix clock"
    }
}

/// Encodes an RGB image as a baseline JPEG.
pub fn encode_jpeg(rgb: &[u8], width: u32, height: u32, quality: u8) -> Result<Vec<u8>, CameraError> {
    let mut out = Vec::with_capacity(rgb.len() / 8);
    let (w, h) = (u16::try_from(width), u16::try_from(height));
    let (Ok(w), Ok(h)) = (w, h) else { return Err(CameraError::Config(format!("{width}x{height} is too large"))) };
    jpeg_encoder::Encoder::new(&mut out, quality)
        .encode(rgb, w, h, jpeg_encoder::ColorType::Rgb)
        .map_err(|e| CameraError::Config(format!("encoding a {width}x{height} JPEG: {e}")))?;
    Ok(out)
}

/// Where the scene's parts are, in pixels, for an image of `width` x `height`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    /// The object's centre and radius.
    pub object: (f32, f32, f32),
    /// The palm: left, top, right, bottom.
    pub palm: (f32, f32, f32, f32),
    /// A finger segment's length and half its thickness.
    pub segment: (f32, f32),
}

impl Layout {
    /// The layout of an image of `width` x `height`.
    pub fn new(width: u32, height: u32) -> Self {
        let (w, h) = (width as f32, height as f32);
        Self {
            object: (0.5 * w, 0.72 * h, 0.13 * h),
            palm: (0.25 * w, 0.08 * h, 0.75 * w, 0.3 * h),
            segment: (0.11 * h, (0.025 * h).max(1.5)),
        }
    }
}

/// The fingers drawn: the hand's joints in up to this many groups (a finger per group).
pub const FINGERS: usize = 5;

/// How far a finger is closed, 0 (open) to 1 (on the object), from its joints' angles (rad): their mean over this.
pub const CLOSED_RAD: f32 = 1.2;

/// Each finger's two segments as (x0, y0, x1, y1) from its base on the palm, for `joints` (rad; closing is
/// positive). Finger `k` takes the joints `j` with `j * FINGERS / n == k`. Open, a finger hangs splayed away from the
/// hand's middle; as its joints close it turns toward the object, its distal segment ahead of its proximal one,
/// until its tip touches the object's surface.
pub fn finger_segments(layout: &Layout, joints: &[f32]) -> Vec<Vec<(f32, f32, f32, f32)>> {
    let (left, _, right, bottom) = layout.palm;
    let (ox, oy, r) = layout.object;
    let n = joints.len().max(FINGERS);
    let centre = 0.5 * (left + right);
    let unit = |(x, y): (f32, f32)| {
        let l = (x * x + y * y).sqrt().max(1e-6);
        (x / l, y / l)
    };
    (0..FINGERS)
        .map(|k| {
            let x = left + (k as f32 + 0.5) * (right - left) / FINGERS as f32;
            let bends: Vec<f32> =
                (0..n).filter(|j| j * FINGERS / n == k).map(|j| joints.get(j).copied().unwrap_or(0.0)).collect();
            let closed = (bends.iter().sum::<f32>() / bends.len().max(1) as f32 / CLOSED_RAD).clamp(0.0, 1.0);
            // Open: down, turned away from the middle by up to 0.6 rad; closed: at the object.
            let splay = 0.6 * (x - centre) / (0.5 * (right - left));
            let open = (splay.sin(), splay.cos());
            let to_object = (ox - x, oy - bottom);
            let reach = (to_object.0 * to_object.0 + to_object.1 * to_object.1).sqrt() - r;
            let at = unit(to_object);
            let towards = |t: f32| unit((open.0 + t * (at.0 - open.0), open.1 + t * (at.1 - open.1)));
            let seg = 0.5 * reach.max(1.0);
            let (d1, d2) = (towards(0.6 * closed), towards(closed));
            let (x1, y1) = (x + seg * d1.0, bottom + seg * d1.1);
            vec![(x, bottom, x1, y1), (x1, y1, x1 + seg * d2.0, y1 + seg * d2.1)]
        })
        .collect()
}

/// Draws the scene into `rgb` (`width` x `height`, 3 bytes a pixel): the background, the object, the palm and
/// the fingers for `joints`, and a strip of 16 blocks that shows `slot` in binary (so every frame differs).
pub fn draw_scene(rgb: &mut [u8], width: u32, height: u32, joints: &[f32], slot: u64) {
    let (w, h) = (width as usize, height as usize);
    let layout = Layout::new(width, height);
    for y in 0..h {
        let shade = 200 - (60 * y / h.max(1)) as u8;
        let row = &mut rgb[y * w * 3..(y + 1) * w * 3];
        for px in row.chunks_exact_mut(3) {
            px.copy_from_slice(&[shade, shade, shade.saturating_add(12)]);
        }
    }
    let (ox, oy, r) = layout.object;
    fill(rgb, w, h, (ox - r, oy - r, ox + r, oy + r), [200, 40, 40], |x, y| {
        (x - ox).powi(2) + (y - oy).powi(2) <= r * r
    });
    let (l, t, rr, b) = layout.palm;
    fill(rgb, w, h, (l, t, rr, b), [70, 80, 95], |_, _| true);
    let half = layout.segment.1;
    for finger in finger_segments(&layout, joints) {
        for (x0, y0, x1, y1) in finger {
            let bbox = (x0.min(x1) - half, y0.min(y1) - half, x0.max(x1) + half, y0.max(y1) + half);
            fill(rgb, w, h, bbox, [40, 50, 60], |x, y| distance_to_segment(x, y, (x0, y0, x1, y1)) <= half);
        }
    }
    let block = (w / 40).clamp(1, h.max(1));
    for bit in 0..16 {
        let on = slot >> bit & 1 == 1;
        let x0 = (bit * block * 2) as f32;
        let colour = if on { [250, 250, 250] } else { [20, 20, 20] };
        fill(rgb, w, h, (x0, h.saturating_sub(block) as f32, x0 + block as f32, h as f32), colour, |_, _| true);
    }
}

/// Paints the pixels of `bbox` (left, top, right, bottom) for which `inside(x, y)` holds (at pixel centres).
fn fill(
    rgb: &mut [u8],
    w: usize,
    h: usize,
    bbox: (f32, f32, f32, f32),
    colour: [u8; 3],
    inside: impl Fn(f32, f32) -> bool,
) {
    let clamp = |v: f32, max: usize| (v.max(0.0) as usize).min(max);
    let (x0, y0, x1, y1) = (clamp(bbox.0, w), clamp(bbox.1, h), clamp(bbox.2.ceil(), w), clamp(bbox.3.ceil(), h));
    for y in y0..y1 {
        for x in x0..x1 {
            if inside(x as f32 + 0.5, y as f32 + 0.5) {
                rgb[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&colour);
            }
        }
    }
}

fn distance_to_segment(x: f32, y: f32, (x0, y0, x1, y1): (f32, f32, f32, f32)) -> f32 {
    let (dx, dy) = (x1 - x0, y1 - y0);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 { (((x - x0) * dx + (y - y0) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
    ((x - x0 - t * dx).powi(2) + (y - y0 - t * dy).powi(2)).sqrt()
}
