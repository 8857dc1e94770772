//! Bad input gets a clear error, not a panic: wrong profiles, rig names, configurations and flags.

mod common;

use common::{TempDir, dexmouse};

fn fails_with(args: &[&str], needle: &str) {
    fails_with_code(args, needle, 1);
}

/// A flag's value that is not one of its choices is a usage error (exit code 2), naming the choices.
fn refused_by_the_parser(args: &[&str], needle: &str) {
    fails_with_code(args, needle, 2);
}

fn fails_with_code(args: &[&str], needle: &str, code: i32) {
    let out = dexmouse().args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "{args:?}: {stderr}");
    assert!(!out.status.success(), "{args:?} succeeded");
    assert!(!stderr.contains("panicked"), "{args:?} panicked:\n{stderr}");
    assert!(stderr.contains(needle), "{args:?}: expected {needle:?} in:\n{stderr}");
}

#[test]
fn unknown_hand_lists_the_builtin_profiles() {
    fails_with(&["robot", "--rig", "r", "--hand", "no-such-hand"], "blue-robin");
}

#[test]
fn a_profile_with_a_bad_field_names_it() {
    let dir = TempDir::new("cli");
    let path = dir.path().join("hand.toml");
    std::fs::write(
        &path,
        "name = \"x\"\n[[joint]]\nname = \"a\"\nsource = \"index\"\nmin_rad = 0.0\nmax_rad = 1.0\nopen_rad = 0.0\nclosed_rad = 2.0\n",
    )
    .unwrap();
    fails_with(&["robot", "--rig", "r", "--hand", path.to_str().unwrap()], "closed_rad");
    let pinky = "name = \"x\"\n[[joint]]\nname = \"a\"\nsource = \"pinky\"\nmin_rad = 0.0\nmax_rad = 1.0\nopen_rad = 0.0\nclosed_rad = 1.0\n";
    std::fs::write(&path, pinky).unwrap();
    fails_with(&["robot", "--rig", "r", "--hand", path.to_str().unwrap()], "pinky");
}

#[test]
fn bad_rig_names_and_zenoh_configs_are_refused() {
    fails_with(&["record", "--rig", "a/b", "--out", "/tmp/x"], "invalid rig name");
    fails_with(
        &["edge", "--rig", "r", "--port", "/dev/null", "--zenoh-config", "/nonexistent.json5"],
        "/nonexistent.json5",
    );
    refused_by_the_parser(&["robot", "--rig", "r", "--mode", "server"], "possible values: peer, client, router");
}

#[test]
fn an_invalid_loop_rate_is_refused() {
    fails_with(&["sim-glove", "--rate-hz", "0"], "loop_rate_hz");
    fails_with(&["sim-glove", "--rate-hz", "5000"], "loop_rate_hz");
}

#[test]
fn an_unwritable_recording_folder_is_a_clear_error() {
    let dir = TempDir::new("cli-ro");
    let file = dir.path().join("not-a-dir");
    std::fs::write(&file, b"").unwrap();
    let out = file.join("sub");
    fails_with(
        &["record", "--rig", "r", "--out", out.to_str().unwrap(), "--no-multicast-scouting"],
        "cannot create the dataset folder",
    );
}

fn run_ok(args: &[&str]) -> String {
    let out = dexmouse().args(args).output().unwrap();
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn fk_and_ik_round_trip_on_the_command_line() {
    // Straight up: the Gen3's tip is 1.187 m above the base.
    let fk: serde_json::Value =
        serde_json::from_str(&run_ok(&["fk", "--arm", "gen3", "--joints", "0,0,0,0,0,0,0", "--json"])).unwrap();
    let p = fk["position_m"].as_array().unwrap();
    assert!((p[2].as_f64().unwrap() - 1.18738).abs() < 1e-4, "{fk}");
    // A pose from fk, solved by ik from the home posture, posed again by fk: the same pose.
    let home = "0,0.2618,3.1416,-2.2689,0,0.9599,1.5708";
    let goal = "0.3,0.5,3.0,-2.0,0.2,1.0,1.2";
    let fk: serde_json::Value =
        serde_json::from_str(&run_ok(&["fk", "--arm", "gen3", "--joints", goal, "--json"])).unwrap();
    let nums = |v: &serde_json::Value| v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect::<Vec<_>>();
    let (p, q) = (nums(&fk["position_m"]), nums(&fk["quaternion_wxyz"]));
    let target: Vec<String> = p.iter().chain(&q).map(|v| format!("{v}")).collect();
    let joints = run_ok(&["ik", "--arm", "gen3", "--target", &target.join(","), "--seed", home]);
    let again: serde_json::Value =
        serde_json::from_str(&run_ok(&["fk", "--arm", "gen3", "--joints", joints.trim(), "--json"])).unwrap();
    for (a, b) in nums(&again["position_m"]).iter().zip(&p) {
        assert!((a - b).abs() < 1e-4, "{again} vs {fk}");
    }
    // The FR5 and a URDF file work the same way.
    run_ok(&["fk", "--arm", "fr5", "--joints", "0,-1.57,1.57,-1.57,-1.57,0"]);
    let dir = TempDir::new("fk-urdf");
    let urdf = dir.path().join("fr5.urdf");
    std::fs::write(&urdf, dexmouse_kinematics::FR5_URDF).unwrap();
    assert!(run_ok(&["fk", "--arm", urdf.to_str().unwrap(), "--joints", "0,0,0,0,0,0"]).contains("wrist3_link"));
}

#[test]
fn ik_and_fk_refuse_bad_input_clearly() {
    fails_with(&["ik", "--arm", "gen3", "--target", "3,0,0,1,0,0,0"], "no IK solution");
    fails_with(&["ik", "--arm", "gen3", "--target", "0.4,0,0.4"], "needs 7 numbers");
    fails_with(&["ik", "--arm", "gen3", "--target", "0.4,0,0.4,0,0,0,0"], "not finite");
    fails_with(&["fk", "--arm", "gen3", "--joints", "0,0,0"], "expected 7 joint values");
    fails_with(&["fk", "--arm", "gen3", "--joints", "0,x,0,0,0,0,0"], "\"x\" is not a number");
    fails_with(&["fk", "--arm", "ur10", "--joints", "0"], "built in: gen3, fr5");
    refused_by_the_parser(&["mode", "--rig", "r", "flying"], "possible values: attached, teleop, hold");
    refused_by_the_parser(&["demo", "--mode", "hold"], "possible values: attached, teleop");
    refused_by_the_parser(
        &["robot", "--rig", "r", "--start-mode", "flying"],
        "possible values: attached, teleop, hold",
    );
    refused_by_the_parser(&["episode", "jump", "--rig", "r"], "possible values: start, stop, discard, mark, rerecord");
    refused_by_the_parser(&["record", "--rig", "r", "--out", "/tmp/x", "--collection-mode", "x"], "attached");
    fails_with(&["robot", "--rig", "r", "--arm", "gen3", "--ik-rate-hz", "5000"], "ik_rate_hz");
}
