//! The explicit Runge-Kutta integrator: Dormand-Prince 5(4) (scipy's RK45, the default) and,
//! on the same step controller and driver, Dormand-Prince 8(5,3) (scipy's DOP853, tableau in
//! [`crate::dop853`]), with FSAL, scipy's error norms, step-size control and dense output, over
//! stack-allocated vectors.
//!
//! The design follows scipy's `scipy/integrate/_ivp/rk.py` so that, on the same problem and
//! tolerances, the accepted and rejected step counts agree with scipy's: the same initial-step
//! heuristic (Hairer, Norsett & Wanner, "Solving ODEs I", II.4), the same error norms, the same
//! safety factor and step-factor limits, the same FSAL bookkeeping. The driver [`solve_observed`]
//! lets an observer see every accepted step with its interpolant (events, dense output).

use crate::error::{exact, g, CoreError, Result};
use crate::kernel::Real;
use nalgebra::SVector;
use std::sync::atomic::{AtomicBool, Ordering};

/// The Dormand-Prince 5(4) tableau (Dormand & Prince 1980; Shampine 1986 for the dense output).
pub mod tableau {
    pub const STAGES: usize = 6;
    pub const C: [f64; 6] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0];
    pub const A: [[f64; 5]; 6] = [
        [0.0, 0.0, 0.0, 0.0, 0.0],
        [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0],
        [
            19372.0 / 6561.0,
            -25360.0 / 2187.0,
            64448.0 / 6561.0,
            -212.0 / 729.0,
            0.0,
        ],
        [
            9017.0 / 3168.0,
            -355.0 / 33.0,
            46732.0 / 5247.0,
            49.0 / 176.0,
            -5103.0 / 18656.0,
        ],
    ];
    /// Fifth-order weights (the propagated solution).
    pub const B: [f64; 6] = [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ];
    /// Error weights: B minus the embedded fourth-order weights, over the 7 FSAL stages.
    pub const E: [f64; 7] = [
        -71.0 / 57600.0,
        0.0,
        71.0 / 16695.0,
        -71.0 / 1920.0,
        17253.0 / 339200.0,
        -22.0 / 525.0,
        1.0 / 40.0,
    ];
    /// Dense-output coefficients: y(t_old + x h) = y_old + h sum_j (K^T P)_j x^(j+1).
    pub const P: [[f64; 4]; 7] = [
        [
            1.0,
            -8048581381.0 / 2820520608.0,
            8663915743.0 / 2820520608.0,
            -12715105075.0 / 11282082432.0,
        ],
        [0.0, 0.0, 0.0, 0.0],
        [
            0.0,
            131558114200.0 / 32700410799.0,
            -68118460800.0 / 10900136933.0,
            87487479700.0 / 32700410799.0,
        ],
        [
            0.0,
            -1754552775.0 / 470086768.0,
            14199869525.0 / 1410260304.0,
            -10690763975.0 / 1880347072.0,
        ],
        [
            0.0,
            127303824393.0 / 49829197408.0,
            -318862633887.0 / 49829197408.0,
            701980252875.0 / 199316789632.0,
        ],
        [
            0.0,
            -282668133.0 / 205662961.0,
            2019193451.0 / 616988883.0,
            -1453857185.0 / 822651844.0,
        ],
        [
            0.0,
            40617522.0 / 29380423.0,
            -110615467.0 / 29380423.0,
            69997945.0 / 29380423.0,
        ],
    ];
    /// Order of the error estimator; the step-size exponent is -1 / (ORDER + 1).
    pub const ERROR_ESTIMATOR_ORDER: i32 = 4;
}

/// The integration method, as scipy's `solve_ivp(method=...)` names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Dormand-Prince 5(4), 6 evaluations per step, 4th-order dense output.
    #[default]
    Rk45,
    /// Dormand-Prince 8(5,3), 12 evaluations per step, 7th-order dense output (3 more
    /// evaluations for each step the output is asked of).
    Dop853,
}

impl Method {
    /// The method named as in scipy (`"RK45"`, `"DOP853"`).
    pub fn from_name(name: &str) -> Result<Method> {
        match name {
            "RK45" => Ok(Method::Rk45),
            "DOP853" => Ok(Method::Dop853),
            other => Err(CoreError::invalid(
                "method",
                other,
                "expected \"RK45\" (the default) or \"DOP853\" (fewer evaluations at tight \
                 tolerances)",
            )),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Method::Rk45 => "RK45",
            Method::Dop853 => "DOP853",
        }
    }

    /// Order of the error estimator: the error controlled is ~ h^(order + 1).
    pub fn error_estimator_order(self) -> i32 {
        match self {
            Method::Rk45 => tableau::ERROR_ESTIMATOR_ORDER,
            Method::Dop853 => crate::dop853::tableau::ERROR_ESTIMATOR_ORDER,
        }
    }

    /// The step-size exponent -1 / (order + 1).
    pub fn error_exponent(self) -> f64 {
        -1.0 / (self.error_estimator_order() as f64 + 1.0)
    }

    /// Coefficient rows of one step's interpolant besides its start state (see [`Interp`]).
    pub fn dense_rows(self) -> usize {
        match self {
            Method::Rk45 => 4,
            Method::Dop853 => 7,
        }
    }

    /// Right-hand-side evaluations of one step attempt.
    pub fn stages(self) -> usize {
        match self {
            Method::Rk45 => tableau::STAGES,
            Method::Dop853 => crate::dop853::tableau::STAGES,
        }
    }
}

/// Which evaluation of the right-hand side the solver asks for, so that a caller can keep
/// what a later evaluation reads again (a run's one-state cache in `simulate`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// At a state no later evaluation reads: a stage inside the step, the initial step's
    /// trial, DOP853's dense-output stages.
    Inner,
    /// A stage at the step's end time t + h (c = 1) before the new state's: the next
    /// evaluation reads the same time.
    AtEnd,
    /// The derivative at the step's new state (FSAL), at the time the stage before read.
    New,
    /// [`Stage::New`] of a step that reaches the end of the span: a restart from there (a
    /// sampled controller's next interval) reads the same state.
    Final,
    /// The derivative at the initial state.
    Initial,
}

impl Stage {
    /// Stage `s` of an attempt by a tableau with nodes `c` and `stages` stages (the FSAL
    /// stage is `stages`), on a step that ends the span (`last`).
    #[inline(always)]
    fn of(s: usize, stages: usize, c: &[f64], last: bool) -> Stage {
        if s == stages {
            if last {
                Stage::Final
            } else {
                Stage::New
            }
        } else if c[s] == 1.0 {
            Stage::AtEnd
        } else {
            Stage::Inner
        }
    }
}

