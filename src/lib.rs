//! gimbal_rs: the dynamics of a 2.5-axis hand-held camera gimbal (see docs/MODEL.md).
//!
//! The physics (`params`, `profile`, `base`, `model`), the integrator (`integrate`) and runs
//! (`simulate`) are plain Rust; the Python bindings live in `python/` behind the `python` feature.

// `!(x > 0.0)` is how the checks below reject NaN along with the out-of-range values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Solver entry points take scipy's list of options.
#![allow(clippy::too_many_arguments)]
// Loops over the four bodies index several parallel arrays at once.
#![allow(clippy::needless_range_loop)]

pub mod designer;
pub mod error;
pub mod integrate;
pub mod kernel;
pub mod model;
pub mod random;
pub mod run;

#[cfg(feature = "python")]
mod python;

pub use error::{CoreError, Result};
pub use integrate::{SolverOptions, Stats, Status};
pub use model::base::{BaseMode, BasePose};
pub use model::params::Params;
pub use model::profile::{CubicSpline, Profile};
pub use model::{Model, Outputs};
pub use run::simulate::{simulate, simulate_with, Trajectory};
