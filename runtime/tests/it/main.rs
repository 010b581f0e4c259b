//! The runtime's loop on a kinematic rig (hvs-control's test double for the robot, a synthetic
//! camera drawing the marker where the kinematics put it): no physics, no GPU. A simulated run
//! to the grasp, a robot without a gripper, and the real-time clock's stops: each fault's kind
//! from the fault, in the same slice; a failing recorder left out; a panic; an interruption.
#![allow(missing_docs, clippy::unwrap_used)]

mod rig;
mod runs;
