//! The robot: commands (motion primitives), results, state and speech.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::envelope::impl_event;
use crate::Envelope;

/// A motion primitive: the robot API the planner's programs call.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "primitive", rename_all = "snake_case", deny_unknown_fields)]
pub enum Primitive {
    /// Move the TCP to a position (base frame, metres), gripper pointing down.
    MoveGripperToPos {
        /// Target, metres.
        pos_m: [f64; 3],
    },
    /// Open the gripper fully.
    OpenGripper,
    /// Close the gripper.
    CloseGripper,
    /// Pick up the object at a position.
    PickUpObjAtPos {
        /// Object position, metres.
        pos_m: [f64; 3],
    },
    /// Place the held object at a position.
    PlaceObjAtPos {
        /// Place position, metres.
        pos_m: [f64; 3],
    },
    /// Hand the held object over at a position (the person's hand).
    HandOverAtPos {
        /// Hand-over position, metres.
        pos_m: [f64; 3],
    },
    /// Pull open the drawer whose handle is at a position.
    OpenDrawerAtPos {
        /// Handle position, metres.
        pos_m: [f64; 3],
    },
    /// Move the TCP along a direction.
    MoveInDirection {
        /// Direction (normalised by the robot).
        direction: [f64; 3],
        /// Distance, metres.
        distance_m: f64,
    },
    /// Point at a position (the confirmation gesture).
    PointAtPos {
        /// Target, metres.
        pos_m: [f64; 3],
    },
    /// Turn the gripper about the vertical through the TCP by an angle, counter-clockwise
    /// seen from above (the way a cap or lid opens); what it holds turns with it.
    TwistGripper {
        /// Angle, radians (negative: clockwise).
        angle_rad: f64,
    },
    /// Squeeze the held object: the fingers press 1 cm into it and let go again.
    Squeeze,
    /// Pour from the held container into the container at a position until the liquid there
    /// stands a height above its floor.
    PourIntoObjAtPos {
        /// The receiving container's position, metres.
        pos_m: [f64; 3],
        /// Liquid height wanted in it, metres.
        height_m: f64,
    },
    /// Draw a path with the held pen: the pen tip goes down on the surface under the first
    /// point, follows the points in order, and comes up after the last.
    DrawPath {
        /// The path, base frame, metres (only x and y matter: the pen stays on the surface).
        points_m: Vec<[f64; 3]>,
    },
    /// Pull open the hinged door whose handle is at a position.
    OpenDoorAtPos {
        /// Handle position, metres.
        pos_m: [f64; 3],
    },
    /// Turn the whole arm about its base's vertical axis, counter-clockwise seen from above.
    RotateInPlace {
        /// Angle, radians (negative: clockwise).
        angle_rad: f64,
    },
    /// Stop any motion now.
    Stop,
    /// Say something.
    Say {
        /// The words.
        text: String,
    },
}

/// A command for the robot (stream `robot/command`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RobotCommand {
    /// Message envelope.
    pub envelope: Envelope,
    /// Command id, unique per session; the result carries it back.
    pub command_id: u64,
    /// What to do.
    pub primitive: Primitive,
}

/// Why a command failed.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum CommandFailure {
    /// No joint configuration reaches the target.
    Unreachable,
    /// The motion would collide.
    Collision,
    /// No object at the position.
    NothingToGrasp,
    /// The gripper already holds something.
    GripperNotEmpty,
    /// The gripper holds nothing to place or hand over.
    GripperEmpty,
    /// The target is outside the workspace box.
    OutOfWorkspace,
    /// A coordinate is NaN or infinite, or an argument is out of its range.
    InvalidArgument,
    /// Another command is running.
    Busy,
    /// Stopped by a stop command.
    Stopped,
}

/// The result of a command (stream `robot/result`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RobotResult {
    /// Message envelope.
    pub envelope: Envelope,
    /// The command this answers.
    pub command_id: u64,
    /// Whether it succeeded.
    pub ok: bool,
    /// Why not, when it failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<CommandFailure>,
    /// A human-readable detail.
    pub detail: String,
}

/// The arm's state (stream `robot/state`, 100 Hz).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RobotState {
    /// Message envelope.
    pub envelope: Envelope,
    /// Joint positions, radians.
    pub joint_pos_rad: [f64; 7],
    /// TCP position in the base frame, metres.
    pub tcp_pos_base_m: [f64; 3],
    /// TCP orientation in the base frame, (x, y, z, w).
    pub tcp_rot_base_xyzw: [f64; 4],
    /// Gripper opening (both fingers), metres.
    pub gripper_width_m: f64,
    /// Id of the held object, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub held_object: Option<String>,
    /// The command being executed, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub active_command: Option<u64>,
}

/// Whether the robot states or asks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum SayKind {
    /// A statement.
    Statement,
    /// A yes/no question the participant answers.
    Question,
}

/// Robot speech (stream `robot/say`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RobotSay {
    /// Message envelope.
    pub envelope: Envelope,
    /// The words.
    pub text: String,
    /// Statement or question.
    pub kind: SayKind,
}

impl_event!(
    RobotCommand => RobotCommand,
    RobotResult => RobotResult,
    RobotState => RobotState,
    RobotSay => RobotSay,
);
