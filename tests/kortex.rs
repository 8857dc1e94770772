//! Teleoperation through the Kinova Gen3's Kortex API, every piece a process on loopback: `sim-kortex` (the
//! simulated Gen3 on TCP and UDP), the robot agent with `--arm gen3 --kortex`, and the simulated wrist tracker.
//! The agent sets up its sessions and streams Refresh at 1 kHz, and what the arm reports is what it follows; a
//! stalled stream faults the arm, and the agent holds and reports it in `arm/state`; a restart of the agent clears
//! the fault and teleoperation resumes.

mod common;

use std::net::TcpStream;
use std::time::Duration;

use common::{Proc, TempDir, Watch, free_port, net_args, rig_alone, run_demo, s, wait_exit, wait_for, zenoh_args};
use dexmouse_net::RigKeys;
use dexmouse_net::telemetry::AgentStats;
use dexmouse_protocol::net::ArmState;
use nix::sys::signal::Signal;

const START: Duration = Duration::from_secs(30);

fn robot(dir: &TempDir, name: &str, rig: &str, kortex: &str, port: u16) -> Proc {
    let mut args = s(&["robot", "--rig", rig, "--hand", "blue-robin", "--arm", "gen3", "--kortex", kortex]);
    args.extend(s(&["--start-mode", "teleop", "--realtime"]));
    args.extend(net_args(port, &[]));
    Proc::spawn(name, dir.path(), &args)
}

/// States received after `t` (test clock, ns) that satisfy `f`.
fn count_since(w: &Watch<ArmState>, t: u64, f: impl Fn(&ArmState) -> bool) -> usize {
    w.seen().iter().filter(|(at, st)| *at > t && f(st)).count()
}

#[test]
fn teleoperation_streams_through_sim_kortex_holds_on_a_stalled_stream_and_a_restart_recovers() {
    let _alone = rig_alone();
    let dir = TempDir::new("kortex");
    let rig = "kortex";
    let keys = RigKeys::new(rig).unwrap();
    let (tcp, udp, p_robot, p_tracker, p_test) = (free_port(), free_port(), free_port(), free_port(), free_port());
    let stats = dir.path().join("sim-kortex-stats.json");
    let mut arm = Proc::spawn(
        "sim-kortex",
        dir.path(),
        &s(&["sim-kortex", "--tcp-port", &tcp.to_string(), "--udp-port", &udp.to_string(), "--realtime"])
            .into_iter()
            .chain(["--stats".to_owned(), stats.display().to_string()])
            .collect::<Vec<_>>(),
    );
    wait_for(START, "the simulated Gen3 to listen", || TcpStream::connect(("127.0.0.1", tcp)).ok());
    let kortex = format!("127.0.0.1:{tcp}:{udp}");
    let mut first = robot(&dir, "robot-1", rig, &kortex, p_robot);
    let mut args = s(&["sim-tracker", "--rig", rig, "--realtime"]);
    args.extend(net_args(p_tracker, &[p_robot]));
    let _tracker = Proc::spawn("tracker", dir.path(), &args);
    let session = zenoh_args(p_test, &[p_robot]).open().unwrap();
    let states = Watch::<ArmState>::new(&session, &keys.arm_state());

    // Engaged, streaming, following: 200 states (2 s at 100 Hz) engaged without a fault, the arm's reported
    // positions (Refresh's feedback, in degrees on the wire) tracking what was commanded, and moving.
    states.wait_until(START, "200 engaged arm states", |s| {
        s.iter().filter(|(_, st)| st.engaged && st.fault.is_empty()).count() >= 200
    });
    {
        let seen = states.seen();
        let engaged: Vec<&ArmState> = seen.iter().map(|(_, st)| st).filter(|st| st.engaged).collect();
        let lag = engaged
            .iter()
            .flat_map(|st| st.positions_rad.iter().zip(&st.commanded_rad).map(|(q, c)| (q - c).abs()))
            .fold(0.0, f64::max);
        assert!(lag < 0.05, "the arm's feedback lags its command by up to {lag} rad");
        let (a, b) = (&engaged[0].tip_position_m, &engaged[engaged.len() - 1].tip_position_m);
        let moved = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt();
        assert!(moved > 0.005, "the tip followed the wrist: it moved {moved} m");
    }

    // The stream stalls (the agent is stopped for 1.5 s, beyond the arm's 500 ms watchdog): the arm faults. The
    // agent, resumed, reports the fault in arm/state and holds: disengaged, one commanded position.
    first.signal(Signal::SIGSTOP);
    std::thread::sleep(Duration::from_millis(1500));
    let resumed = common::now_ns();
    first.signal(Signal::SIGCONT);
    states.wait_until(Duration::from_secs(30), "50 arm states reporting the fault", |s| {
        s.iter().filter(|(at, st)| *at > resumed && st.fault.contains("in fault")).count() >= 50
    });
    {
        let seen = states.seen();
        let faulted: Vec<&ArmState> =
            seen.iter().filter(|(at, st)| *at > resumed && !st.fault.is_empty()).map(|(_, st)| st).collect();
        assert!(faulted.iter().all(|st| !st.engaged), "teleoperation holds while the arm is in fault");
        let last = &faulted[faulted.len() - 1].commanded_rad;
        let still = faulted[faulted.len() - 20..].iter().all(|st| &st.commanded_rad == last);
        assert!(still, "the command holds still");
    }
    assert_eq!(count_since(&states, resumed, |st| st.engaged), 0, "no re-engagement by itself");
    assert!(first.is_running(), "the agent survives its arm's fault");

    // A restart of the agent clears the fault (ClearFaults at set-up) and teleoperation resumes.
    first.stop();
    let log = first.log_text();
    assert_eq!(log.matches("holding the arm").count(), 1, "the fault is logged once: {log}");
    let restarted = common::now_ns();
    let _second = robot(&dir, "robot-2", rig, &kortex, p_robot);
    states.wait_until(START, "100 engaged states after the restart", |s| {
        s.iter().filter(|(at, st)| *at > restarted && st.engaged && st.fault.is_empty()).count() >= 100
    });

    arm.signal(Signal::SIGINT);
    let status = wait_exit(&mut arm.child, Duration::from_secs(30));
    assert!(status.success(), "{}", arm.log_text());
    let c = AgentStats::read(&stats).unwrap().counters;
    assert_eq!(c["watchdog_faults"], 1, "{c:?}");
    assert_eq!(c["sessions"], 4, "TCP and UDP, twice: {c:?}");
    assert!(c["refreshes"] > 2000, "{c:?}");
}

