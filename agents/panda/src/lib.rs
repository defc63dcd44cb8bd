//! A deterministic simulated Franka Emika Panda and the robot agent that drives it.
//!
//! - [`kinematics`]: the published modified-DH model, limits, FK for every link, Jacobian.
//! - [`ik`]: damped least squares with joint limits and a null-space pull to the ready pose.
//! - [`trajectory`]: synchronised joint trapezoids and straight TCP lines at 100 Hz.
//! - [`world`]: table, the 8 x 8 drawer cabinet, tool rack, objects.
//! - [`collision`]: parry3d capsules and boxes (the one glam boundary).
//! - [`sim`]: the arm state, the motion primitives and stepping.
//! - [`goals`]: predicates for evaluation.
//! - [`agent`]: the robot agent component.
//! - [`render`]: a PNG of the arm and world, for visual checks.

pub mod agent;
pub mod collision;
pub mod goals;
pub mod ik;
pub mod kinematics;
pub mod render;
pub mod sim;
pub mod trajectory;
pub mod world;

pub use agent::RobotAgent;
pub use goals::Goal;
pub use sim::{ArmState, Failure, Panda, Safety};
pub use world::World;