/// Step-size control constants (scipy's values).
pub const SAFETY: f64 = 0.9;
pub const MIN_FACTOR: f64 = 0.2;
pub const MAX_FACTOR: f64 = 10.0;
/// rtol below this is raised to it (scipy does the same: 100 machine epsilons).
pub const MIN_RTOL: f64 = 100.0 * f64::EPSILON;

/// `y + h sum_j a[j] k[j]` over the stages in `k` (an explicit Runge-Kutta stage state or the
/// new state, for every tableau): summed in stage order from `a[0] k[0]`, zero coefficients
/// skipped (they would add exact zeros), the same rounding for a single sample and the lanes.
#[inline(always)]
pub(crate) fn combine<T: Real, const D: usize>(
    y: &[T; D],
    h: T,
    k: &[[T; D]],
    a: &[f64],
) -> [T; D] {
    let mut out = *y;
    for c in 0..D {
        let mut dy = k[0][c] * a[0];
        for j in 1..k.len() {
            if a[j] != 0.0 {
                dy += k[j][c] * a[j];
            }
        }
        out[c] = y[c] + dy * h;
    }
    out
}

/// One Dormand-Prince attempt from `(t, y)` with step `h`, written once for a single sample
/// (`f64`) and for the lanes (each lane with its own t and h): `k[0]` holds the FSAL
/// derivative at `(t, y)`; fills the other stages (the last one, `k[STAGES]`, is the derivative
/// at the new state) and returns the new state and the RMS error norm. Zero coefficients of the
/// tableau are skipped (they would add exact zeros).
#[inline(always)]
pub(crate) fn attempt<T: Real, const D: usize, E>(
    t: T,
    y: &[T; D],
    h: T,
    k: &mut [[T; D]; tableau::STAGES + 1],
    atol: &[f64; D],
    rtol: f64,
    mut rhs: impl FnMut(usize, T, &[T; D]) -> std::result::Result<[T; D], E>,
) -> std::result::Result<([T; D], T), E> {
    use tableau::{A, B, C, E as ERR, STAGES};
    for s in 1..STAGES {
        let ys = combine(y, h, &k[..s], &A[s]);
        k[s] = rhs(s, t + h * C[s], &ys)?;
    }
    let y_new = combine(y, h, &k[..STAGES], &B);
    k[STAGES] = rhs(STAGES, t + h, &y_new)?;
    let mut sum = T::splat(0.0);
    for c in 0..D {
        let scale = y[c].abs().gt_max(y_new[c].abs()) * rtol + atol[c];
        let mut err = k[0][c] * ERR[0];
        for j in 1..=STAGES {
            if ERR[j] != 0.0 {
                err += k[j][c] * ERR[j];
            }
        }
        let e = err * h / scale;
        sum += e * e;
    }
    Ok((y_new, (sum / D as f64).sqrt()))
}

/// The RMS norm of `v` (a plain sum, the same for every D).
#[inline]
fn rms<const D: usize>(v: &[f64; D]) -> f64 {
    let mut s = 0.0;
    for x in v {
        s += x * x;
    }
    (s / D as f64).sqrt()
}

/// scipy's `select_initial_step` (Hairer, Norsett & Wanner, II.4), first half: the trial
/// step `h0` (to evaluate `f1 = f(t0 + h0, y0 + h0 f0)` at) and the norm `d1` of `f0`.
pub(crate) fn initial_trial<const D: usize>(
    y0: &[f64; D],
    f0: &[f64; D],
    atol: &[f64; D],
    rtol: f64,
    interval: f64,
) -> (f64, f64) {
    let scale: [f64; D] = std::array::from_fn(|i| atol[i] + y0[i].abs() * rtol);
    let d0 = rms::<D>(&std::array::from_fn(|i| y0[i] / scale[i]));
    let d1 = rms::<D>(&std::array::from_fn(|i| f0[i] / scale[i]));
    let h0 = if d0 < 1e-5 || d1 < 1e-5 {
        1e-6
    } else {
        0.01 * d0 / d1
    };
    (h0.min(interval), d1)
}

/// `select_initial_step`, second half: the first step from `f1` (see [`initial_trial`]), for
/// `method` (its error estimator's order sets the exponent).
pub(crate) fn initial_step_of<const D: usize>(
    method: Method,
    y0: &[f64; D],
    f0: &[f64; D],
    f1: &[f64; D],
    atol: &[f64; D],
    rtol: f64,
    (h0, d1): (f64, f64),
    interval: f64,
    max_step: f64,
) -> f64 {
    let scale: [f64; D] = std::array::from_fn(|i| atol[i] + y0[i].abs() * rtol);
    let d2 = rms::<D>(&std::array::from_fn(|i| (f1[i] - f0[i]) / scale[i])) / h0;
    let h1 = if d1 <= 1e-15 && d2 <= 1e-15 {
        (h0 * 1e-3).max(1e-6)
    } else {
        (0.01 / d1.max(d2)).powf(1.0 / (method.error_estimator_order() as f64 + 1.0))
    };
    (100.0 * h0).min(h1).min(interval).min(max_step)
}

/// scipy's step-size control for one sample, shared by [`Solver`] (every method) and the Monte
/// Carlo lanes: the step clipped to [min_step, max_step] when a step begins, the trial clipped to
/// the end of the span, the accept/reject rule with the safety factor and the method's error
/// exponent, and no growth after a rejection.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StepControl {
    /// The step size to try next.
    pub h_abs: f64,
    min_step: f64,
    rejected: bool,
    last_nonfinite: bool,
    exponent: f64,
}

impl Default for StepControl {
    fn default() -> Self {
        StepControl::new(0.0)
    }
}

impl StepControl {
    /// RK45's controller.
    pub(crate) fn new(h_abs: f64) -> Self {
        StepControl::of(Method::Rk45, h_abs)
    }

    /// The controller of `method`.
    pub(crate) fn of(method: Method, h_abs: f64) -> Self {
        StepControl {
            h_abs,
            min_step: 0.0,
            rejected: false,
            last_nonfinite: false,
            exponent: method.error_exponent(),
        }
    }

    /// Begin a step at `t` (moving in `direction`).
    #[inline(always)]
    pub(crate) fn begin(&mut self, t: f64, direction: f64, max_step: f64) {
        let next = if direction > 0.0 {
            t.next_up()
        } else {
            t.next_down()
        };
        self.min_step = 10.0 * (next - t).abs();
        self.h_abs = if self.h_abs > max_step {
            max_step
        } else if self.h_abs < self.min_step {
            self.min_step
        } else {
            self.h_abs
        };
        self.rejected = false;
        self.last_nonfinite = false;
    }

