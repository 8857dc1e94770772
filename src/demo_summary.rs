//! The demo's summary: read from every agent's stats file and the recording, printed, written as JSON.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context;
use dexmouse_net::contracts::{
    ArmCounters, ArmValues, CameraCounters, EdgeCounters, EdgeLatency, RECORDING_NOTE, RecorderCounters, RobotCounters,
    RobotLatency, RobotValues, SimGloveCounters,
};
use dexmouse_net::telemetry::AgentStats;
use serde::Serialize;

use super::{DemoArgs, DemoMode};

/// The summary the demo prints, and writes as JSON with `--summary`.
#[derive(Debug, Serialize)]
pub struct Summary {
    /// Seconds the grasp ran.
    pub seconds: f64,
    /// Whether force feedback was on.
    pub feedback: bool,
    /// The hand profile.
    pub hand: String,
    /// State frames the simulated glove sent.
    pub glove_sent_frames: u64,
    /// Glove frames the edge received and published.
    pub glove_frames: u64,
    /// Hand commands the robot agent wrote to the hand.
    pub hand_commands: u64,
    /// Glove frames a newer one replaced before the hand was commanded (a hand slower than the glove).
    pub glove_superseded: u64,
    /// Feedback messages the robot agent published.
    pub feedback_frames: u64,
    /// Feedback messages the edge wrote to the glove.
    pub feedback_written: u64,
    /// Feedback the edge dropped as older than the glove's feedback timeout when it arrived (the safety behaviour:
    /// it describes a robot the operator's hand has moved on from).
    pub feedback_stale: u64,
    /// Glove frames during which an actuator rendered force.
    pub feedback_engaged_frames: u64,
    /// Times the edge released the glove's force because feedback stopped.
    pub feedback_releases: u64,
    /// Of those, the ones while the glove kept streaming: feedback that went missing (a release because the glove
    /// itself paused is the safety behaviour, not a loss).
    pub feedback_releases_while_streaming: u64,
    /// Control cycles the glove's loop missed (it reports them in its frames): frames never sent, not lost.
    pub glove_missed_deadlines: u64,
    /// Glove-link frames skipped as corrupt (at the edge).
    pub link_errors: u64,
    /// Drops: glove sequence gaps at the edge and the robot, the recorder's queue drops and its streams' sequence
    /// gaps, feedback lost between robot and edge, port write errors, joint faults.
    pub drops: BTreeMap<String, u64>,
    /// Latency percentiles in µs: `glove_to_hand` (edge receive → hand command written), split into
    /// `glove_to_robot` (→ the robot's receive callback) and `robot_to_hand` (callback → command written);
    /// `feedback_to_port` (edge receive → feedback written to the glove's port), of which `robot_to_port` is the
    /// way back (the robot's stamp of the feedback → written) and `robot_to_edge` its hop (→ the edge's receive
    /// callback); `force_loop` (edge receive → the glove reports the force applied; includes the wait for the
    /// glove's next cycle).
    pub latency_us: BTreeMap<String, u64>,
    /// The largest penetration of an operator finger past the robot's (blocked) finger, in ticks.
    pub max_penetration_ticks: f64,
    /// The recording.
    pub recording: String,
    /// Messages in the recording, by topic.
    pub recorded_messages: BTreeMap<String, u64>,
    /// Messages the agents published, by topic.
    pub published_messages: BTreeMap<String, u64>,
    /// Peak resident memory by agent, MiB.
    pub peak_rss_mb: BTreeMap<String, f64>,
    /// CPU time by agent over the whole run (start-up included), user and system, s.
    pub cpu_s: BTreeMap<String, f64>,
    /// attached or teleop.
    pub mode: String,
    /// `tcp`, or `tls` with `--tls` (a paired rig: mutual TLS and access control); `tcp+udp` or
    /// `tls+quic-datagram` with `--datagram` (the real-time streams over the datagram twin).
    pub transport: String,
    /// Teleop: the distance between the tip's target and its measured position at each IK solve, p99 (mm).
    pub arm_tracking_error_mm_p99: Option<f64>,
    /// Teleop: the same, median (mm).
    pub arm_tracking_error_mm_p50: Option<f64>,
    /// Teleop: IK solve time, median (µs).
    pub ik_solve_us_p50: Option<f64>,
    /// Teleop: IK solve time, p99 (µs).
    pub ik_solve_us_p99: Option<f64>,
    /// Teleop: IK solves.
    pub ik_solves: Option<u64>,
    /// Teleop: IK solves without a solution.
    pub ik_failures: Option<u64>,
    /// Teleop: arm commands sent (at the arm's rate) and how many cycles ran late.
    pub arm_cycles: Option<u64>,
    /// Teleop: cycles that started after their time.
    pub arm_late_cycles: Option<u64>,
    /// Teleop: times the arm went into fault (teleoperation held).
    pub arm_faults: Option<u64>,
    /// Teleop through a real protocol (`--kortex-sim`): what the link to the arm counted (refreshes, missed and
    /// late feedback, error frames, keep-alive failures).
    pub arm_link: BTreeMap<String, u64>,
    /// The simulated camera's frames published (none with `--no-camera`).
    pub camera_frames: Option<u64>,
    /// Its frames dropped at the "device" (slots the simulated camera missed on a busy machine).
    pub camera_device_drops: Option<u64>,
    /// What the demo's stall witness saw while the agents ran: times a CPU did not run a real-time thread for
    /// 20 ms or more (`dexmouse_rt::stalls`).
    pub machine_stalls: MachineStalls,
    /// With `--console-http` or `--console-foxglove`: what the console counted and cost.
    pub console: Option<ConsoleFigures>,
}

