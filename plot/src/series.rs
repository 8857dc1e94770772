//! What a plot shows, read from an episode's MCAP file: per glove finger the operator's and the robot's positions,
//! the rendered force and where feedback engaged; the glove-to-feedback latency; each camera's frame times. No
//! drawing here: bytes in, time series out.

use std::collections::BTreeMap;

use dexmouse_recorder::cdr::{CdrError, CdrReader};

/// The glove's five actuators, in the recording's order.
pub const FINGERS: [&str; 5] = ["index", "middle", "ring", "little", "thumb flexion"];

/// Degrees per glove tick (4096 ticks a turn).
pub const DEG_PER_TICK: f64 = 360.0 / 4096.0;

/// One glove finger over the episode; times in seconds from the episode's first message.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Finger {
    /// The operator's finger (the actuator's position), degrees.
    pub operator_deg: Vec<(f64, f64)>,
    /// The robot's finger in the glove's frame (from the feedback), degrees; empty if no robot finger maps to it.
    pub robot_deg: Vec<(f64, f64)>,
    /// The feedback current the glove rendered, mA.
    pub force_ma: Vec<(f64, f64)>,
    /// Spans (from, to) in which the glove rendered force on this finger.
    pub engaged: Vec<(f64, f64)>,
}

/// One camera's frames.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CameraTimes {
    /// Time since the previous frame's capture, ms, at each frame.
    pub interval_ms: Vec<(f64, f64)>,
    /// Capture to receive by the camera agent, ms.
    pub capture_to_receive_ms: Vec<(f64, f64)>,
    /// Frames the camera's own sequence skipped.
    pub dropped: u64,
}

/// Everything one plot shows.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EpisodePlot {
    /// The rig the episode was recorded on.
    pub rig: String,
    /// The span of the episode's messages, s.
    pub duration_s: f64,
    /// Per glove finger, in [`FINGERS`] order.
    pub fingers: Vec<Finger>,
    /// A glove frame's arrival at the edge to the robot's feedback for it, ms (both on the recorder's corrected
    /// clock), at each feedback message.
    pub feedback_latency_ms: Vec<(f64, f64)>,
    /// Per camera name.
    pub cameras: BTreeMap<String, CameraTimes>,
    /// Messages that did not decode (counted, skipped).
    pub undecoded: u64,
}

/// Why an episode could not be plotted.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The file is no MCAP this reads.
    #[error("{0}")]
    Mcap(String),
    /// The file has no glove stream: nothing to plot.
    #[error("no glove/state messages: is this a DEX-Mouse episode?")]
    Empty,
    /// Drawing or writing the image failed.
    #[error("{0}")]
    Draw(String),
}

/// The fields of a `dexmouse_msgs/msg/GloveState` a plot needs.
struct GloveState {
    seq: u32,
    position_ticks: [i32; 5],
    goal_current_ma: [u16; 5],
    engaged_mask: u8,
}

fn glove_state(data: &[u8]) -> Result<GloveState, CdrError> {
    let mut r = CdrReader::new(data)?;
    r.header()?;
    let _stream_seq = r.u64()?;
    let _device = r.u32()?;
    let seq = r.u32()?;
    let _glove_time_us = r.u64()?;
    let mut position_ticks = [0; 5];
    for p in &mut position_ticks {
        *p = r.i32()?;
    }
    for _ in 0..5 {
        r.i32()?; // velocity
    }
    for _ in 0..5 {
        r.u16()?; // present current
    }
    let mut goal_current_ma = [0; 5];
    for g in &mut goal_current_ma {
        *g = r.u16()?;
    }
    for _ in 0..5 {
        r.i32()?; // penetration
    }
    r.u16()?; // thumb abduction raw
    r.u32()?; // thumb abduction (float32)
    r.u32()?; // feedback seq
    let engaged_mask = r.u8()?;
    Ok(GloveState { seq, position_ticks, goal_current_ma, engaged_mask })
}

/// The fields of a `dexmouse_msgs/msg/ForceFeedback`.
struct Feedback {
    glove_seq: u32,
    has: [bool; 5],
    robot_ticks: [i32; 5],
}

fn feedback(data: &[u8]) -> Result<Feedback, CdrError> {
    let mut r = CdrReader::new(data)?;
    r.header()?;
    let _stream_seq = r.u64()?;
    let glove_seq = r.u32()?;
    let _glove_stamp_ns = r.u64()?;
    let mut has = [false; 5];
    for h in &mut has {
        *h = r.u8()? != 0;
    }
    let mut robot_ticks = [0; 5];
    for t in &mut robot_ticks {
        *t = r.i32()?;
    }
    Ok(Feedback { glove_seq, has, robot_ticks })
}