    /// The failure at `t` once the step can shrink no more.
    #[inline(always)]
    pub(crate) fn stalled(&self, t: f64) -> Option<Status> {
        if self.h_abs < self.min_step {
            Some(if self.last_nonfinite {
                Status::NonFinite { t }
            } else {
                Status::StepSizeTooSmall { t }
            })
        } else {
            None
        }
    }

    /// The trial step from `t` towards `t_bound`: its end and signed length.
    #[inline(always)]
    pub(crate) fn trial(&mut self, t: f64, direction: f64, t_bound: f64) -> (f64, f64) {
        let mut t_new = t + self.h_abs * direction;
        if direction * (t_new - t_bound) > 0.0 {
            t_new = t_bound;
        }
        let h = t_new - t;
        self.h_abs = h.abs();
        (t_new, h)
    }

    /// Accept (true) or reject the trial by its error norm, and size the next trial. NaN norms
    /// (a non-finite trial state) are rejected with the smallest factor.
    #[inline(always)]
    pub(crate) fn judge(&mut self, error_norm: f64) -> bool {
        if error_norm < 1.0 {
            let mut factor = if error_norm == 0.0 {
                MAX_FACTOR
            } else {
                MAX_FACTOR.min(SAFETY * error_norm.powf(self.exponent))
            };
            if self.rejected {
                factor = factor.min(1.0);
            }
            self.h_abs *= factor;
            return true;
        }
        self.last_nonfinite = !error_norm.is_finite();
        let factor = if self.last_nonfinite {
            MIN_FACTOR
        } else {
            MIN_FACTOR.max(SAFETY * error_norm.powf(self.exponent))
        };
        self.h_abs *= factor;
        self.rejected = true;
        false
    }
}
/// Asks a running integration to stop: a flag set from another thread, or a check for Ctrl-C.
/// Polled every `CANCEL_CHECK_EVERY` step attempts.
pub trait Cancel {
    fn cancelled(&self) -> bool;
}

impl Cancel for AtomicBool {
    fn cancelled(&self) -> bool {
        self.load(Ordering::Relaxed)
    }
}

/// How many steps pass between checks of the cancel flag.
const CANCEL_CHECK_EVERY: usize = 64;

/// Solver options, as scipy's `solve_ivp` names them.
#[derive(Debug, Clone, PartialEq)]
pub struct SolverOptions {
    pub rtol: f64,
    /// One value for every component, or one per component.
    pub atol: Vec<f64>,
    pub first_step: Option<f64>,
    pub max_step: f64,
    /// Cap on the number of step attempts (accepted plus rejected).
    pub max_steps: usize,
    pub method: Method,
}

impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions {
            rtol: 1e-6,
            atol: vec![1e-9],
            first_step: None,
            max_step: f64::INFINITY,
            max_steps: 1_000_000,
            method: Method::Rk45,
        }
    }
}

impl SolverOptions {
    /// The most step attempts a run may allow: 2^53, the largest count a double (Python's
    /// float, TOML's number) holds exactly; a run never needs as many.
    pub const MAX_STEPS: usize = 1 << 53;

    /// The one rule for each option's value, whoever gives it (simulate, the Monte Carlo
    /// batches, the study files' [solver] table: Python calls this through
    /// `_core.check_solver_options`): rtol finite and > 0 (below [`MIN_RTOL`] it is raised to
    /// it, as scipy does); atol finite and > 0 (0 fails wherever a state component is exactly
    /// 0, as at rest: the error test divides 0 by 0); first_step finite and > 0; max_step > 0
    /// (inf: none); max_steps from 1 to [`Self::MAX_STEPS`].
    pub fn check(&self) -> Result<()> {
        if !(self.rtol > 0.0) || !self.rtol.is_finite() {
            return Err(CoreError::invalid(
                "rtol",
                self.rtol,
                "must be a finite number > 0 (e.g. 1e-6)",
            ));
        }
        if let Some(a) = self.atol.iter().find(|a| !(**a > 0.0) || !a.is_finite()) {
            return Err(CoreError::invalid(
                "atol",
                a,
                "must be finite and > 0 (a zero absolute tolerance fails wherever a state \
                 component is exactly 0, as at rest); use a small value such as 1e-12",
            ));
        }
        if !(self.max_step > 0.0) {
            return Err(CoreError::invalid(
                "max_step",
                self.max_step,
                "must be > 0 (inf: no limit)",
            ));
        }
        if let Some(h) = self.first_step {
            if !(h > 0.0) || !h.is_finite() {
                return Err(CoreError::invalid(
                    "first_step",
                    h,
                    "must be finite and > 0",
                ));
            }
        }
        Self::check_max_steps(self.max_steps as i128)
    }

    /// max_steps from 1 to [`Self::MAX_STEPS`] (any integer given: a negative one too).
    pub fn check_max_steps(n: i128) -> Result<()> {
        if n < 1 || n > Self::MAX_STEPS as i128 {
            return Err(CoreError::invalid(
                "max_steps",
                n,
                format!("must be an integer from 1 to 2**53 = {}", Self::MAX_STEPS),
            ));
        }
        Ok(())
    }

    /// [`Self::check`], and one atol or one per state component (`dim` of them).
    pub fn validate(&self, dim: usize) -> Result<()> {
        self.check()?;
        if self.atol.len() != 1 && self.atol.len() != dim {
            return Err(CoreError::invalid(
                "atol",
                format!("{} values", self.atol.len()),
                format!("give one value or one per state component ({dim})"),
            ));
        }
        Ok(())
    }
}

/// Counters of one integration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Right-hand-side evaluations by the solver (output evaluations are not counted).
    pub nfev: usize,
    pub n_accepted: usize,
    pub n_rejected: usize,
}

/// How an integration ended (scipy's `status`: 0 success, 1 a terminal event, -1 failure).
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    Success,
    /// A terminal event stopped the run at `t`.
    Terminated {
        t: f64,
    },
    StepSizeTooSmall {
        t: f64,
    },
    TooManySteps {
        t: f64,
        max_steps: usize,
    },
    NonFinite {
        t: f64,
    },
    /// A joint came to rest against its stop (impacts without progress in time).
    RestingOnStop {
        t: f64,
        joint: usize,
    },
    /// An output of the motors or the controller (`crate::control::CONTROL_OUTPUTS[output]`)
    /// is not finite at `t` although the state is: the run failed there.
    OutputNonFinite {
        t: f64,
        output: usize,
    },
}