/// The console's figures over the demo (`--console-http`, `--console-foxglove`).
#[derive(Debug, Serialize)]
pub struct ConsoleFigures {
    /// Samples it took in.
    pub received: u64,
    /// Samples it dropped because its queue was full (the rig is never slowed for it).
    pub dropped: u64,
    /// Its CPU time, s (user and system).
    pub cpu_s: f64,
    /// Its peak memory, MiB.
    pub peak_rss_mb: f64,
    /// With `--console-foxglove`: messages sent on to subscribed Foxglove channels.
    pub foxglove_forwarded: Option<u64>,
    /// With `--console-foxglove`: samples its Foxglove bridge dropped because its queue was full.
    pub foxglove_dropped: Option<u64>,
}

/// The machine's own stalls during the demo, as its witness saw them (one real-time thread pinned to each CPU).
#[derive(Debug, Default, Serialize)]
pub struct MachineStalls {
    /// Wake-ups 20 ms or more late.
    pub count: u64,
    /// Of those, 50 ms or more late.
    pub at_least_50ms: u64,
    /// The latest wake-up's lateness, ms.
    pub longest_ms: f64,
    /// All stalls together, ms.
    pub total_ms: f64,
    /// Whether the witness ran under SCHED_FIFO (else it also sees the wait for a CPU that busy tasks hold).
    pub realtime: bool,
}

impl From<&dexmouse_rt::stalls::Stalls> for MachineStalls {
    fn from(s: &dexmouse_rt::stalls::Stalls) -> Self {
        Self {
            count: s.count,
            at_least_50ms: s.at_least(std::time::Duration::from_millis(50)),
            longest_ms: s.longest.as_secs_f64() * 1e3,
            total_ms: s.total.as_secs_f64() * 1e3,
            realtime: s.realtime,
        }
    }
}

pub(super) fn summarise(
    args: &DemoArgs,
    stats: &BTreeMap<&str, AgentStats>,
    stalls: &dexmouse_rt::stalls::Stalls,
) -> anyhow::Result<Summary> {
    let mut summary = summary_from_stats(args, stats)?;
    summary.machine_stalls = stalls.into();
    summary.recorded_messages = dexmouse_recorder::read::message_counts(Path::new(&summary.recording))?;
    Ok(summary)
}

