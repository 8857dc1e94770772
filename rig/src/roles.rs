//! The roles of a rig's machines and the Zenoh access-control policy that follows from them.
//!
//! Every machine's certificate carries the common name `<role>.<rig>`; every agent of the rig enforces the same
//! policy (Zenoh enforces it per remote peer, on what comes in and on what goes out, and never filters a process's
//! own traffic), with everything denied that the policy does not allow:
//!
//! | role | publishes | subscribes to | answers | may ask |
//! |---|---|---|---|---|
//! | edge | glove state, replayed commands | glove feedback | | mode switch and stop, episode control |
//! | robot | glove feedback, hand command and state, arm state, mode | glove state, wrist pose, replayed commands | mode switch, hand info | |
//! | tracker | wrist pose | | | |
//! | recorder | its status (`recorder/status`) | everything of the rig | episode control | hand info |
//! | camera | camera frames | hand state | | |
//! | console | replayed commands | everything of the rig | | mode switch and stop, episode control, hand info |
//! | router | everything (it relays for the others, which its own policy filters) | | | |
//!
//! Besides, every role publishes its own health and answers its own clock and configuration queries
//! (`health/<role>`, `clock/<role>`, `config/<role>`; cameras and consoles `…/camera-<name>`, `…/console-<name>`), holds its own presence token, and may
//! read any health report, presence and clock or configuration answer of the rig (what `dexmouse status` needs).
//! The operator drives the rig from the laptop (the edge's machine) or a console; the robot's own machine is
//! never filtered for itself. A peer of another rig, or without a certificate of this rig's authority, gets nothing:
//! its TLS handshake fails, and a certificate of a public authority names no role of the rig.

use serde_json::{Value, json};

/// What a machine does in the rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// The operator's laptop with the glove: the edge agent.
    Edge,
    /// The robot's computer: the robot agent (hand, arm, modes).
    Robot,
    /// The wrist tracker (the VIVE bridge or the simulated tracker).
    Tracker,
    /// The recorder.
    Recorder,
    /// A camera agent.
    Camera,
    /// An operator's console: observes everything, controls episodes and modes.
    Console,
    /// A Zenoh router of the rig.
    Router,
}

impl Role {
    /// Every role.
    pub const ALL: [Role; 7] =
        [Role::Edge, Role::Robot, Role::Tracker, Role::Recorder, Role::Camera, Role::Console, Role::Router];

    /// The role's name (as on the command line and in key names).
    pub fn name(self) -> &'static str {
        match self {
            Role::Edge => "edge",
            Role::Robot => "robot",
            Role::Tracker => "tracker",
            Role::Recorder => "recorder",
            Role::Camera => "camera",
            Role::Console => "console",
            Role::Router => "router",
        }
    }

    /// The role of `name`.
    pub fn from_name(name: &str) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.name() == name)
    }

    /// The common name of this role's certificates in `rig`.
    pub fn common_name(self, rig: &str) -> String {
        format!("{}.{rig}", self.name())
    }

    /// The agent names this role runs under (its keys `health/<agent>`, `presence/<agent>`, ...).
    fn agent_keys(self) -> &'static [&'static str] {
        match self {
            Role::Edge => &["edge"],
            Role::Robot => &["robot"],
            Role::Tracker => &["tracker"],
            Role::Recorder => &["recorder"],
            // Zenoh's sub-chunk wildcard: `camera`, `camera-wrist`, ...
            Role::Camera => &["camera$*"],
            Role::Console => &["console$*"],
            Role::Router => &[],
        }
    }

    /// The streams (relative to `dexmouse/<rig>/`) this role publishes.
    fn publishes(self) -> &'static [&'static str] {
        match self {
            Role::Edge => &["glove/state", "replay/command"],
            Role::Robot => &["glove/feedback", "hand/command", "hand/state", "arm/state", "robot/mode"],
            Role::Tracker => &["wrist/pose"],
            Role::Camera => &["camera/*"],
            Role::Console => &["replay/command"],
            Role::Recorder => &["recorder/status"],
            Role::Router => &["**"],
        }
    }

    /// The streams this role may subscribe to (beyond every health report).
    fn subscribes(self) -> &'static [&'static str] {
        match self {
            Role::Edge => &["glove/feedback"],
            Role::Robot => &["glove/state", "wrist/pose", "replay/command"],
            Role::Camera => &["hand/state"],
            Role::Recorder | Role::Console | Role::Router => &["**"],
            Role::Tracker => &[],
        }
    }

    /// The queryables this role answers (beyond its own clock and configuration).
    fn answers(self) -> &'static [&'static str] {
        match self {
            Role::Robot => &["robot/set-mode", "hand/info"],
            Role::Recorder => &["recorder/episode"],
            Role::Router => &["**"],
            _ => &[],
        }
    }

    /// The queryables this role may ask (beyond every clock and configuration).
    fn asks(self) -> &'static [&'static str] {
        match self {
            Role::Edge => &["robot/set-mode", "recorder/episode"],
            Role::Console => &["robot/set-mode", "recorder/episode", "hand/info"],
            Role::Recorder => &["hand/info"],
            Role::Router => &["**"],
            _ => &[],
        }
    }
}

