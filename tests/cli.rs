//! Bad input gets a clear error, not a panic: wrong profiles, rig names, configurations and flags.

mod common;

use common::{TempDir, dexmouse};

fn fails_with(args: &[&str], needle: &str) {
    let out = dexmouse().args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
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
    fails_with(&["robot", "--rig", "r", "--mode", "server"], "server");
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
