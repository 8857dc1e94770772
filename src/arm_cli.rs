//! The teleoperation subcommands: `fk`, `ik`, `mode` and `sim-tracker`.

use std::time::Duration;

use anyhow::Context;
use clap::Args;
use dexmouse_kinematics::{ArmModel, IkConfig, IkError, IkSolver, pose_from_parts, pose_parts};
use dexmouse_net::zenoh::Wait;
use dexmouse_net::{Shutdown, ZenohArgs};
use dexmouse_protocol::net::Mode;

/// Flags of `fk`.
#[derive(Args)]
pub struct FkArgs {
    /// The arm: gen3, fr5, or the path of a URDF file.
    #[arg(long)]
    arm: String,
    /// One angle per joint, radians, comma-separated.
    #[arg(long, value_name = "Q1,Q2,...", allow_hyphen_values = true)]
    joints: String,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Flags of `ik`.
#[derive(Args)]
pub struct IkArgs {
    /// The arm: gen3, fr5, or the path of a URDF file.
    #[arg(long)]
    arm: String,
    /// The tip's pose in the base frame: position (m) and a quaternion w, x, y, z.
    #[arg(long, value_name = "X,Y,Z,QW,QX,QY,QZ", allow_hyphen_values = true)]
    target: String,
    /// Where to start (default: the arm's home posture).
    #[arg(long, value_name = "Q1,Q2,...", allow_hyphen_values = true)]
    seed: Option<String>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// The robot agent's modes on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ModeArg {
    /// The hand follows the glove; an arm holds.
    Attached,
    /// The hand follows the glove and the arm the wrist.
    #[value(alias = "teleoperation")]
    Teleop,
    /// Nothing follows.
    Hold,
    /// The hand follows replayed commands (`dexmouse replay` switches to it itself).
    Replay,
}

impl From<ModeArg> for dexmouse_protocol::net::Mode {
    fn from(m: ModeArg) -> Self {
        match m {
            ModeArg::Attached => Self::Attached,
            ModeArg::Teleop => Self::Teleop,
            ModeArg::Hold => Self::Hold,
            ModeArg::Replay => Self::Replay,
        }
    }
}

/// Flags of `mode`.
#[derive(Args)]
pub struct ModeArgs {
    /// The mode to switch to; without it, print the current mode.
    #[arg(value_name = "MODE", value_enum)]
    switch_to: Option<ModeArg>,
    /// The rig whose robot agent to switch (default: the bundle's, with --rig-dir).
    #[arg(long)]
    rig: Option<String>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// Flags of `sim-tracker`.
#[derive(Args)]
pub struct SimTrackerArgs {
    /// The rig's name (default: the bundle's, with --rig-dir).
    #[arg(long)]
    rig: Option<String>,
    /// Poses per second.
    #[arg(long, default_value_t = 100.0)]
    rate_hz: f64,
    /// Half the figure eight's width, m.
    #[arg(long, default_value_t = 0.04)]
    amplitude_m: f64,
    /// Seconds per figure eight.
    #[arg(long, default_value_t = 6.0)]
    period_s: f64,
    /// Report the tracker as not tracked from this second on, for --lose-tracking-for seconds.
    #[arg(long, value_name = "S")]
    lose_tracking_at: Option<f64>,
    /// How long tracking is lost.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    lose_tracking_for: f64,
    /// Write the agent's stats as JSON here when it stops.
    #[arg(long, value_name = "FILE")]
    stats: Option<std::path::PathBuf>,
    /// Raise its priority (nice −10 for every thread), as the edge's and robot's --realtime: a simulated tracker
    /// stands in for hardware that a busy machine does not delay.
    #[arg(long)]
    realtime: bool,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

fn numbers(text: &str, what: &str) -> anyhow::Result<Vec<f64>> {
    text.split(',')
        .map(|v| {
            let v = v.trim();
            v.parse::<f64>().ok().filter(|x| x.is_finite()).with_context(|| format!("{what}: {v:?} is not a number"))
        })
        .collect()
}

fn print_pose(model: &ArmModel, q: &[f64], json: bool) -> anyhow::Result<()> {
    let (p, quat) = pose_parts(&model.fk(q)?);
    if json {
        println!(
            "{}",
            serde_json::json!({ "arm": model.name, "tip": model.tip_link, "position_m": p, "quaternion_wxyz": quat })
        );
    } else {
        println!("{} tip {} in {}:", model.name, model.tip_link, model.base_link);
        println!("  position m       {:.6} {:.6} {:.6}", p[0], p[1], p[2]);
        println!("  quaternion wxyz  {:.6} {:.6} {:.6} {:.6}", quat[0], quat[1], quat[2], quat[3]);
    }
    Ok(())
}

/// `dexmouse fk`.
pub fn fk(args: FkArgs) -> anyhow::Result<()> {
    let model = ArmModel::load(&args.arm)?;
    let q = numbers(&args.joints, "--joints")?;
    model.check_joints(&q).context("--joints")?;
    if let Some((j, v)) = model.joints.iter().zip(&q).find(|(j, v)| !j.contains(**v)) {
        tracing::warn!("joint {} at {v} rad is outside its limits [{}, {}]", j.name, j.lower_rad, j.upper_rad);
    }
    print_pose(&model, &q, args.json)
}

/// `dexmouse ik`: the joints, or a failure (exit code 1) naming how close the best attempt came.
pub fn ik(args: IkArgs) -> anyhow::Result<()> {
    let model = ArmModel::load(&args.arm)?;
    let t = numbers(&args.target, "--target")?;
    anyhow::ensure!(t.len() == 7, "--target needs 7 numbers (x, y, z, qw, qx, qy, qz), got {}", t.len());
    let target = pose_from_parts([t[0], t[1], t[2]], [t[3], t[4], t[5], t[6]]).context("--target")?;
    let seed = match &args.seed {
        Some(s) => numbers(s, "--seed")?,
        None => dexmouse_robot::arm::home_rad(&model),
    };
    model.check_joints(&seed).context("--seed")?;
    let mut solver = IkSolver::new(model.clone(), IkConfig::default());
    let mut q = vec![0.0; model.dof()];
    let started = std::time::Instant::now();
    match solver.solve(&target, &seed, &mut q) {
        Ok(r) => {
            let us = started.elapsed().as_secs_f64() * 1e6;
            if args.json {
                println!(
                    "{}",
                    serde_json::json!({ "arm": model.name, "joints_rad": q, "iterations": r.iterations, "restarts": r.restarts,
                        "position_error_m": r.position_error_m, "orientation_error_rad": r.orientation_error_rad, "solve_us": us })
                );
            } else {
                let list: Vec<String> = q.iter().map(|v| format!("{v:.6}")).collect();
                println!("{}", list.join(","));
                eprintln!(
                    "solved in {} iterations ({} restarts, {us:.1} us): {:.2e} m, {:.2e} rad from the target",
                    r.iterations, r.restarts, r.position_error_m, r.orientation_error_rad
                );
            }
            Ok(())
        }
        Err(IkError::Failed(f)) => anyhow::bail!("{f}: the target is out of reach or outside the joint limits"),
        Err(e) => Err(e.into()),
    }
}

/// `dexmouse mode`.
pub fn mode(args: ModeArgs) -> anyhow::Result<()> {
    let keys = args.zenoh.rig_keys(args.rig.as_deref())?;
    let want = args.switch_to.map(Mode::from);
    let session = args.zenoh.open()?;
    let reply = dexmouse_robot::mode::request(&session, &keys, want, Duration::from_secs(5));
    let _ = session.close().wait();
    println!("{}", serde_json::to_string(&reply?)?);
    Ok(())
}

/// `dexmouse sim-tracker`.
pub fn sim_tracker(args: SimTrackerArgs, shutdown: &Shutdown) -> anyhow::Result<()> {
    use dexmouse_edge::tracker::{SimTrackerConfig, run};
    let mut config = SimTrackerConfig::new(args.zenoh.rig_keys(args.rig.as_deref())?);
    config.rate_hz = args.rate_hz;
    config.amplitude_m = args.amplitude_m;
    config.period_s = args.period_s;
    config.lose_tracking = args.lose_tracking_at.map(|at| (at, args.lose_tracking_for));
    if args.realtime {
        dexmouse_rt::sched::raise_process_priority("the simulated tracker");
    }
    let session = args.zenoh.open()?;
    let stats = run(config, &session, shutdown)?;
    let _ = session.close().wait();
    if let Some(path) = &args.stats {
        stats.write(path)?;
    }
    Ok(())
}