impl Status {
    pub fn code(&self) -> i32 {
        match self {
            Status::Success => 0,
            Status::Terminated { .. } => 1,
            _ => -1,
        }
    }

    pub fn message(&self) -> String {
        match self {
            Status::Success => {
                "The solver successfully reached the end of the integration interval.".to_string()
            }
            Status::Terminated { .. } => "A termination event occurred.".to_string(),
            Status::StepSizeTooSmall { t } => format!(
                "Required step size is less than spacing between numbers (at t = {}). The \
                 motion may be singular there (e.g. a mass matrix close to singular); loosen \
                 the tolerances or check the model.",
                g(*t)
            ),
            Status::TooManySteps { t, max_steps } => format!(
                "The solver stopped at t = {} after max_steps = {max_steps} step attempts; \
                 raise max_steps or shorten t_span.",
                g(*t)
            ),
            Status::NonFinite { t } => format!(
                "The state became non-finite (NaN or inf) near t = {}; the motion blew up.",
                g(*t)
            ),
            Status::RestingOnStop { t, joint } => format!(
                "Joint {} came to rest against its stop at t = {}: a stop with restitution \
                 bounces the joint and cannot hold it there; raise the restitution, keep the \
                 motion away from the stop, or end the run before.",
                ["rho", "phi", "psi"].get(*joint).copied().unwrap_or("?"),
                g(*t)
            ),
            Status::OutputNonFinite { t, output } => {
                let (name, cause) = crate::control::CONTROL_OUTPUTS
                    .get(*output)
                    .copied()
                    .unwrap_or(("output", "an input overflowed double precision"));
                format!(
                    "The motors' and controller's output {name} is not finite (NaN or inf) at t = \
                     {}: {cause}.",
                    g(*t)
                )
            }
        }
    }

    pub fn time(&self) -> Option<f64> {
        match self {
            Status::Success | Status::Terminated { .. } => None,
            Status::StepSizeTooSmall { t }
            | Status::TooManySteps { t, .. }
            | Status::NonFinite { t }
            | Status::RestingOnStop { t, .. }
            | Status::OutputNonFinite { t, .. } => Some(*t),
        }
    }
}

/// The method's continuous extension over one accepted step. Its polynomial coefficients are
/// formed on the first evaluation, so steps without output times cost nothing extra.
#[derive(Debug, Clone)]
pub struct DenseStep<const D: usize> {
    pub t_old: f64,
    pub t: f64,
    h: f64,
    y_old: SVector<f64, D>,
    k: [SVector<f64, D>; 7],
    q: std::cell::OnceCell<[SVector<f64, D>; 4]>,
}

impl<const D: usize> DenseStep<D> {
    pub(crate) fn new(
        t_old: f64,
        t: f64,
        y_old: SVector<f64, D>,
        k: &[SVector<f64, D>; 7],
    ) -> Self {
        DenseStep {
            t_old,
            t,
            h: t - t_old,
            y_old,
            k: *k,
            q: std::cell::OnceCell::new(),
        }
    }

    fn coefficients(&self) -> &[SVector<f64, D>; 4] {
        self.q.get_or_init(|| {
            let mut q = [SVector::<f64, D>::zeros(); 4];
            for (j, qj) in q.iter_mut().enumerate() {
                for (i, ki) in self.k.iter().enumerate() {
                    let p = tableau::P[i][j];
                    if p != 0.0 {
                        *qj += ki * p;
                    }
                }
            }
            q
        })
    }

    fn rows(&self) -> [[f64; D]; 4] {
        let q = self.coefficients();
        std::array::from_fn(|j| arr(&q[j]))
    }

    /// The interpolated state at `t` (within the step).
    #[inline]
    pub fn eval(&self, t: f64) -> SVector<f64, D> {
        let x = (t - self.t_old) / self.h;
        SVector::from(rk45_point(&arr(&self.y_old), &self.rows(), self.h, x))
    }

    /// The step's interpolant as the solvers store it.
    pub fn interp(&self) -> Interp<D> {
        Interp::Rk45 {
            t_old: self.t_old,
            h: self.h,
            y_old: arr(&self.y_old),
            q: self.rows(),
        }
    }
}

/// The state as an array.
#[inline(always)]
fn arr<const D: usize>(v: &SVector<f64, D>) -> [f64; D] {
    std::array::from_fn(|i| v[i])
}

/// One accepted step's interpolant in its method's own form (scipy's `RkDenseOutput` and
/// `Dop853DenseOutput`), valid on `[t_old, t_old + h]` and evaluated by extrapolation outside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Interp<const D: usize> {
    /// `y_old + h x (q0 + x (q1 + x (q2 + x q3)))`, x the fraction of the step.
    Rk45 {
        t_old: f64,
        h: f64,
        y_old: [f64; D],
        q: [[f64; D]; 4],
    },
    /// scipy's seven rows `F` (see [`crate::dop853::dense_eval`]).
    Dop853 {
        t_old: f64,
        h: f64,
        y_old: [f64; D],
        f: [[f64; D]; 7],
    },
}

impl<const D: usize> Interp<D> {
    /// Start of the step.
    pub fn t_old(&self) -> f64 {
        match self {
            Interp::Rk45 { t_old, .. } | Interp::Dop853 { t_old, .. } => *t_old,
        }
    }

    /// End of the step.
    pub fn t(&self) -> f64 {
        match self {
            Interp::Rk45 { t_old, h, .. } | Interp::Dop853 { t_old, h, .. } => t_old + h,
        }
    }

    /// The interpolated state at `t` (a step of length zero, a run that took none, holds its
    /// state at every time, as scipy's `ConstantDenseOutput`).
    #[inline]
    pub fn eval(&self, t: f64) -> [f64; D] {
        match self {
            Interp::Rk45 { h, y_old, .. } | Interp::Dop853 { h, y_old, .. } if *h == 0.0 => *y_old,
            Interp::Rk45 { t_old, h, y_old, q } => rk45_point(y_old, q, *h, (t - t_old) / h),
            Interp::Dop853 { t_old, h, y_old, f } => {
                crate::dop853::dense_eval(y_old, f, (t - t_old) / h)
            }
        }
    }

