//! The explicit Runge-Kutta integrator: Dormand-Prince 5(4) (scipy's RK45, the default) and,
//! on the same step controller and driver, Dormand-Prince 8(5,3) (scipy's DOP853, tableau in
//! [`dop853`]), with FSAL, scipy's error norms, step-size control and dense output, over
//! stack-allocated vectors.
//!
//! The design follows scipy's `scipy/integrate/_ivp/rk.py` so that, on the same problem and
//! tolerances, the accepted and rejected step counts agree with scipy's: the same initial-step
//! heuristic (Hairer, Norsett & Wanner, "Solving ODEs I", II.4), the same error norms, the same
//! safety factor and step-factor limits, the same FSAL bookkeeping. The driver [`solve_observed`]
//! lets an observer see every accepted step with its interpolant (events, dense output).

pub mod dense;
pub mod dop853;
pub mod method;
pub mod options;
pub mod pair;
pub mod rk45;
pub mod solver;
mod stages;
pub mod step;

pub use dense::*;
pub use method::*;
pub use options::*;
pub use pair::{Dop853, Pair, Rk45, Rows, STAGE_ROWS};
pub use rk45::tableau;
pub use solver::*;
pub use step::*;