/// Zenoh's access-control configuration (`access_control`) for `rig`: default deny, and per role what its peers
/// may send in and be sent, as the module's table says.
pub fn access_policy(rig: &str) -> Value {
    let key = |rel: &str| format!("dexmouse/{rig}/{rel}");
    let keys = |rels: &[&str]| rels.iter().map(|r| key(r)).collect::<Vec<_>>();
    let mut rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for role in Role::ALL {
        let r = role.name();
        let own: Vec<String> = role.agent_keys().iter().map(|a| (*a).to_owned()).collect();
        let own_keys = |prefix: &str| own.iter().map(|a| key(&format!("{prefix}/{a}"))).collect::<Vec<_>>();
        let everything = role == Role::Router;
        // What a peer of this role may send us (ingress) ...
        let mut put_in = keys(role.publishes());
        put_in.extend(own_keys("health"));
        let mut queryable_in = keys(role.answers());
        queryable_in.extend(own_keys("clock"));
        queryable_in.extend(own_keys("config"));
        let mut token_in = own_keys("presence");
        if everything {
            token_in = keys(&["**"]);
        }
        let mut sub_in = keys(role.subscribes());
        sub_in.push(key("health/*"));
        let mut query_in = keys(role.asks());
        query_in.extend(keys(&["clock/*", "config/*"]));
        // ... and what we may send it (egress): the samples it subscribes to, the answers to what it may ask, and the
        // queries and declarations it answers or needs.
        let mut put_out = keys(role.subscribes());
        put_out.push(key("health/*"));
        let rule = |id: &str, flow: &str, messages: &[&str], key_exprs: &[String]| {
            json!({
                "id": format!("{r}-{id}"),
                "permission": "allow",
                "flows": [flow],
                "messages": messages,
                "key_exprs": key_exprs,
            })
        };
        let mut ids = Vec::new();
        let mut add = |id: &str, flow: &str, messages: &[&str], key_exprs: Vec<String>| {
            if !key_exprs.is_empty() {
                rules.push(rule(id, flow, messages, &key_exprs));
                ids.push(format!("{r}-{id}"));
            }
        };
        add("put-in", "ingress", &["put", "delete"], put_in);
        add("queryable-in", "ingress", &["declare_queryable", "reply"], queryable_in.clone());
        add("token-in", "ingress", &["liveliness_token"], token_in);
        add("sub-in", "ingress", &["declare_subscriber"], sub_in);
        add("query-in", "ingress", &["query"], query_in.clone());
        add("put-out", "egress", &["put", "delete"], put_out);
        add("reply-out", "egress", &["reply"], query_in);
        add("query-out", "egress", &["query"], queryable_in);
        // Declarations we make may go to any member: each decides for itself what it sends us.
        add("declare-out", "egress", &["declare_subscriber", "declare_queryable", "liveliness_token"], keys(&["**"]));
        add(
            "liveliness",
            "ingress",
            &["liveliness_query", "declare_liveliness_subscriber"],
            keys(&["presence/*", "presence/**"]),
        );
        add(
            "liveliness-out",
            "egress",
            &["liveliness_query", "declare_liveliness_subscriber"],
            keys(&["presence/*", "presence/**"]),
        );
        subjects.push(json!({ "id": r, "cert_common_names": [role.common_name(rig)] }));
        policies.push(json!({ "id": r, "rules": ids, "subjects": [r] }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether the policy lets a peer of `role` do `message` on `key` in `flow` (the rules' key expressions are
    /// matched as a Zenoh "includes" with `*` for one chunk and `**` for any; enough for this policy's keys).
    fn allows(policy: &Value, role: Role, flow: &str, message: &str, key: &str) -> bool {
        let subject = role.name();
        let policy_rules: Vec<&str> = policy["policies"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|p| p["subjects"].as_array().unwrap().iter().any(|s| s == subject))
            .flat_map(|p| p["rules"].as_array().unwrap().iter().map(|r| r.as_str().unwrap()))
            .collect();
        policy["rules"].as_array().unwrap().iter().any(|r| {
            policy_rules.contains(&r["id"].as_str().unwrap())
                && r["flows"].as_array().unwrap().iter().any(|f| f == flow)
                && r["messages"].as_array().unwrap().iter().any(|m| m == message)
                && r["key_exprs"].as_array().unwrap().iter().any(|k| includes(k.as_str().unwrap(), key))
        })
    }

    fn includes(pattern: &str, key: &str) -> bool {
        fn go(p: &[&str], k: &[&str]) -> bool {
            match (p.first(), k.first()) {
                (None, None) => true,
                (Some(&"**"), _) => go(&p[1..], k) || (!k.is_empty() && go(p, &k[1..])),
                (Some(pc), Some(kc)) => {
                    let chunk = *pc == "*" || pc == kc || pc.strip_suffix("$*").is_some_and(|s| kc.starts_with(s));
                    chunk && go(&p[1..], &k[1..])
                }
                _ => false,
            }
        }
        go(&pattern.split('/').collect::<Vec<_>>(), &key.split('/').collect::<Vec<_>>())
    }

    #[test]
    fn only_the_edge_publishes_glove_state_and_only_the_robot_feedback_hand_and_mode() {
        let p = access_policy("lab1");
        let k = |rel: &str| format!("dexmouse/lab1/{rel}");
        for role in Role::ALL {
            let can = |rel: &str| allows(&p, role, "ingress", "put", &k(rel));
            assert_eq!(can("glove/state"), matches!(role, Role::Edge | Role::Router), "{role:?}");
            for rel in ["glove/feedback", "hand/command", "hand/state", "arm/state", "robot/mode"] {
                assert_eq!(can(rel), matches!(role, Role::Robot | Role::Router), "{role:?} {rel}");
            }
            assert_eq!(can("wrist/pose"), matches!(role, Role::Tracker | Role::Router), "{role:?}");
            assert_eq!(can("camera/wrist"), matches!(role, Role::Camera | Role::Router), "{role:?}");
            // Recorded commands are sent back from the operator's machines; only the robot takes them.
            let operator = matches!(role, Role::Edge | Role::Console | Role::Router);
            assert_eq!(can("replay/command"), operator, "{role:?}");
            let takes = allows(&p, role, "egress", "put", &k("replay/command"));
            let should = matches!(role, Role::Robot | Role::Recorder | Role::Console | Role::Router);
            assert_eq!(takes, should, "{role:?} is sent replayed commands");
            // Its own health only.
            if role != Role::Router {
                assert!(can(&format!("health/{}", role.agent_keys()[0].trim_end_matches("$*"))), "{role:?}");
                let other = if role == Role::Edge { "robot" } else { "edge" };
                assert!(!can(&format!("health/{other}")), "{role:?} may not speak for the {other}");
            }
        }
    }

    #[test]
    fn who_may_switch_modes_control_episodes_and_watch_the_glove() {
        let p = access_policy("lab1");
        let k = |rel: &str| format!("dexmouse/lab1/{rel}");
        for role in Role::ALL {
            let asks = |rel: &str| allows(&p, role, "ingress", "query", &k(rel));
            let operator = matches!(role, Role::Edge | Role::Console | Role::Router);
            assert_eq!(asks("robot/set-mode"), operator, "{role:?}");
            assert_eq!(asks("recorder/episode"), operator, "{role:?}");
            assert!(asks("clock/robot") && asks("config/recorder"), "{role:?}: status from any machine");
            let watches = allows(&p, role, "ingress", "declare_subscriber", &k("glove/state"));
            let delivered = allows(&p, role, "egress", "put", &k("glove/state"));
            let should = matches!(role, Role::Robot | Role::Recorder | Role::Console | Role::Router);
            assert_eq!((watches, delivered), (should, should), "{role:?}");
            assert!(allows(&p, role, "egress", "put", &k("health/robot")), "{role:?} gets health reports");
        }
        // Only the robot answers the mode switch, only the recorder episode control.
        for role in Role::ALL {
            let answers = |rel: &str| allows(&p, role, "ingress", "declare_queryable", &k(rel));
            assert_eq!(answers("robot/set-mode"), matches!(role, Role::Robot | Role::Router), "{role:?}");
            assert_eq!(answers("recorder/episode"), matches!(role, Role::Recorder | Role::Router), "{role:?}");
            assert_eq!(allows(&p, role, "ingress", "reply", &k("recorder/episode")), answers("recorder/episode"));
        }
    }

    #[test]
    fn the_policy_is_the_rigs_own_and_denies_by_default() {
        let p = access_policy("lab1");
        assert_eq!(p["default_permission"], "deny");
        assert_eq!(p["enabled"], true);
        assert!(!allows(&p, Role::Robot, "ingress", "put", "dexmouse/lab2/glove/feedback"), "another rig's keys");
        let cns: Vec<&str> =
            p["subjects"].as_array().unwrap().iter().map(|s| s["cert_common_names"][0].as_str().unwrap()).collect();
        assert_eq!(
            cns,
            ["edge.lab1", "robot.lab1", "tracker.lab1", "recorder.lab1", "camera.lab1", "console.lab1", "router.lab1"]
        );
        // Every rule id is unique and every policy names existing rules.
        let ids: Vec<&str> = p["rules"].as_array().unwrap().iter().map(|r| r["id"].as_str().unwrap()).collect();
        let mut unique = ids.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), ids.len());
        for pol in p["policies"].as_array().unwrap() {
            assert!(pol["rules"].as_array().unwrap().iter().all(|r| ids.contains(&r.as_str().unwrap())));
        }
        assert_eq!(Role::from_name("camera"), Some(Role::Camera));
        assert_eq!(Role::from_name("admin"), None);
    }
}