    /// The state at the step's start and the coefficient rows (4 for RK45, 7 for DOP853).
    pub fn rows(&self) -> (&[f64; D], &[[f64; D]]) {
        match self {
            Interp::Rk45 { y_old, q, .. } => (y_old, q),
            Interp::Dop853 { y_old, f, .. } => (y_old, f),
        }
    }
}

/// RK45's dense output at the fraction `x` of a step of length `h` (Horner).
#[inline(always)]
fn rk45_point<const D: usize>(y_old: &[f64; D], q: &[[f64; D]; 4], h: f64, x: f64) -> [f64; D] {
    std::array::from_fn(|c| {
        let inner = q[0][c] + (q[1][c] + (q[2][c] + q[3][c] * x) * x) * x;
        y_old[c] + inner * (h * x)
    })
}

/// scipy's `select_initial_step`; costs one evaluation.
fn select_initial_step<const D: usize, F>(
    fun: &mut F,
    method: Method,
    t0: f64,
    y0: &SVector<f64, D>,
    f0: &SVector<f64, D>,
    t_bound: f64,
    max_step: f64,
    direction: f64,
    rtol: f64,
    atol: &[f64; D],
    nfev: &mut usize,
) -> Result<f64>
where
    F: FnMut(Stage, f64, &SVector<f64, D>) -> Result<SVector<f64, D>>,
{
    let interval = (t_bound - t0).abs();
    if interval == 0.0 {
        return Ok(0.0);
    }
    let (y0, f0) = (arr(y0), arr(f0));
    let trial = initial_trial(&y0, &f0, atol, rtol, interval);
    let h0 = trial.0;
    let y1: [f64; D] = std::array::from_fn(|i| y0[i] + f0[i] * (h0 * direction));
    let f1 = arr(&fun(Stage::Inner, t0 + h0 * direction, &SVector::from(y1))?);
    *nfev += 1;
    Ok(initial_step_of(
        method, &y0, &f0, &f1, atol, rtol, trial, interval, max_step,
    ))
}

/// An adaptive explicit Runge-Kutta solver (RK45 or DOP853) for one set of options, and the
/// integration in progress: [`Solver::start`] begins one (as a fresh scipy `solve_ivp`), and a
/// run split into segments starts the same solver at each, its options checked once and its
/// stage buffers reused (every attempt writes the stages it reads).
pub struct Solver<const D: usize> {
    method: Method,
    pub t: f64,
    pub y: SVector<f64, D>,
    f: SVector<f64, D>,
    t_old: f64,
    y_old: SVector<f64, D>,
    t_bound: f64,
    direction: f64,
    control: StepControl,
    rtol: f64,
    atol: [f64; D],
    max_step: f64,
    /// RK45's stages (FSAL: the last is the derivative at the new state).
    k5: [[f64; D]; tableau::STAGES + 1],
    /// DOP853's stages, the FSAL stage, then the dense output's three.
    k8: [[f64; D]; crate::dop853::tableau::STAGES_EXTENDED],
    pub stats: Stats,
}

/// `opts.atol` as one value per state component.
pub(crate) fn atol_of<const D: usize>(opts: &SolverOptions) -> [f64; D] {
    if opts.atol.len() == 1 {
        [opts.atol[0]; D]
    } else {
        std::array::from_fn(|k| opts.atol[k])
    }
}

impl<const D: usize> Solver<D> {
    /// A solver with the options `opts` (checked here; their `first_step` and `max_steps` are
    /// each integration's, given to [`Solver::start`] and [`solve_from`]).
    pub fn new(opts: &SolverOptions) -> Result<Self> {
        opts.validate(D)?;
        let method = opts.method;
        Ok(Solver {
            method,
            t: 0.0,
            y: SVector::zeros(),
            f: SVector::zeros(),
            t_old: 0.0,
            y_old: SVector::zeros(),
            t_bound: 0.0,
            direction: 1.0,
            control: StepControl::of(method, 0.0),
            rtol: opts.rtol.max(MIN_RTOL),
            atol: atol_of::<D>(opts),
            max_step: opts.max_step,
            k5: [[0.0; D]; tableau::STAGES + 1],
            k8: [[0.0; D]; crate::dop853::tableau::STAGES_EXTENDED],
            stats: Stats::default(),
        })
    }