/// The summary from the agents' stats (all but the recording's message counts). Every counter, value and latency
/// it reads must be there: a missing one is an error naming the agent and the entry, never a 0.
pub(super) fn summary_from_stats(args: &DemoArgs, stats: &BTreeMap<&str, AgentStats>) -> anyhow::Result<Summary> {
    let get = |agent: &str| stats.get(agent).with_context(|| format!("the demo has no stats from the {agent}"));
    let (edge, robot, glove, recorder) = (get("edge")?, get("robot")?, get("sim-glove")?, get("recorder")?);
    let (edge_c, edge_l) = (EdgeCounters::from_stats(edge)?, EdgeLatency::from_stats(edge)?);
    let robot_c = RobotCounters::from_stats(robot)?;
    let (robot_l, robot_v) = (RobotLatency::from_stats(robot)?, RobotValues::from_stats(robot)?);
    let glove_c = SimGloveCounters::from_stats(glove)?;
    let recorder_c = RecorderCounters::from_stats(recorder)?;
    let recording = recorder.note(RECORDING_NOTE)?.to_owned();
    let camera = match args.no_camera {
        false => Some(CameraCounters::from_stats(get(super::CAMERA_AGENT)?)?),
        true => None,
    };
    // The arm's entries exist only in teleop mode (the robot agent drives an arm), and must then.
    let arm = match args.mode {
        DemoMode::Teleop => Some((ArmCounters::from_stats(robot)?, ArmValues::from_stats(robot)?)),
        DemoMode::Attached => None,
    };
    let mut published_messages = BTreeMap::new();
    for s in stats.values() {
        for (k, v) in &s.published {
            published_messages.insert(format!("/{k}"), *v);
        }
    }
    let mut latency_us = BTreeMap::new();
    let sources = [
        ("glove_to_hand", robot_l.glove_to_hand),
        ("glove_to_robot", robot_l.glove_to_robot),
        ("robot_to_hand", robot_l.robot_to_hand),
        ("force_loop", edge_l.force_loop),
        ("feedback_to_port", edge_l.feedback_to_port),
        ("robot_to_port", edge_l.robot_to_port),
        ("robot_to_edge", edge_l.robot_to_edge),
        ("edge_receive_to_put", edge_l.receive_to_put),
    ];
    for (name, l) in sources {
        latency_us.insert(format!("{name}_p50"), l.p50_us);
        latency_us.insert(format!("{name}_p99"), l.p99_us);
        latency_us.insert(format!("{name}_max"), l.max_us);
    }
    let drops = BTreeMap::from([
        ("edge_glove_seq_gaps".to_owned(), edge_c.seq_gaps),
        ("robot_glove_seq_gaps".to_owned(), robot_c.glove_seq_gaps),
        ("recorder_queue".to_owned(), recorder_c.dropped),
        ("edge_feedback_write_errors".to_owned(), edge_c.write_errors),
        ("robot_hand_joint_faults".to_owned(), robot_c.joint_faults),
        // Feedback the robot published that never reached the edge (the last few may still be in flight when the
        // edge stops first).
        ("feedback_lost".to_owned(), robot_c.feedback_published.saturating_sub(edge_c.feedback_received)),
        ("recording_gaps".to_owned(), recorder_c.gaps),
    ]);
    Ok(Summary {
        seconds: args.seconds,
        feedback: !args.no_feedback,
        hand: args.hand.clone(),
        glove_sent_frames: glove_c.state_frames,
        glove_frames: edge_c.glove_published,
        hand_commands: robot_c.hand_commands,
        glove_superseded: robot_c.glove_superseded,
        feedback_frames: robot_c.feedback_published,
        feedback_written: edge_c.feedback_written,
        feedback_stale: edge_c.feedback_stale,
        feedback_engaged_frames: glove_c.engaged_frames,
        feedback_releases: edge_c.releases,
        feedback_releases_while_streaming: edge_c.releases_while_streaming,
        glove_missed_deadlines: glove_c.loop_overruns,
        link_errors: edge_c.frame_errors + edge_c.decode_errors,
        drops,
        latency_us,
        max_penetration_ticks: robot_v.max_penetration_ticks,
        recording,
        recorded_messages: BTreeMap::new(),
        published_messages,
        peak_rss_mb: stats.iter().map(|(k, s)| ((*k).to_owned(), s.peak_rss_mb)).collect(),
        cpu_s: stats.iter().map(|(k, s)| ((*k).to_owned(), s.cpu_s)).collect(),
        mode: args.mode.name().to_owned(),
        transport: match (args.tls, args.datagram) {
            (false, false) => "tcp",
            (true, false) => "tls",
            (false, true) => "tcp+udp",
            (true, true) => "tls+quic-datagram",
        }
        .to_owned(),
        arm_tracking_error_mm_p99: arm.map(|(_, v)| v.arm_tracking_error_mm_p99),
        arm_tracking_error_mm_p50: arm.map(|(_, v)| v.arm_tracking_error_mm_p50),
        ik_solve_us_p50: arm.map(|(_, v)| v.ik_solve_us_p50),
        ik_solve_us_p99: arm.map(|(_, v)| v.ik_solve_us_p99),
        ik_solves: arm.map(|(c, _)| c.ik_solves),
        ik_failures: arm.map(|(c, _)| c.ik_failures),
        arm_cycles: arm.map(|(c, _)| c.arm_cycles),
        arm_late_cycles: arm.map(|(c, _)| c.arm_late_cycles),
        arm_faults: arm.map(|(c, _)| c.arm_faults),
        arm_link: robot
            .counters
            .iter()
            .filter_map(|(k, v)| k.strip_prefix("arm_link_").map(|k| (k.to_owned(), *v)))
            .collect(),
        camera_frames: camera.map(|c| c.frames),
        camera_device_drops: camera.map(|c| c.device_drops),
        machine_stalls: MachineStalls::default(),
        console: match stats.get("console") {
            Some(c) => Some(ConsoleFigures {
                received: c.counter("received")?,
                dropped: c.counter("dropped")?,
                cpu_s: c.value("cpu_s")?,
                peak_rss_mb: c.peak_rss_mb,
                foxglove_forwarded: c.counters.get("foxglove_forwarded").copied(),
                foxglove_dropped: c.counters.get("foxglove_dropped").copied(),
            }),
            None => None,
        },
    })
}

