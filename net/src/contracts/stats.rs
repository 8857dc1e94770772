//! The names in the agents' stats files: one struct per kind of entry and agent, each field named exactly as in the
//! file. A producer fills the struct and calls `write_into`; a reader calls `from_stats`, which fails with a
//! [`MissingStat`] naming the agent and the entry instead of reading a missing one as 0.

use crate::telemetry::{AgentStats, LatencySummary, MissingStat};

/// Declares a struct of stats entries of one kind (`$map` in [`AgentStats`], read with `$get`), each field named
/// exactly as in the stats file.
macro_rules! stat_names {
    (
        $map:ident, $get:ident, $ty:ty,
        $(#[$doc:meta])* $name:ident { $($(#[$field_doc:meta])* $field:ident),* $(,)? }
    ) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, Default, PartialEq)]
        pub struct $name {
            $($(#[$field_doc])* pub $field: $ty,)*
        }

        impl $name {
            /// Every entry's name, as in the stats file, in declaration order.
            pub const NAMES: &'static [&'static str] = &[$(stringify!($field)),*];

            /// The entries as (name, value) pairs, in declaration order (e.g. a health report's counters).
            pub fn to_pairs(&self) -> Vec<(String, $ty)> {
                vec![$((stringify!($field).to_owned(), self.$field)),*]
            }

            /// Writes every entry into `stats`.
            pub fn write_into(&self, stats: &mut AgentStats) {
                $(stats.$map.insert(stringify!($field).to_owned(), self.$field);)*
            }

            /// Reads every entry from `stats`; a missing one is an error naming the agent and the entry.
            pub fn from_stats(stats: &AgentStats) -> Result<Self, MissingStat> {
                Ok(Self { $($field: stats.$get(stringify!($field))?,)* })
            }
        }
    };
}

stat_names! { counters, counter, u64,
    /// The edge agent's counters (stats file and health report).
    EdgeCounters {
        /// Glove frames read from the port.
        glove_frames,
        /// Glove frames published.
        glove_published,
        /// Frames skipped as corrupt (framing or CRC).
        frame_errors,
        /// Frames that did not decode.
        decode_errors,
        /// Gaps in the glove's sequence numbers.
        seq_gaps,
        /// Times the port was opened.
        connects,
        /// Failed attempts to open the port.
        open_failures,
        /// Handshakes completed.
        handshakes,
        /// Times the port vanished.
        port_losses,
        /// Glove frames reporting an encoder fault.
        glove_encoder_fault_frames,
        /// Loop overruns the glove reported.
        glove_loop_overruns,
        /// Feedback messages received.
        feedback_received,
        /// Feedback messages written to the port.
        feedback_written,
        /// Failed writes to the port.
        write_errors,
        /// Times the glove's force was released because feedback stopped.
        releases,
        /// Of those, the ones while the glove kept streaming (the feedback went missing, not the glove).
        releases_while_streaming,
        /// Times the robot agent left the rig (its presence went; the glove was released at once).
        robot_departures,
        /// Feedback samples that did not decode.
        feedback_decode_errors,
        /// Feedback not written because it arrived older than the feedback timeout.
        feedback_stale,
    }
}

stat_names! { latency, latency_summary, LatencySummary,
    /// The edge agent's latencies.
    EdgeLatency {
        /// Edge receive of a glove frame → the glove reports the force applied.
        force_loop,
        /// Edge receive of a glove frame → its feedback written to the glove's port.
        feedback_to_port,
        /// Of that, the robot's stamp of the feedback (just before its put) → written to the glove's port (the
        /// Zenoh hop back and the edge's work; two clocks, meaningful where both agents share one).
        robot_to_port,
        /// Of that, the robot's stamp of the feedback → the edge's receive callback: the Zenoh hop back alone.
        robot_to_edge,
        /// Edge receive of a glove frame → its put to Zenoh returned (the edge's own work on the way out).
        receive_to_put,
    }
}

stat_names! { counters, counter, u64,
    /// The robot agent's hand-loop counters (stats file and health report).
    RobotCounters {
        /// Glove samples taken from the queue.
        glove_samples,
        /// Gaps in the glove's sequence numbers.
        glove_seq_gaps,
        /// Glove samples dropped because the queue was full.
        glove_queue_drops,
        /// Glove samples that a newer one in the same backlog replaced before they were commanded (a hand whose
        /// bus cycle is longer than the glove's period: the Inspire RH56 over Modbus).
        glove_superseded,
        /// Hand commands published.
        hand_commands,
        /// Feedback messages published.
        feedback_published,
        /// Hand states published.
        hand_states,
        /// Hand driver errors.
        hand_errors,
        /// Times the hand held because the glove was stale.
        holds,
        /// Joint faults the hand reported.
        joint_faults,
        /// Replayed commands sent to the hand (replay mode).
        replay_commands,
        /// Replayed commands ignored (outside replay mode, or of the wrong length).
        replay_ignored,
        /// Glove samples (and replayed commands) that did not decode.
        glove_decode_errors,
        /// Targets clamped to the joint limits.
        targets_clamped,
        /// Targets slowed to the speed limit.
        targets_rate_limited,
        /// Non-finite targets replaced.
        targets_non_finite,
    }
}