    /// Begin an integration of `fun` from `(t0, y0)` to `t_bound`, trying `first_step` first
    /// (None: scipy's initial step): the derivative at the start, the first step, fresh counts.
    pub fn start<F>(
        &mut self,
        fun: &mut F,
        t0: f64,
        y0: SVector<f64, D>,
        t_bound: f64,
        first_step: Option<f64>,
    ) -> Result<()>
    where
        F: FnMut(Stage, f64, &SVector<f64, D>) -> Result<SVector<f64, D>>,
    {
        if !t0.is_finite() || !t_bound.is_finite() {
            return Err(CoreError::invalid(
                "t_span",
                format!("({}, {})", exact(t0), exact(t_bound)),
                "both ends must be finite",
            ));
        }
        if let Some((i, v)) = y0.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(CoreError::invalid(
                format!("initial state y0[{i}]"),
                v,
                "must be finite",
            ));
        }
        let direction = if t_bound >= t0 { 1.0 } else { -1.0 };
        let mut stats = Stats::default();
        let f = fun(Stage::Initial, t0, &y0)?;
        stats.nfev += 1;
        let h_abs = match first_step {
            Some(h) => {
                if h > (t_bound - t0).abs() && t_bound != t0 {
                    return Err(CoreError::invalid(
                        "first_step",
                        h,
                        "must not exceed the length of t_span",
                    ));
                }
                h
            }
            None => select_initial_step(
                fun,
                self.method,
                t0,
                &y0,
                &f,
                t_bound,
                self.max_step,
                direction,
                self.rtol,
                &self.atol,
                &mut stats.nfev,
            )?,
        };
        self.t = t0;
        self.y = y0;
        self.f = f;
        self.t_old = t0;
        self.y_old = y0;
        self.t_bound = t_bound;
        self.direction = direction;
        self.control = StepControl::of(self.method, h_abs);
        self.stats = stats;
        Ok(())
    }

    /// True once the end of the interval is reached.
    pub fn finished(&self) -> bool {
        self.direction * (self.t - self.t_bound) >= 0.0
    }

    /// The derivative at the current state (the FSAL stage of the last step).
    pub fn derivative(&self) -> &SVector<f64, D> {
        &self.f
    }

    /// Attempt steps until one is accepted (or the step size underflows).
    pub fn step<F>(&mut self, fun: &mut F) -> Result<std::result::Result<(), Status>>
    where
        F: FnMut(Stage, f64, &SVector<f64, D>) -> Result<SVector<f64, D>>,
    {
        let t = self.t;
        let y = arr(&self.y);
        self.control.begin(t, self.direction, self.max_step);
        loop {
            if let Some(status) = self.control.stalled(t) {
                return Ok(Err(status));
            }
            let (t_new, h) = self.control.trial(t, self.direction, self.t_bound);
            let last = t_new == self.t_bound;
            let mut rhs = |stage: Stage, ts: f64, ys: &[f64; D]| {
                fun(stage, ts, &SVector::from(*ys)).map(|v| arr(&v))
            };
            let (y_new, error_norm, f_new) = match self.method {
                Method::Rk45 => {
                    use tableau::{C, STAGES};
                    self.k5[0] = arr(&self.f);
                    let (y_new, e) = attempt(t, &y, h, &mut self.k5, &self.atol, self.rtol, {
                        |s, ts, ys: &[f64; D]| rhs(Stage::of(s, STAGES, &C, last), ts, ys)
                    })?;
                    (y_new, e, self.k5[STAGES])
                }
                Method::Dop853 => {
                    use crate::dop853::tableau::{C, STAGES};
                    self.k8[0] = arr(&self.f);
                    let (y_new, e) =
                        crate::dop853::attempt(t, &y, h, &mut self.k8, &self.atol, self.rtol, {
                            |s, ts, ys: &[f64; D]| rhs(Stage::of(s, STAGES, &C, last), ts, ys)
                        })?;
                    (y_new, e, self.k8[STAGES])
                }
            };
            self.stats.nfev += self.method.stages();
            if self.control.judge(error_norm) {
                self.stats.n_accepted += 1;
                self.t_old = t;
                self.y_old = self.y;
                self.t = t_new;
                self.y = SVector::from(y_new);
                self.f = SVector::from(f_new);
                return Ok(Ok(()));
            }
            self.stats.n_rejected += 1;
        }
    }

    /// The interpolant of the last accepted step (DOP853 evaluates its three extra stages,
    /// counted in `nfev` as scipy does).
    pub fn interp<F>(&mut self, fun: &mut F) -> Result<Interp<D>>
    where
        F: FnMut(Stage, f64, &SVector<f64, D>) -> Result<SVector<f64, D>>,
    {
        let h = self.t - self.t_old;
        match self.method {
            Method::Rk45 => {
                let k: [SVector<f64, D>; 7] = std::array::from_fn(|s| SVector::from(self.k5[s]));
                Ok(DenseStep::new(self.t_old, self.t, self.y_old, &k).interp())
            }
            Method::Dop853 => {
                let f = crate::dop853::dense_rows(
                    self.t_old,
                    &arr(&self.y_old),
                    &arr(&self.y),
                    h,
                    &mut self.k8,
                    |ts, ys: &[f64; D]| fun(Stage::Inner, ts, &SVector::from(*ys)).map(|v| arr(&v)),
                )?;
                self.stats.nfev += 3;
                Ok(Interp::Dop853 {
                    t_old: self.t_old,
                    h,
                    y_old: arr(&self.y_old),
                    f,
                })
            }
        }
    }
}

/// How a whole integration ended.
#[derive(Debug, Clone, PartialEq)]
pub struct SolveReport {
    pub status: Status,
    pub stats: Stats,
    /// Time and value of the last accepted state (or of the stop an observer asked for).
    pub t_final: f64,
    pub y_final: Vec<f64>,
}

/// Sees every accepted step of [`solve_observed`] (events, dense output) and may stop the run
/// inside a step.
pub trait Observer<const D: usize> {
    /// At the initial state, before the first step.
    fn start(&mut self, t0: f64, y0: &[f64; D]) -> Result<()>;
    /// After each accepted step, ending at `(t, y)`; `interp` gives the step's interpolant
    /// (built on the first call). Returns a time within the step to stop the run at, or None.
    fn step(
        &mut self,
        t: f64,
        y: &[f64; D],
        interp: &mut dyn FnMut() -> Result<Interp<D>>,
    ) -> Result<Option<f64>>;
}

/// Integrate `y' = fun(t, y)` from `t0` to `t_bound`, calling `sink(t, y, y')` at every output
/// time (`y'` is the solver's own FSAL derivative where it has one, at step ends, else `None`):
/// the points of `t_eval` (by dense output; they must lie in the span and be sorted in the
/// direction of integration), or else `t0` and every accepted step. A `cancel` flag set from
/// another thread stops the run with [`CoreError::Cancelled`].
pub fn solve<const D: usize, F, S>(
    fun: F,
    t0: f64,
    y0: SVector<f64, D>,
    t_bound: f64,
    opts: &SolverOptions,
    t_eval: Option<&[f64]>,
    cancel: Option<&dyn Cancel>,
    sink: S,
) -> Result<SolveReport>
where
    F: FnMut(f64, &SVector<f64, D>) -> Result<SVector<f64, D>>,
    S: FnMut(f64, &SVector<f64, D>, Option<&SVector<f64, D>>) -> Result<()>,
{
    let mut fun = fun;
    solve_observed(
        |_, t, y: &SVector<f64, D>| fun(t, y),
        t0,
        y0,
        t_bound,
        opts,
        t_eval,
        cancel,
        sink,
        None,
    )
}

/// The interpolant of the solver's last step, built once per step.
fn cached<const D: usize, F>(
    solver: &mut Solver<D>,
    fun: &mut F,
    cache: &mut Option<Interp<D>>,
) -> Result<Interp<D>>
where
    F: FnMut(Stage, f64, &SVector<f64, D>) -> Result<SVector<f64, D>>,
{
    if let Some(i) = cache {
        return Ok(*i);
    }
    let i = solver.interp(fun)?;
    *cache = Some(i);
    Ok(i)
}

/// [`solve`] with an [`Observer`] of every accepted step; a stop it asks for ends the run there
/// with [`Status::Terminated`] (outputs up to and including the stop). `fun(stage, t, y)` is
/// told which evaluation it is ([`Stage`]).
pub fn solve_observed<const D: usize, F, S>(
    fun: F,
    t0: f64,
    y0: SVector<f64, D>,
    t_bound: f64,
    opts: &SolverOptions,
    t_eval: Option<&[f64]>,
    cancel: Option<&dyn Cancel>,
    sink: S,
    observer: Option<&mut dyn Observer<D>>,
) -> Result<SolveReport>
where
    F: FnMut(Stage, f64, &SVector<f64, D>) -> Result<SVector<f64, D>>,
    S: FnMut(f64, &SVector<f64, D>, Option<&SVector<f64, D>>) -> Result<()>,
{
    if let Some(te) = t_eval {
        validate_t_eval(te, t0, t_bound)?;
    }
    let mut solver = Solver::new(opts)?;
    let budget = Budget {
        first_step: opts.first_step,
        max_steps: opts.max_steps,
        limit: opts.max_steps,
    };
    solve_from(
        &mut solver,
        fun,
        t0,
        y0,
        t_bound,
        budget,
        t_eval,
        cancel,
        sink,
        observer,
    )
}