/// `dexmouse_msgs/msg/CameraFrameTiming`: capture stamp, receive stamp, the device's sequence.
fn camera_timing(data: &[u8]) -> Result<(u64, u64, u64), CdrError> {
    let mut r = CdrReader::new(data)?;
    let (capture_ns, _) = r.header()?;
    let _seq = r.u64()?;
    let received_ns = r.u64()?;
    let device_sequence = r.u64()?;
    Ok((capture_ns, received_ns, device_sequence))
}

/// The rig and the stream of a recorded topic: `/dexmouse/<rig>/<stream>`.
fn split_topic(topic: &str) -> Option<(&str, &str)> {
    topic.strip_prefix("/dexmouse/")?.split_once('/')
}

/// Reads what a plot shows from an episode's MCAP bytes.
pub fn read(mcap_bytes: &[u8]) -> Result<EpisodePlot, PlotError> {
    let stream = mcap::MessageStream::new(mcap_bytes).map_err(|e| PlotError::Mcap(e.to_string()))?;
    let mut plot = EpisodePlot::default();
    let mut gloves: Vec<(u64, GloveState)> = Vec::new();
    let mut feedbacks: Vec<(u64, Feedback)> = Vec::new();
    let mut cameras: BTreeMap<String, Vec<(u64, u64, u64)>> = BTreeMap::new();
    let (mut first, mut last) = (u64::MAX, 0);
    for msg in stream {
        let msg = msg.map_err(|e| PlotError::Mcap(e.to_string()))?;
        let Some((rig, name)) = split_topic(&msg.channel.topic) else { continue };
        if plot.rig.is_empty() {
            plot.rig = rig.to_owned();
        } else if plot.rig != rig {
            continue;
        }
        first = first.min(msg.publish_time);
        last = last.max(msg.publish_time);
        let t = msg.publish_time;
        let decoded = match name {
            "glove/state" => glove_state(&msg.data).map(|g| gloves.push((t, g))),
            "glove/feedback" => feedback(&msg.data).map(|f| feedbacks.push((t, f))),
            s if s.starts_with("camera/") && s.ends_with("/timing") => {
                let camera = s["camera/".len()..s.len() - "/timing".len()].to_owned();
                camera_timing(&msg.data).map(|c| cameras.entry(camera).or_default().push(c))
            }
            _ => Ok(()),
        };
        if decoded.is_err() {
            plot.undecoded += 1;
        }
    }
    if gloves.is_empty() {
        return Err(PlotError::Empty);
    }
    gloves.sort_by_key(|(t, _)| *t);
    feedbacks.sort_by_key(|(t, _)| *t);
    let s = |t_ns: u64| t_ns.saturating_sub(first) as f64 / 1e9;
    plot.duration_s = s(last);
    plot.fingers = vec![Finger::default(); 5];
    for (i, f) in plot.fingers.iter_mut().enumerate() {
        let mut open: Option<f64> = None;
        for (t, g) in &gloves {
            f.operator_deg.push((s(*t), f64::from(g.position_ticks[i]) * DEG_PER_TICK));
            f.force_ma.push((s(*t), f64::from(g.goal_current_ma[i])));
            match (g.engaged_mask & (1 << i) != 0, open) {
                (true, None) => open = Some(s(*t)),
                (false, Some(from)) => {
                    f.engaged.push((from, s(*t)));
                    open = None;
                }
                _ => {}
            }
        }
        if let Some(from) = open {
            f.engaged.push((from, s(gloves[gloves.len() - 1].0)));
        }
        f.robot_deg = feedbacks
            .iter()
            .filter(|(_, fb)| fb.has[i])
            .map(|(t, fb)| (s(*t), f64::from(fb.robot_ticks[i]) * DEG_PER_TICK))
            .collect();
    }
    // The glove frame each feedback answers, by its sequence number.
    let arrival: BTreeMap<u32, u64> = gloves.iter().map(|(t, g)| (g.seq, *t)).collect();
    plot.feedback_latency_ms = feedbacks
        .iter()
        .filter_map(|(t, fb)| {
            let at = *arrival.get(&fb.glove_seq)?;
            Some((s(*t), (i128::from(*t) - i128::from(at)) as f64 / 1e6))
        })
        .collect();
    for (name, mut frames) in cameras {
        frames.sort_by_key(|f| f.0);
        let mut c = CameraTimes::default();
        for pair in frames.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            c.interval_ms.push((s(b.0), (b.0 - a.0) as f64 / 1e6));
            c.dropped += b.2.saturating_sub(a.2).saturating_sub(1);
        }
        c.capture_to_receive_ms = frames.iter().map(|f| (s(f.0), f.1.saturating_sub(f.0) as f64 / 1e6)).collect();
        plot.cameras.insert(name, c);
    }
    Ok(plot)
}