stat_names! { latency, latency_summary, LatencySummary,
    /// The robot agent's latencies.
    RobotLatency {
        /// Edge receive of a glove frame → the hand command written.
        glove_to_hand,
        /// Of that, edge receive → the frame in the robot's receive callback (the edge's work and the Zenoh hop;
        /// two clocks, meaningful where both agents share one, as in the demo).
        glove_to_robot,
        /// And the robot's receive callback → the hand command written (the robot's own work).
        robot_to_hand,
    }
}

stat_names! { values, value, f64,
    /// The robot agent's values.
    RobotValues {
        /// The largest penetration of an operator finger past the robot's (blocked) finger, ticks.
        max_penetration_ticks,
    }
}

stat_names! { counters, counter, u64,
    /// The robot agent's arm-loop counters (only with an arm).
    ArmCounters {
        /// Arm cycles run.
        arm_cycles,
        /// Cycles that started after their time.
        arm_late_cycles,
        /// Arm driver errors.
        arm_errors,
        /// IK solves.
        ik_solves,
        /// IK solves without a solution.
        ik_failures,
        /// Times the clutch engaged.
        clutch_engagements,
        /// Times the wrist pose was lost while engaged.
        pose_losses,
        /// Targets clamped to the workspace box.
        workspace_clamped,
        /// Arm commands clamped to the position limits.
        arm_position_clamped,
        /// Arm commands slowed to the velocity limits.
        arm_velocity_limited,
        /// Arm commands slowed to the acceleration limits.
        arm_acceleration_limited,
        /// Arm commands refused.
        arm_commands_refused,
        /// Wrist poses that did not decode.
        wrist_pose_decode_errors,
        /// Wrist poses rejected as impossible.
        wrist_poses_rejected,
        /// Replayed arm targets taken (replay mode).
        arm_replay_targets,
        /// Replayed arm targets ignored (outside replay mode, or malformed).
        arm_replay_ignored,
        /// Times the arm went into fault (teleoperation held).
        arm_faults,
    }
}

stat_names! { values, value, f64,
    /// The robot agent's arm-loop values (only with an arm, after at least one IK solve).
    ArmValues {
        /// IK solve time, median, µs.
        ik_solve_us_p50,
        /// IK solve time, 99th percentile, µs.
        ik_solve_us_p99,
        /// IK solve time, largest, µs.
        ik_solve_us_max,
        /// Distance between the tip's target and its measured position at each IK solve, median, mm.
        arm_tracking_error_mm_p50,
        /// The same, 99th percentile, mm.
        arm_tracking_error_mm_p99,
        /// The same, largest, mm.
        arm_tracking_error_mm_max,
    }
}

stat_names! { counters, counter, u64,
    /// A camera agent's counters (its health reports and stats).
    CameraCounters {
        /// Frames published.
        frames,
        /// Frames the device or its driver dropped (gaps in its frame counter, less the corrupted frames).
        device_drops,
        /// Frames the device marked as corrupted (not published).
        corrupted,
        /// Puts that failed.
        publish_errors,
    }
}

stat_names! { counters, counter, u64,
    /// The simulated glove's counters.
    SimGloveCounters {
        /// State frames sent.
        state_frames,
        /// Frames during which an actuator rendered force.
        engaged_frames,
        /// Bursts of garbage injected on the link.
        garbage_bursts,
        /// Host messages received.
        host_messages,
        /// Feedback messages received.
        feedback_messages,
        /// Host messages that did not decode.
        host_errors,
        /// Bytes dropped because the host did not read them.
        unread_drops,
        /// Loop deadlines missed.
        loop_overruns,
        /// 1 if the glove's loop ran under `SCHED_FIFO`, else 0.
        sched_fifo,
    }
}

stat_names! { counters, counter, u64,
    /// The recorder's counters.
    RecorderCounters {
        /// Messages written.
        recorded,
        /// Samples dropped because the queue was full.
        dropped,
        /// Samples received outside any episode.
        outside_episodes,
        /// Episodes finished.
        episodes,
        /// Sequence gaps over every finished episode's streams (samples lost before they reached the recorder).
        gaps,
        /// Times a stream stopped arriving during an episode (`dexmouse_recorder::watch`), over every finished
        /// episode.
        silences,
    }
}

/// The recorder's note naming its last episode's file (or the dataset folder).
pub const RECORDING_NOTE: &str = "recording";

stat_names! { counters, counter, u64,
    /// The simulated tracker's counters.
    TrackerCounters {
        /// Poses published.
        poses,
        /// Poses published as not tracked.
        untracked,
    }
}

stat_names! { counters, counter, u64,
    /// The virtual servos' counters.
    SimServosCounters {
        /// Instructions received.
        instructions,
        /// Packets that did not decode.
        bad_packets,
        /// Status packets sent.
        replies,
    }
}