#[test]
fn the_teleoperation_demo_runs_through_sim_kortex() {
    let _alone = rig_alone();
    let dir = TempDir::new("demo-kortex");
    let summary =
        run_demo(dir.path(), "kortex", &["--mode", "teleop", "--kortex-sim", "--seconds", "5", "--no-camera"]);
    let n = |k: &str| summary[k].as_u64().unwrap_or_else(|| panic!("{k} missing in {summary}"));
    let link = &summary["arm_link"];
    let l = |k: &str| link[k].as_u64().unwrap_or_else(|| panic!("{k} missing in {link}"));
    // Every arm cycle was one Refresh over UDP, answered: a feedback missed or late only when the machine stalls.
    // Under 1 % of them, and for each stall of the machine the demo's witness saw (50 ms or more), the 1 kHz cycles
    // of 100 ms more, and perhaps a fault (20 missed in a row, at the Kortex client's 3 ms timeout).
    let stalls = common::demo_stalls(&summary);
    assert_eq!(l("refreshes"), n("arm_cycles"), "{summary}");
    assert!(l("refreshes") > common::floor_less_stalls(&summary, 4000, 1000.0), "{summary}");
    let late_allowed = l("refreshes") / 100 + common::stall_loss_allowed(stalls, 1000.0);
    assert!(l("feedback_missed") + l("feedback_late") < late_allowed, "{link} (at most {late_allowed})");
    assert_eq!((l("error_frames"), l("keep_alive_failures")), (0, 0), "{summary}");
    assert!(n("arm_faults") <= stalls, "arm faults without as many stalls of the machine: {summary}");
    assert!(n("ik_solves") > 80 && n("ik_failures") == 0, "{summary}");
    let p50 = summary["arm_tracking_error_mm_p50"].as_f64().unwrap();
    assert!(p50 > 0.0 && p50 < 8.0, "tracking error p50 {p50} mm through the Kortex link");
    assert!(summary["peak_rss_mb"]["sim-kortex"].as_f64().unwrap() > 1.0);
}
