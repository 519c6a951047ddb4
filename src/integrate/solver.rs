//! The adaptive solver and its drivers: one integration from a state over a span, its
//! segments and step budget, observers that see each accepted step with its interpolant.

use super::dense::{arr, Interp};
use super::method::{Method, Stage};
use super::options::{validate_t_eval, Cancel, SolverOptions, Stats, Status, CANCEL_CHECK_EVERY};
use super::pair::{Dop853, Pair, Rk45, Rows, STAGE_ROWS};
use super::step::{select_initial_step, StepControl, MIN_RTOL};
use crate::error::{exact, CoreError, Result};
use nalgebra::SVector;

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
    /// The last attempt's stages (FSAL: the derivative at the new state at [`Pair::FSAL`]),
    /// then DOP853's dense output's three.
    k: Rows<f64, D>,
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
            k: [[0.0; D]; STAGE_ROWS],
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
                Method::Rk45 => self.attempt::<Rk45>(t, &y, h, last, &mut rhs)?,
                Method::Dop853 => self.attempt::<Dop853>(t, &y, h, last, &mut rhs)?,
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
        match self.method {
            Method::Rk45 => self.interp_with::<Rk45, F>(fun),
            Method::Dop853 => self.interp_with::<Dop853, F>(fun),
        }
    }

    /// One attempt of the pair `P` from `(t, y)` with step `h` (`last`: it ends the span).
    #[inline(always)]
    fn attempt<P: Pair>(
        &mut self,
        t: f64,
        y: &[f64; D],
        h: f64,
        last: bool,
        rhs: &mut impl FnMut(Stage, f64, &[f64; D]) -> Result<[f64; D]>,
    ) -> Result<([f64; D], f64, [f64; D])> {
        self.k[0] = arr(&self.f);
        let (y_new, e) = P::attempt(
            t,
            y,
            h,
            &mut self.k,
            &self.atol,
            self.rtol,
            |s, ts, ys, k| {
                *k = rhs(Stage::of(s, P::FSAL, P::C, last), ts, ys)?;
                Ok(())
            },
        )?;
        Ok((y_new, e, self.k[P::FSAL]))
    }

    /// [`Solver::interp`] by the pair `P`.
    fn interp_with<P: Pair, F>(&mut self, fun: &mut F) -> Result<Interp<D>>
    where
        F: FnMut(Stage, f64, &SVector<f64, D>) -> Result<SVector<f64, D>>,
    {
        let h = self.t - self.t_old;
        let (y_old, y) = (arr(&self.y_old), arr(&self.y));
        if P::EXTRA > 0 {
            P::extra_stages(
                self.t_old,
                &y_old,
                h,
                &mut self.k,
                |_, ts, ys: &[f64; D], k: &mut [f64; D]| {
                    *k = arr(&fun(Stage::Inner, ts, &SVector::from(*ys))?);
                    Ok(())
                },
            )?;
            self.stats.nfev += P::EXTRA;
        }
        let k = &self.k;
        Ok(P::interp(self.t_old, self.t, h, &y_old, &y, |s| k[s]))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrate::tableau;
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
