//! The designer's questions (issue 14): inverse kinematics (camera orientation and pointing, with
//! the lock and pointing indices), inverse dynamics along a motion, the joint trajectory that
//! holds the camera still on a moving handle, and the exact linearisation about a state.

pub mod dynamics;
pub mod kinematics;

pub use dynamics::{
    eom_real, held_forces, hold_direction, hold_orientation, inverse_dynamics, joint_model,
    linearize, slide_acceleration, DirectionTarget, Hold, InverseDynamics, Linearization,
};
pub use kinematics::{
    camera_angles, check_rotation, motor_axes, pointing_angles, pointing_index, unit_direction,
    zxz, Angles, AtLock, Start, Strategy, LOCK_TOL,
};
