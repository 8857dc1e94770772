//! `dexmouse replay EPISODE.mcap --rig R`: sends an episode's recorded hand (and arm) commands back to a robot
//! agent, at their recorded pace, to check a recording on the robot or a robot on a recording.
//!
//! Hold-safe: it switches the robot to replay mode (the hand blends from where it is to the first command and
//! every command passes its safety limits; the arm follows its commands from where it is within its velocity and
//! acceleration limits; the glove renders no force), sends the commands, and switches the robot to hold at the
//! end, on Ctrl-C, or on any error. A robot that stops hearing commands holds by itself after its stale time.
//!
//! The arm ends where the recording's arm ended: its follower is velocity-limited, so an arm that fell behind (a
//! replay faster than the arm can move, or commands that came late and all at once) would stop short when the
//! last target went stale. After the last command the replay sends the last arm target again, as a target to
//! hold (no velocity), until the arm's command is within [`ARM_SETTLED_RAD`] of it or [`ARM_SETTLE_TIMEOUT`]
//! passed, and says which.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::Args;
use dexmouse_net::contracts::HandInfo;
use dexmouse_net::zenoh::Wait;
use dexmouse_net::{Qos, Shutdown, TypedPublisher, ZenohArgs, subscribe, unix_now_ns};
use dexmouse_protocol::net::{ArmState, HandCommand, Mode, ReplayCommand};

/// How close (every joint) the arm's command must come to the recording's last arm target before the replay holds.
const ARM_SETTLED_RAD: f64 = 1e-3;
/// How long the replay waits for the arm to reach the recording's last arm target.
const ARM_SETTLE_TIMEOUT: Duration = Duration::from_secs(10);
/// How often the last arm target is sent again while the arm comes to it (well within the robot's stale time).
const ARM_SETTLE_RESEND: Duration = Duration::from_millis(20);
/// With no arm state within this time after the last command the robot has no arm: nothing to wait for.
const ARM_STATE_WAIT: Duration = Duration::from_secs(1);

/// Flags of `replay`.
#[derive(Args)]
pub struct ReplayArgs {
    /// The episode's MCAP file.
    episode: PathBuf,
    /// The rig whose robot to drive (default: the bundle's, with --rig-dir).
    #[arg(long)]
    rig: Option<String>,
    /// Play faster (2) or slower (0.5) than recorded.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// The rig an episode was recorded on, from its topics (`/dexmouse/<rig>/...`).
fn recorded_rig(path: &std::path::Path) -> anyhow::Result<String> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    mcap::MessageStream::new(&bytes)?
        .filter_map(Result::ok)
        .find_map(|m| m.channel.topic.strip_prefix("/dexmouse/")?.strip_suffix("/hand/command").map(str::to_owned))
        .with_context(|| format!("{}: no hand/command stream to replay", path.display()))
}

/// What the robot did with the replayed commands, from its `hand/command` stream.
#[derive(Default)]
struct Echo {
    commands: u64,
    /// The largest difference between a replayed target and what the robot commanded for it (its limits and the
    /// blend), rad.
    max_change_rad: f64,
}

