//! The Kortex messages this stack sends and reads, as `prost` structs written from the protos' field numbers
//! (`Kinovarobotics/ros_kortex`, folder `kortex_driver/protos/`: `Session.proto`, `Base.proto`,
//! `BaseCyclic.proto`, `Common.proto`). Fields this stack does not use are left out: protobuf decoders skip
//! unknown fields, so a real arm's fuller messages decode.

use prost::Message;

/// `Kinova.Api.Common.Empty`.
#[derive(Clone, Copy, PartialEq, Eq, Message)]
pub struct Empty {}

/// `Kinova.Api.Session.CreateSessionInfo`.
#[derive(Clone, PartialEq, Eq, Message)]
pub struct CreateSessionInfo {
    /// The user.
    #[prost(string, tag = "1")]
    pub username: String,
    /// Inactivity (ms) after which the session closes by itself.
    #[prost(uint32, tag = "2")]
    pub session_inactivity_timeout: u32,
    /// The user's password.
    #[prost(string, tag = "3")]
    pub password: String,
    /// Inactivity (ms) after which the arm stops the motions this session started.
    #[prost(uint32, tag = "4")]
    pub connection_inactivity_timeout: u32,
}

/// `Kinova.Api.Base.ServoingMode`.
pub mod servoing_mode {
    /// High-level control through the base (the arm's own trajectories).
    pub const SINGLE_LEVEL: i32 = 2;
    /// Low-level servoing: the client streams every actuator's position at 1 kHz.
    pub const LOW_LEVEL: i32 = 3;
}

/// `Kinova.Api.Common.ArmState`, the states this stack tells apart.
pub mod arm_state {
    /// In fault: it ignores commands until the faults are cleared.
    pub const IN_FAULT: i32 = 4;
    /// Low-level servoing.
    pub const SERVOING_LOW_LEVEL: i32 = 6;
    /// Ready (single-level servoing).
    pub const SERVOING_READY: i32 = 7;
}

/// `Kinova.Api.Base.ServoingModeInformation`.
#[derive(Clone, Copy, PartialEq, Eq, Message)]
pub struct ServoingModeInformation {
    /// [`servoing_mode`].
    #[prost(int32, tag = "1")]
    pub servoing_mode: i32,
}

/// `Kinova.Api.BaseCyclic.ActuatorCommand`.
#[derive(Clone, Copy, PartialEq, Message)]
pub struct ActuatorCommand {
    /// The command's id: the frame's id (the low 16 bits a sequence number).
    #[prost(fixed32, tag = "1")]
    pub command_id: u32,
    /// 1: servoing (as Kinova's low-level examples set it).
    #[prost(fixed32, tag = "2")]
    pub flags: u32,
    /// Target position, degrees (0..360).
    #[prost(float, tag = "3")]
    pub position: f32,
    /// Target velocity, degrees per second.
    #[prost(float, tag = "4")]
    pub velocity: f32,
    /// Target joint torque, N·m (unused in position servoing).
    #[prost(float, tag = "5")]
    pub torque_joint: f32,
    /// Target motor current, A (unused in position servoing).
    #[prost(float, tag = "6")]
    pub current_motor: f32,
}

/// `Kinova.Api.BaseCyclic.Command`.
#[derive(Clone, PartialEq, Message)]
pub struct Command {
    /// The frame's id, echoed by its feedback; wraps at 65535.
    #[prost(fixed32, tag = "1")]
    pub frame_id: u32,
    /// One per actuator, base to tip.
    #[prost(message, repeated, tag = "2")]
    pub actuators: Vec<ActuatorCommand>,
}

/// `Kinova.Api.BaseCyclic.BaseFeedback`, the fields this stack reads.
#[derive(Clone, Copy, PartialEq, Message)]
pub struct BaseFeedback {
    /// [`arm_state`].
    #[prost(int32, tag = "2")]
    pub active_state: i32,
    /// The arm's fault flags, bank A (0: none).
    #[prost(fixed32, tag = "31")]
    pub fault_bank_a: u32,
    /// The arm's fault flags, bank B.
    #[prost(fixed32, tag = "32")]
    pub fault_bank_b: u32,
}

/// `Kinova.Api.BaseCyclic.ActuatorFeedback`, the fields this stack reads.
#[derive(Clone, Copy, PartialEq, Message)]
pub struct ActuatorFeedback {
    /// The id of the command this answers.
    #[prost(fixed32, tag = "1")]
    pub command_id: u32,
    /// Status flags.
    #[prost(fixed32, tag = "2")]
    pub status_flags: u32,
    /// Position, degrees (0..360).
    #[prost(float, tag = "4")]
    pub position: f32,
    /// Velocity, degrees per second.
    #[prost(float, tag = "5")]
    pub velocity: f32,
    /// Torque, N·m.
    #[prost(float, tag = "6")]
    pub torque: f32,
    /// Fault flags, bank A.
    #[prost(fixed32, tag = "11")]
    pub fault_bank_a: u32,
    /// Fault flags, bank B.
    #[prost(fixed32, tag = "12")]
    pub fault_bank_b: u32,
}

/// `Kinova.Api.BaseCyclic.Feedback`.
#[derive(Clone, PartialEq, Message)]
pub struct Feedback {
    /// The id of the command frame this answers.
    #[prost(fixed32, tag = "1")]
    pub frame_id: u32,
    /// The base.
    #[prost(message, optional, tag = "2")]
    pub base: Option<BaseFeedback>,
    /// One per actuator, base to tip.
    #[prost(message, repeated, tag = "3")]
    pub actuators: Vec<ActuatorFeedback>,
}

/// Degrees as Kortex takes them, wrapped into 0..360, from radians.
pub fn to_kortex_deg(rad: f64) -> f32 {
    rad.to_degrees().rem_euclid(360.0) as f32
}

/// Radians in (−π, π] from Kortex's 0..360 degrees (as `ros2_kortex` wraps them).
pub fn from_kortex_deg(deg: f32) -> f64 {
    let r = f64::from(deg).to_radians().rem_euclid(std::f64::consts::TAU);
    if r > std::f64::consts::PI { r - std::f64::consts::TAU } else { r }
}

/// `angle_rad` moved by whole turns to lie nearest `reference_rad`: Kortex reports and takes angles modulo a turn,
/// and a continuous joint may have turned further.
pub fn unwrap_near(angle_rad: f64, reference_rad: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    angle_rad + ((reference_rad - angle_rad) / tau).round() * tau
}