/// What one integration of [`solve_from`] may take: its first step (None: scipy's choice),
/// the step attempts it may make, and the limit a [`Status::TooManySteps`] names (a run's
/// `max_steps`, when the integration is a segment of a run that has spent some of them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budget {
    pub first_step: Option<f64>,
    pub max_steps: usize,
    pub limit: usize,
}

/// [`solve_observed`] on a [`Solver`] made once (a run split into segments integrates each
/// with the same solver, as a fresh `solve_ivp`: the same steps and bits); `t_eval` as the
/// caller checked it ([`validate_t_eval`]).
#[allow(clippy::too_many_arguments)]
pub fn solve_from<const D: usize, F, S>(
    solver: &mut Solver<D>,
    mut fun: F,
    t0: f64,
    y0: SVector<f64, D>,
    t_bound: f64,
    budget: Budget,
    t_eval: Option<&[f64]>,
    cancel: Option<&dyn Cancel>,
    mut sink: S,
    mut observer: Option<&mut dyn Observer<D>>,
) -> Result<SolveReport>
where
    F: FnMut(Stage, f64, &SVector<f64, D>) -> Result<SVector<f64, D>>,
    S: FnMut(f64, &SVector<f64, D>, Option<&SVector<f64, D>>) -> Result<()>,
{
    solver.start(&mut fun, t0, y0, t_bound, budget.first_step)?;
    let direction = solver.direction;
    let mut next_eval = 0usize;
    if let Some(o) = observer.as_deref_mut() {
        o.start(t0, &arr(&y0))?;
    }
    match t_eval {
        None => sink(t0, &y0, Some(&solver.f))?,
        Some(te) => {
            // Points at t0 itself (also when t0 == t_bound).
            while next_eval < te.len() && te[next_eval] == t0 {
                sink(t0, &y0, Some(&solver.f))?;
                next_eval += 1;
            }
        }
    }
    let mut attempts = 0usize;
    while !solver.finished() {
        if attempts >= budget.max_steps {
            return Ok(SolveReport {
                status: Status::TooManySteps {
                    t: solver.t,
                    max_steps: budget.limit,
                },
                stats: solver.stats,
                t_final: solver.t,
                y_final: solver.y.as_slice().to_vec(),
            });
        }
        if let Some(flag) = cancel {
            if attempts % CANCEL_CHECK_EVERY == 0 && flag.cancelled() {
                return Err(CoreError::Cancelled);
            }
        }
        let before = solver.stats.n_accepted + solver.stats.n_rejected;
        let outcome = solver.step(&mut fun)?;
        attempts += solver.stats.n_accepted + solver.stats.n_rejected - before;
        if let Err(status) = outcome {
            return Ok(SolveReport {
                status,
                stats: solver.stats,
                t_final: solver.t,
                y_final: solver.y.as_slice().to_vec(),
            });
        }
        let (t_new, y_new, f_new) = (solver.t, solver.y, solver.f);
        let mut cache: Option<Interp<D>> = None;
        let stop = match observer.as_deref_mut() {
            Some(o) => o.step(t_new, &arr(&y_new), &mut || {
                cached(solver, &mut fun, &mut cache)
            })?,
            None => None,
        };
        let t_end = stop.unwrap_or(t_new);
        // The state at a stop inside the step, from the interpolant.
        let y_end = if t_end == t_new {
            y_new
        } else {
            SVector::from(cached(solver, &mut fun, &mut cache)?.eval(t_end))
        };
        match t_eval {
            None if t_end == t_new => sink(t_new, &y_new, Some(&f_new))?,
            None => sink(t_end, &y_end, None)?,
            Some(te) => {
                while next_eval < te.len() && direction * (te[next_eval] - t_end) <= 0.0 {
                    let ti = te[next_eval];
                    if ti == t_new {
                        sink(ti, &y_new, Some(&f_new))?;
                    } else {
                        let yi = cached(solver, &mut fun, &mut cache)?.eval(ti);
                        sink(ti, &SVector::from(yi), None)?;
                    }
                    next_eval += 1;
                }
            }
        }
        if stop.is_some() {
            return Ok(SolveReport {
                status: Status::Terminated { t: t_end },
                stats: solver.stats,
                t_final: t_end,
                y_final: y_end.as_slice().to_vec(),
            });
        }
    }
    Ok(SolveReport {
        status: Status::Success,
        stats: solver.stats,
        t_final: solver.t,
        y_final: solver.y.as_slice().to_vec(),
    })
}

