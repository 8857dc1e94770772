use super::*;

/// A one-joint profile whose joint has the given field lines (replacing the defaults of the same name).
fn one_joint(lines: &[&str]) -> String {
    let defaults = [
        ("name", "name = \"index_pip\""),
        ("source", "source = \"index\""),
        ("min_rad", "min_rad = -0.506"),
        ("max_rad", "max_rad = 1.885"),
        ("open_rad", "open_rad = 0.0"),
        ("closed_rad", "closed_rad = 1.5"),
    ];
    let mut text = String::from("name = \"test\"\n[[joint]]\n");
    for (key, line) in defaults {
        if !lines.iter().any(|l| l.split('=').next().is_some_and(|k| k.trim() == key)) {
            text.push_str(line);
            text.push('\n');
        }
    }
    for line in lines {
        text.push_str(line);
        text.push('\n');
    }
    text
}

fn error_of(text: &str) -> String {
    match Profile::from_toml(text, "test.toml") {
        Ok(p) => panic!("expected an error, got {p:?}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn every_builtin_loads_and_validates() {
    for name in BUILTIN {
        let profile = Profile::load(name).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(&profile.name, name);
        assert!(!profile.description.is_empty());
        assert_eq!(Profile::builtin(name).as_ref(), Some(&profile));
        profile.validate(name).unwrap();
    }
    assert!(Profile::builtin("allegro").is_none());
}

#[test]
fn builtin_joint_counts_and_order() {
    let count = |n| Profile::builtin(n).map(|p| p.joint_count());
    assert_eq!(count("blue-robin"), Some(8));
    assert_eq!(count("leap"), Some(16));
    assert_eq!(count("adroit"), Some(24));

    let leap = Profile::builtin("leap").unwrap();
    let names = leap.joint_names();
    assert_eq!(names[0], "index_mcp_side");
    assert_eq!(names[2], "index_pip");
    assert_eq!(names[12], "thumb_mcp_side");
    assert_eq!(leap.joints[12].source, Some(GloveChannel::ThumbAbduction));
    for side in [0, 4, 8] {
        assert_eq!(leap.joints[side].source, None);
        assert_eq!(leap.joints[side].open_rad, 0.0);
    }
    assert!(leap.joints.iter().all(|j| j.source != Some(GloveChannel::Little)));
    assert_eq!((leap.joints[2].min_rad, leap.joints[2].max_rad), (-0.506, 1.885));
    assert_eq!((leap.joints[15].min_rad, leap.joints[15].max_rad), (-1.34, 1.88));

    let adroit = Profile::builtin("adroit").unwrap();
    let expected = "WRJ1 WRJ0 FFJ3 FFJ2 FFJ1 FFJ0 MFJ3 MFJ2 MFJ1 MFJ0 RFJ3 RFJ2 RFJ1 RFJ0 \
                    LFJ4 LFJ3 LFJ2 LFJ1 LFJ0 THJ4 THJ3 THJ2 THJ1 THJ0";
    assert_eq!(adroit.joint_names().join(" "), expected);
    let thj0 = &adroit.joints[23];
    assert_eq!((thj0.min_rad, thj0.max_rad, thj0.open_rad), (-1.571, 0.0, 0.0));
    assert!(thj0.closed_rad < 0.0);
}

#[test]
fn feedback_joints_default_to_the_first_joint_of_each_actuated_channel() {
    let leap = Profile::builtin("leap").unwrap();
    assert_eq!(leap.feedback_joint(GloveChannel::Index), Some(1));
    assert_eq!(leap.feedback_joint(GloveChannel::Middle), Some(5));
    assert_eq!(leap.feedback_joint(GloveChannel::Ring), Some(9));
    assert_eq!(leap.feedback_joint(GloveChannel::Little), None);
    assert_eq!(leap.feedback_joint(GloveChannel::ThumbFlexion), Some(13));
    assert_eq!(leap.feedback_joint(GloveChannel::ThumbAbduction), None);
    assert!(!leap.joints[12].feedback);
    for name in BUILTIN {
        let p = Profile::builtin(name).unwrap();
        for j in p.joints.iter().filter(|j| j.feedback) {
            assert_eq!((j.from, j.to), (0.0, 1.0), "{name}: feedback joint {} must follow the whole travel", j.name);
        }
    }
}

#[test]
fn explicit_feedback_overrides_and_false_disables() {
    let base = "name = \"t\"\n";
    let joint = |name: &str, extra: &str| {
        format!(
            "[[joint]]\nname = \"{name}\"\nsource = \"index\"\nmin_rad = 0.0\nmax_rad = 1.0\nopen_rad = 0.0\n\
             closed_rad = 1.0\n{extra}\n"
        )
    };
    let p = Profile::from_toml(&format!("{base}{}{}", joint("a", ""), joint("b", "feedback = true")), "t").unwrap();
    assert_eq!((p.joints[0].feedback, p.joints[1].feedback), (false, true));
    let p = Profile::from_toml(&format!("{base}{}{}", joint("a", "feedback = false"), joint("b", "")), "t").unwrap();
    assert_eq!(p.feedback_joint(GloveChannel::Index), Some(1));
    let text = format!("{base}{}{}", joint("a", "feedback = false"), joint("b", "feedback = false"));
    assert_eq!(Profile::from_toml(&text, "t").unwrap().feedback_joint(GloveChannel::Index), None);
    let text = format!("{base}{}{}", joint("a", "feedback = true"), joint("b", "feedback = true"));
    let msg = error_of(&text);
    assert!(msg.contains("joint 1 \"b\": feedback is also set on joint 0 \"a\""), "{msg}");
}

#[test]
fn the_message_names_origin_joint_and_field() {
    let msg = error_of(&one_joint(&["open_rad = 2.5"]));
    assert_eq!(msg, "test.toml: joint 0 \"index_pip\": open_rad 2.5 is outside [min_rad, max_rad] = [-0.506, 1.885]");
}

#[test]
fn each_invalid_value_is_reported_with_its_field() {
    let cases: &[(&[&str], &str)] = &[
        (&["closed_rad = -1.0"], "closed_rad -1 is outside"),
        (&["min_rad = 2.0", "max_rad = 1.0", "open_rad = 1.5"], "min_rad 2 must be less than max_rad 1"),
        (&["min_rad = 1.0", "max_rad = 1.0", "open_rad = 1.0", "closed_rad = 1.0"], "min_rad 1 must be less than"),
        (&["source = \"pinky\""], "source \"pinky\" is not a channel; expected one of \"index\", \"middle\""),
        (&["from = -0.1"], "from -0.1 is outside [0, 1]"),
        (&["to = 1.5"], "to 1.5 is outside [0, 1]"),
        (&["from = 0.6", "to = 0.6"], "from 0.6 must be less than to 0.6"),
        (&["from = 0.8", "to = 0.2"], "from 0.8 must be less than to 0.2"),
        (&["max_rad = inf"], "max_rad inf is not a finite number"),
        (&["open_rad = nan"], "open_rad NaN is not a finite number"),
        (&["closed_rad = 1e300"], "closed_rad inf is not a finite number"),
        (&["closed_rad = 0.0"], "closed_rad 0 equals open_rad"),
        (&["name = \"\""], "joint 0 \"\": name must not be empty"),
        (&["source = \"none\"", "feedback = true"], "feedback is set but the joint has source \"none\""),
        (&["source = \"thumb_abduction\"", "feedback = true"], "feedback is set but source \"thumb_abduction\""),
    ];
    for (lines, expected) in cases {
        let msg = error_of(&one_joint(lines));
        assert!(msg.starts_with("test.toml: joint 0 \""), "{lines:?}: {msg}");
        assert!(msg.contains(expected), "{lines:?}: expected {expected:?} in {msg:?}");
    }
    // The valid list names every channel and "none".
    let msg = error_of(&one_joint(&["source = \"pinky\""]));
    assert!(msg.contains("\"thumb_abduction\", \"none\""), "{msg}");
}

#[test]
fn a_sourced_joint_needs_closed_rad_and_a_held_joint_does_not() {
    let text =
        "name = \"t\"\n[[joint]]\nname = \"j\"\nsource = \"ring\"\nmin_rad = 0.0\nmax_rad = 1.0\nopen_rad = 0.5\n";
    assert_eq!(error_of(text), "test.toml: joint 0 \"j\": closed_rad is missing (required for source \"ring\")");
    let held = Profile::from_toml(&text.replace("\"ring\"", "\"none\""), "t").unwrap();
    assert_eq!(held.joints[0].closed_rad, 0.5);
    assert_eq!(held.joints[0].source, None);
    assert!(!held.joints[0].feedback);
}

#[test]
fn duplicate_names_and_empty_profiles_are_rejected() {
    let joint = "[[joint]]\nname = \"a\"\nsource = \"none\"\nmin_rad = 0.0\nmax_rad = 1.0\nopen_rad = 0.0\n";
    let msg = error_of(&format!("name = \"t\"\n{joint}{joint}"));
    assert_eq!(msg, "test.toml: joint 1 \"a\": name is a duplicate of joint 0");
    let msg = error_of("name = \"t\"\n");
    assert!(msg.starts_with("test.toml: joint list is empty"), "{msg}");
    let msg = error_of(&format!("name = \" \"\n{joint}"));
    assert_eq!(msg, "test.toml: name must not be empty");
}

#[test]
fn unknown_fields_and_syntax_errors_come_with_the_parsers_message_and_line() {
    let msg = error_of(&one_joint(&["gain = 2.0"]));
    assert!(msg.starts_with("test.toml: in joint 0: "), "{msg}");
    assert!(msg.contains("unknown field `gain`"), "{msg}");
    assert!(msg.contains("line 9"), "{msg}");

    let msg = error_of("name = \"t\"\nmaker = \"x\"\n");
    assert!(msg.contains("unknown field `maker`") && msg.contains("line 2"), "{msg}");

    let msg = error_of("name = \"t\"\n[[joint]]\nname = \"a\"\nsource = \n");
    assert!(msg.starts_with("test.toml: in joint 0: ") && msg.contains("line 4"), "{msg}");

    let msg = error_of(&one_joint(&["min_rad = \"low\""]));
    assert!(msg.contains("min_rad") || msg.contains("invalid type"), "{msg}");
    let msg = error_of("name = \"t\"\n[[joint]]\nname = \"a\"\n");
    assert!(msg.starts_with("test.toml: in joint 0: ") && msg.contains("missing field `source`"), "{msg}");
}

#[test]
fn integer_literals_are_accepted_for_angles() {
    let p = Profile::from_toml(&one_joint(&["min_rad = 0", "max_rad = 2", "closed_rad = 1"]), "t").unwrap();
    assert_eq!((p.joints[0].min_rad, p.joints[0].max_rad, p.joints[0].closed_rad), (0.0, 2.0, 1.0));
}

#[test]
fn load_reads_a_path_and_reports_missing_names() {
    let path = std::env::temp_dir().join(format!("dexmouse-retarget-test-{}.toml", std::process::id()));
    std::fs::write(&path, one_joint(&["to = 0.5"])).unwrap();
    let path_str = path.to_string_lossy().into_owned();
    let loaded = Profile::load(&path_str);
    std::fs::remove_file(&path).unwrap();
    let profile = loaded.unwrap();
    assert_eq!(profile.name, "test");
    assert_eq!(profile.joints[0].to, 0.5);

    let err = Profile::load("no-such-hand").unwrap_err();
    assert!(matches!(err, ProfileError::NotFound { .. }));
    let msg = err.to_string();
    assert!(msg.contains("\"no-such-hand\"") && msg.contains("blue-robin, leap, adroit"), "{msg}");

    let err = Profile::load(&std::env::temp_dir().to_string_lossy()).unwrap_err();
    assert!(matches!(err, ProfileError::Io { .. }), "{err}");
}

#[test]
fn errors_in_a_loaded_file_name_its_path() {
    let path = std::env::temp_dir().join(format!("dexmouse-retarget-bad-{}.toml", std::process::id()));
    std::fs::write(&path, one_joint(&["open_rad = 9.0"])).unwrap();
    let path_str = path.to_string_lossy().into_owned();
    let loaded = Profile::load(&path_str);
    std::fs::remove_file(&path).unwrap();
    let msg = loaded.unwrap_err().to_string();
    assert!(msg.starts_with(&format!("{path_str}: joint 0 \"index_pip\": open_rad 9")), "{msg}");
}