/// `dexmouse replay`.
pub fn replay(args: ReplayArgs, shutdown: &Shutdown) -> anyhow::Result<()> {
    if !(args.speed.is_finite() && args.speed > 0.0 && args.speed <= 10.0) {
        bail!("--speed {} is not within (0, 10]", args.speed);
    }
    let recorded = recorded_rig(&args.episode)?;
    let episode = dexmouse_export::episode::read(&args.episode, &recorded)?;
    let commands = episode.hand_command;
    if commands.times_ns.is_empty() {
        bail!("{}: no hand commands", args.episode.display());
    }
    let keys = args.zenoh.rig_keys(args.rig.as_deref())?;
    let session = args.zenoh.open()?;
    let result = (|| -> anyhow::Result<()> {
        // The robot's hand must be the recording's: the same joints, by name.
        let info: HandInfo = dexmouse_net::presence::ask_agent(
            &session,
            &keys,
            dexmouse_net::keys::agents::ROBOT,
            &keys.hand_info(),
            None,
            Duration::from_secs(10),
            "robot agent",
        )?;
        if !commands.names.is_empty() && commands.names != info.joint_names {
            bail!(
                "the robot's {} hand has joints {:?}; the recording's commands are for {:?}",
                info.profile,
                info.joint_names,
                commands.names
            );
        }
        let mut publisher = TypedPublisher::<ReplayCommand>::declare(&session, &keys.replay_command(), Qos::Control)?;
        let echo = std::sync::Arc::new(std::sync::Mutex::new((Echo::default(), Vec::<(u64, Vec<f32>)>::new())));
        let (_sub, _) = {
            let echo = echo.clone();
            subscribe::<HandCommand, _>(&session, &keys.hand_command(), move |rx| {
                let mut e = echo.lock().unwrap_or_else(|p| p.into_inner());
                // A replayed command's echo has no glove frame; pair it with the newest target sent.
                if rx.msg.glove_seq == 0 && rx.msg.glove_stamp_ns == 0 {
                    if let Some((_, sent)) = e.1.last().cloned() {
                        let change = sent
                            .iter()
                            .zip(&rx.msg.targets_rad)
                            .map(|(a, b)| f64::from((a - b).abs()))
                            .fold(0.0, f64::max);
                        e.0.max_change_rad = e.0.max_change_rad.max(change);
                    }
                    e.0.commands += 1;
                }
            })?
        };
        // The arm's newest command, to know when it reached the recording's last arm target.
        let arm_commanded = std::sync::Arc::new(std::sync::Mutex::new(None::<Vec<f64>>));
        let (_arm_sub, _) = {
            let arm_commanded = arm_commanded.clone();
            subscribe::<ArmState, _>(&session, &keys.arm_state(), move |rx| {
                *arm_commanded.lock().unwrap_or_else(|p| p.into_inner()) = Some(rx.msg.commanded_rad);
            })?
        };
        let reply = dexmouse_robot::mode::request(&session, &keys, Some(Mode::Replay), Duration::from_secs(10))?;
        eprintln!(
            "replay: robot of rig {:?} in replay mode (was {}); {} commands over {:.1} s",
            keys.rig(),
            reply.previous.name(),
            commands.times_ns.len(),
            (commands.times_ns[commands.times_ns.len() - 1] - commands.times_ns[0]) as f64 / 1e9 / args.speed
        );
        // Hand and arm commands in recorded order, one message each.
        let arm = &episode.arm_command;
        let mut order: Vec<(u64, bool, usize)> =
            commands.times_ns.iter().enumerate().map(|(k, t)| (*t, false, k)).collect();
        order.extend(arm.times_ns.iter().enumerate().map(|(k, t)| (*t, true, k)));
        order.sort_by_key(|&(t, is_arm, _)| (t, is_arm));
        if !arm.times_ns.is_empty() {
            eprintln!("replay: and {} arm commands", arm.times_ns.len());
        }
        let start = Instant::now();
        let t0 = order[0].0;
        for &(t, is_arm, k) in &order {
            let due = start + Duration::from_secs_f64((t - t0) as f64 / 1e9 / args.speed);
            if shutdown.sleep(due.saturating_duration_since(Instant::now())) {
                eprintln!("replay: interrupted");
                break;
            }
            let (targets_rad, arm_targets_rad) = if is_arm {
                (Vec::new(), arm.values[k].clone())
            } else {
                (commands.values[k].iter().map(|&v| v as f32).collect(), Vec::new())
            };
            let msg = ReplayCommand {
                header: publisher.next_header(unix_now_ns()),
                recorded_ns: t,
                targets_rad,
                arm_targets_rad,
            };
            if !is_arm {
                echo.lock().unwrap_or_else(|p| p.into_inner()).1.push((t, msg.targets_rad.clone()));
            }
            publisher.put(&msg)?;
        }
        if let (Some(&last_ns), Some(last), false) = (arm.times_ns.last(), arm.values.last(), shutdown.is_triggered()) {
            let settled = settle_arm(&mut publisher, &arm_commanded, last_ns, last, shutdown)?;
            eprintln!("replay: {settled}");
        }
        // The robot's last echoes arrive within its control latency; wait for them, briefly.
        let sent = echo.lock().unwrap_or_else(|p| p.into_inner()).1.len() as u64;
        let deadline = Instant::now() + Duration::from_secs(2);
        while echo.lock().unwrap_or_else(|p| p.into_inner()).0.commands < sent && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(20));
        }
        let e = &echo.lock().unwrap_or_else(|p| p.into_inner()).0;
        println!(
            "replayed {sent} of {} hand commands; the robot commanded {} of them; its limits and the blend changed a \
             target by at most {:.4} rad",
            commands.times_ns.len(),
            e.commands,
            e.max_change_rad
        );
        Ok(())
    })();
    // Whatever happened: hold.
    let held = dexmouse_robot::mode::request(&session, &keys, Some(Mode::Hold), Duration::from_secs(5));
    let _ = session.close().wait();
    match held {
        Ok(_) => eprintln!("replay: the robot holds; `dexmouse mode attached` follows the glove again"),
        Err(e) => eprintln!("replay: could not switch the robot to hold ({e}); it holds by itself without commands"),
    }
    result
}