/// `t_eval` must be finite, within `t_span` and sorted in the direction of integration.
pub fn validate_t_eval(te: &[f64], t0: f64, t_bound: f64) -> Result<()> {
    let (lo, hi) = if t0 <= t_bound {
        (t0, t_bound)
    } else {
        (t_bound, t0)
    };
    let dir = if t_bound >= t0 { 1.0 } else { -1.0 };
    for (i, &v) in te.iter().enumerate() {
        if !v.is_finite() || v < lo || v > hi {
            return Err(CoreError::invalid(
                format!("t_eval[{i}]"),
                v,
                format!("must lie within t_span [{}, {}]", exact(lo), exact(hi)),
            ));
        }
        if i > 0 && dir * (v - te[i - 1]) < 0.0 {
            return Err(CoreError::invalid(
                format!("t_eval[{i}]"),
                v,
                if dir > 0.0 {
                    "t_eval must be sorted in increasing order"
                } else {
                    "t_eval must be sorted in decreasing order for a backward t_span"
                },
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn tableau_invariants() {
        use tableau::*;
        for s in 0..STAGES {
            let row: f64 = A[s].iter().sum();
            assert!((row - C[s]).abs() < 1e-14, "row {s}");
        }
        assert!((B.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        assert!(E.iter().sum::<f64>().abs() < 1e-14);
        // Fifth-order conditions (a few): sum b c = 1/2, sum b c^2 = 1/3, sum b c^4 = 1/5.
        let bc = |p: i32| -> f64 { (0..6).map(|i| B[i] * C[i].powi(p)).sum() };
        assert!((bc(1) - 0.5).abs() < 1e-14);
        assert!((bc(2) - 1.0 / 3.0).abs() < 1e-14);
        assert!((bc(4) - 0.2).abs() < 1e-14);
        // Dense output reproduces the step end: sum_j P[i][j] = B[i] (B[6] = 0 for FSAL).
        for i in 0..7 {
            let s: f64 = P[i].iter().sum();
            let b = if i < 6 { B[i] } else { 0.0 };
            assert!((s - b).abs() < 1e-12, "P row {i}: {s} vs {b}");
        }
    }

    fn oscillator(_t: f64, y: &Vector2<f64>) -> Result<Vector2<f64>> {
        Ok(Vector2::new(y[1], -y[0]))
    }

    #[test]
    fn harmonic_oscillator_converges_at_fifth_order() {
        let mut errs = vec![];
        for &rtol in &[1e-4, 1e-6, 1e-8] {
            let opts = SolverOptions {
                rtol,
                atol: vec![rtol * 1e-3],
                ..Default::default()
            };
            let mut last = Vector2::zeros();
            let rep = solve(
                oscillator,
                0.0,
                Vector2::new(1.0, 0.0),
                10.0,
                &opts,
                None,
                None,
                |_, y, _| {
                    last = *y;
                    Ok(())
                },
            )
            .unwrap();
            assert_eq!(rep.status, Status::Success);
            assert_eq!(
                rep.stats.nfev,
                2 + 6 * (rep.stats.n_accepted + rep.stats.n_rejected)
            );
            let err = ((last[0] - 10f64.cos()).powi(2) + (last[1] + 10f64.sin()).powi(2)).sqrt();
            errs.push((rtol, err, rep.stats.n_accepted));
            assert!(err < 100.0 * rtol, "rtol {rtol}: err {err}");
        }
        // Steps grow like rtol^(-1/5): a factor 100 in rtol is about 2.5x the steps.
        let ratio = errs[2].2 as f64 / errs[1].2 as f64;
        assert!(ratio > 2.0 && ratio < 3.2, "{errs:?}");
    }

    #[test]
    fn dense_output_matches_solution_and_backward_works() {
        let te: Vec<f64> = (0..=50).map(|i| -0.1 * i as f64).collect();
        let opts = SolverOptions {
            rtol: 1e-9,
            atol: vec![1e-12],
            ..Default::default()
        };
        let mut got = vec![];
        solve(
            oscillator,
            0.0,
            Vector2::new(1.0, 0.0),
            -5.0,
            &opts,
            Some(&te),
            None,
            |t, y, _| {
                got.push((t, *y));
                Ok(())
            },
        )
        .unwrap();
        assert_eq!(got.len(), te.len());
        for (t, y) in got {
            assert!((y[0] - t.cos()).abs() < 1e-7, "t {t}");
        }
    }

    #[test]
    fn dop853_converges_at_eighth_order_with_dense_output_to_match() {
        let mut errs = vec![];
        let te: Vec<f64> = (0..=100).map(|i| 0.1 * i as f64).collect();
        for &rtol in &[1e-6, 1e-8, 1e-10] {
            let opts = SolverOptions {
                rtol,
                atol: vec![rtol * 1e-3],
                method: Method::Dop853,
                ..Default::default()
            };
            let mut last = Vector2::zeros();
            let rep = solve(
                oscillator,
                0.0,
                Vector2::new(1.0, 0.0),
                10.0,
                &opts,
                None,
                None,
                |_, y, _| {
                    last = *y;
                    Ok(())
                },
            )
            .unwrap();
            let attempts = rep.stats.n_accepted + rep.stats.n_rejected;
            assert_eq!(rep.stats.nfev, 2 + 12 * attempts);
            let err = ((last[0] - 10f64.cos()).powi(2) + (last[1] + 10f64.sin()).powi(2)).sqrt();
            assert!(err < 100.0 * rtol, "rtol {rtol}: err {err}");
            errs.push(rep.stats.n_accepted);
            // The dense output is as accurate as the steps (3 more evaluations per step).
            let mut worst: f64 = 0.0;
            let dense = solve(
                oscillator,
                0.0,
                Vector2::new(1.0, 0.0),
                10.0,
                &opts,
                Some(&te),
                None,
                |t, y, _| {
                    worst = worst.max((y[0] - t.cos()).abs());
                    Ok(())
                },
            )
            .unwrap();
            assert!(worst < 100.0 * rtol, "rtol {rtol}: dense err {worst}");
            // The same steps; 3 more evaluations for each step holding an output time.
            assert_eq!(dense.stats.n_accepted, rep.stats.n_accepted);
            let extra = dense.stats.nfev - rep.stats.nfev;
            assert!(extra % 3 == 0 && extra > 0 && extra <= 3 * rep.stats.n_accepted);
        }
        // Steps grow like rtol^(-1/8): a factor 100 in rtol is about 1.8x the steps.
        let ratio = errs[2] as f64 / errs[1] as f64;
        assert!(ratio > 1.4 && ratio < 2.3, "{errs:?}");
    }

    #[test]
    fn method_names_are_scipys() {
        assert_eq!(Method::from_name("DOP853").unwrap(), Method::Dop853);
        assert_eq!(Method::from_name("RK45").unwrap().name(), "RK45");
        assert!(matches!(
            Method::from_name("LSODA"),
            Err(CoreError::InvalidParameter { .. })
        ));
    }

    #[test]
    fn t_eval_outside_span_is_rejected() {
        let opts = SolverOptions::default();
        let r = solve(
            oscillator,
            0.0,
            Vector2::new(1.0, 0.0),
            1.0,
            &opts,
            Some(&[0.5, 2.0]),
            None,
            |_, _, _| Ok(()),
        );
        assert!(matches!(r, Err(CoreError::InvalidParameter { .. })));
    }

    #[test]
    fn blow_up_reports_failure() {
        // y' = y^2 blows up at t = 1.
        let f = |_t: f64, y: &nalgebra::Vector1<f64>| Ok(nalgebra::Vector1::new(y[0] * y[0]));
        let opts = SolverOptions::default();
        let rep = solve(
            f,
            0.0,
            nalgebra::Vector1::new(1.0),
            2.0,
            &opts,
            None,
            None,
            |_, _, _| Ok(()),
        )
        .unwrap();
        assert_eq!(rep.status.code(), -1);
        assert!((rep.t_final - 1.0).abs() < 1e-3, "{rep:?}");
    }
}
