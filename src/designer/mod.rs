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

use crate::error::{CoreError, Result};
use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

thread_local! {
    /// The cancel flag of the designer call running on this thread (see [`cancellable`]).
    static CANCEL: RefCell<Option<Arc<AtomicBool>>> = const { RefCell::new(None) };
}

/// How many samples a designer loop does between two looks at its cancel flag.
const POLL_EVERY: usize = 1024;

/// Run `work` (a designer call) so that its per-sample loops stop with
/// [`CoreError::Cancelled`] soon after `cancel` is set: the Monte Carlo runs' cancel flag, which
/// the Python binding sets on Ctrl-C.
pub fn cancellable<T>(cancel: Arc<AtomicBool>, work: impl FnOnce() -> Result<T>) -> Result<T> {
    struct Reset;
    impl Drop for Reset {
        fn drop(&mut self) {
            CANCEL.with(|c| c.borrow_mut().take());
        }
    }
    CANCEL.with(|c| *c.borrow_mut() = Some(cancel));
    let _reset = Reset;
    work()
}

/// In a loop over samples, at sample `i`: an error once the call was cancelled.
#[inline]
pub fn poll(i: usize) -> Result<()> {
    if i % POLL_EVERY != 0 {
        return Ok(());
    }
    let cancelled = CANCEL.with(|c| {
        c.borrow()
            .as_ref()
            .is_some_and(|f| f.load(Ordering::Relaxed))
    });
    if cancelled {
        Err(CoreError::Cancelled)
    } else {
        Ok(())
    }
}