/// What became of the arm after the replay's last command.
enum Settled {
    /// Its command reached the recording's last arm target, this long after the last command.
    Reached(Duration),
    /// It did not within [`ARM_SETTLE_TIMEOUT`]; the largest joint's distance left, rad.
    Short(f64),
    /// No arm state of the recording's joints came: the robot has no such arm (its arm commands were ignored).
    NoArm,
    /// Ctrl-C.
    Interrupted,
}

impl std::fmt::Display for Settled {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Reached(d) => {
                write!(f, "the arm reached the recording's last position {} ms after the last command", d.as_millis())
            }
            Self::Short(rad) => write!(
                f,
                "the arm did not reach the recording's last position within {} s ({rad:.4} rad short)",
                ARM_SETTLE_TIMEOUT.as_secs()
            ),
            Self::NoArm => {
                f.write_str("no arm state for the recording's joints from the robot: its arm commands were ignored")
            }
            Self::Interrupted => f.write_str("interrupted while the arm came to the recording's last position"),
        }
    }
}

/// The largest joint's distance from `commanded` to `target`, rad (infinite if they differ in length).
fn distance_rad(commanded: &[f64], target: &[f64]) -> f64 {
    if commanded.len() != target.len() {
        return f64::INFINITY;
    }
    commanded.iter().zip(target).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)
}

/// Sends the recording's last arm target again (recorded at `recorded_ns`: the robot holds it, with no velocity)
/// until the arm's command is within [`ARM_SETTLED_RAD`] of it.
fn settle_arm(
    publisher: &mut TypedPublisher<ReplayCommand>,
    commanded: &std::sync::Mutex<Option<Vec<f64>>>,
    recorded_ns: u64,
    target: &[f64],
    shutdown: &Shutdown,
) -> anyhow::Result<Settled> {
    let start = Instant::now();
    let mut distance = f64::INFINITY;
    loop {
        if let Some(c) = commanded.lock().unwrap_or_else(|p| p.into_inner()).as_deref() {
            distance = distance_rad(c, target);
        }
        if distance <= ARM_SETTLED_RAD {
            return Ok(Settled::Reached(start.elapsed()));
        }
        if distance.is_infinite() && start.elapsed() >= ARM_STATE_WAIT {
            return Ok(Settled::NoArm);
        }
        if start.elapsed() >= ARM_SETTLE_TIMEOUT {
            return Ok(Settled::Short(distance));
        }
        let msg = ReplayCommand {
            header: publisher.next_header(unix_now_ns()),
            recorded_ns,
            targets_rad: Vec::new(),
            arm_targets_rad: target.to_vec(),
        };
        publisher.put(&msg)?;
        if shutdown.sleep(ARM_SETTLE_RESEND) {
            return Ok(Settled::Interrupted);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_distance_is_the_farthest_joints_and_a_different_arm_is_never_there() {
        assert_eq!(distance_rad(&[0.0, 1.0, -2.0], &[0.5, 1.0, -2.25]), 0.5);
        assert!(distance_rad(&[0.1, 0.2], &[0.1, 0.2]) <= ARM_SETTLED_RAD);
        assert!(distance_rad(&[0.0; 6], &[0.0; 7]).is_infinite(), "a 6-joint command never reaches a 7-joint target");
    }
}