pub(super) fn print_summary(s: &Summary) {
    println!(
        "DEX-Mouse demo ({}, over {}): {:.1} s, hand {}, force feedback {}",
        s.mode,
        s.transport,
        s.seconds,
        s.hand,
        if s.feedback { "on" } else { "off" }
    );
    println!(
        "  glove frames   sent {} -> received at edge {} -> hand commands {}{}; the glove missed {} deadlines",
        s.glove_sent_frames,
        s.glove_frames,
        s.hand_commands,
        if s.glove_superseded > 0 {
            format!(" (and {} superseded by a newer frame while the hand's bus was busy)", s.glove_superseded)
        } else {
            String::new()
        },
        s.glove_missed_deadlines
    );
    println!(
        "  feedback       published {} -> written to glove {} ({} too old to write); engaged in {} glove frames; \
         releases {} ({} while the glove streamed)",
        s.feedback_frames,
        s.feedback_written,
        s.feedback_stale,
        s.feedback_engaged_frames,
        s.feedback_releases,
        s.feedback_releases_while_streaming
    );
    println!("  link errors    {} corrupt frames skipped", s.link_errors);
    println!("  drops          {}", s.drops.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", "));
    let l = |k: &str| s.latency_us.get(k).copied().unwrap_or(0);
    println!(
        "  latency        glove->hand p50 {} us, p99 {} us (edge->robot callback {} / {}, callback->hand {} / {})",
        l("glove_to_hand_p50"),
        l("glove_to_hand_p99"),
        l("glove_to_robot_p50"),
        l("glove_to_robot_p99"),
        l("robot_to_hand_p50"),
        l("robot_to_hand_p99")
    );
    println!(
        "                 feedback at the glove's port p50 {} us, p99 {} us (robot->port {} / {})",
        l("feedback_to_port_p50"),
        l("feedback_to_port_p99"),
        l("robot_to_port_p50"),
        l("robot_to_port_p99")
    );
    println!(
        "                 force loop (glove frame to force applied) p50 {} us, p99 {} us",
        l("force_loop_p50"),
        l("force_loop_p99")
    );
    let m = &s.machine_stalls;
    println!(
        "  machine        {} stalls of 20 ms or more ({} of 50 ms or more, longest {:.1} ms){}",
        m.count,
        m.at_least_50ms,
        m.longest_ms,
        if m.realtime { ": a CPU that did not run a real-time thread" } else { ", seen by a normal-priority thread" }
    );
    println!("  penetration    max {:.0} ticks past the robot's finger", s.max_penetration_ticks);
    if let Some(c) = &s.console {
        println!(
            "  console        {} samples taken in, {} dropped; {:.2} s of CPU, peak {:.1} MiB",
            c.received, c.dropped, c.cpu_s, c.peak_rss_mb
        );
        if let (Some(forwarded), Some(dropped)) = (c.foxglove_forwarded, c.foxglove_dropped) {
            println!("  foxglove       {forwarded} messages to subscribed channels, {dropped} samples dropped");
        }
    }
    if let (Some(solves), Some(failures)) = (s.ik_solves, s.ik_failures) {
        let f = |v: Option<f64>| v.map_or("-".to_owned(), |v| format!("{v:.1}"));
        println!(
            "  arm (teleop)   IK {solves} solves, {failures} failures, solve p50 {} us, p99 {} us; tracking error p50 {} mm, p99 {} mm",
            f(s.ik_solve_us_p50),
            f(s.ik_solve_us_p99),
            f(s.arm_tracking_error_mm_p50),
            f(s.arm_tracking_error_mm_p99)
        );
        println!(
            "                 {} arm cycles, {} late; the arm faulted {} times",
            s.arm_cycles.unwrap_or(0),
            s.arm_late_cycles.unwrap_or(0),
            s.arm_faults.unwrap_or(0)
        );
        if !s.arm_link.is_empty() {
            let link: Vec<String> = s.arm_link.iter().map(|(k, v)| format!("{k} {v}")).collect();
            println!("                 Kortex link: {}", link.join(", "));
        }
    }
    if let (Some(frames), Some(drops)) = (s.camera_frames, s.camera_device_drops) {
        println!("  camera         {frames} frames published, {drops} slots missed at the simulated camera");
    }
    println!("  recording      {}", s.recording);
    for (topic, n) in &s.recorded_messages {
        let published = s.published_messages.get(topic).map(|p| format!(" (published {p})")).unwrap_or_default();
        println!("                 {topic}: {n}{published}");
    }
    println!(
        "  peak memory    {}",
        s.peak_rss_mb.iter().map(|(k, v)| format!("{k} {v:.1} MiB")).collect::<Vec<_>>().join(", ")
    );
    println!(
        "  cpu time       {}",
        s.cpu_s.iter().map(|(k, v)| format!("{k} {v:.2} s")).collect::<Vec<_>>().join(", ")
    );
}
