//! Events with scipy's semantics: the built-in event functions, Brent's method on the
//! interpolant, and the tracker that watches each accepted step for zeros and joint-stop impacts.

use super::dense::DenseSolution;
use super::stops::JointStop;
use crate::error::{g, CoreError, Result};
use crate::integrate::{Interp, Observer};
use crate::model::Model;
use nalgebra::SVector;

/// An event function `g(t, y)` of the state `y = [q, qd]`; its events are where it crosses 0.
pub type EventFn<'a> = Box<dyn FnMut(f64, &[f64]) -> Result<f64> + Send + 'a>;

/// One event, with the semantics of scipy's `solve_ivp(events=...)`.
pub struct Event<'a> {
    pub g: EventFn<'a>,
    /// Stop the run at this many occurrences (scipy's `terminal`: True is 1); None: never.
    pub terminal: Option<usize>,
    /// Only zeros crossed in this direction count: > 0 rising, < 0 falling, 0 either.
    pub direction: f64,
}

/// A built-in event with its count and direction, as a batch's samples share it: each
/// sample's run makes its own [`Event`] from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EventDef {
    pub kind: EventKind,
    pub terminal: Option<usize>,
    pub direction: f64,
}

impl EventDef {
    /// The event on `model` (`stops` are the run's joint stops).
    pub fn event<'a>(&self, model: &'a Model, stops: &[JointStop]) -> Result<Event<'a>> {
        Ok(Event {
            g: self.kind.function(model, stops)?,
            terminal: self.terminal,
            direction: self.direction,
        })
    }
}

/// Event functions evaluated in Rust (no call into Python per step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EventKind {
    /// `q[index] - value`: a coordinate crossing a value.
    Coordinate { index: usize, value: f64 },
    /// `qd[index] - value`: a rate crossing a value.
    Rate { index: usize, value: f64 },
    /// `|sin phi| - value`: the lock index crossing a value (falling: approaching the lock).
    LockIndex { value: f64 },
    /// `(angle between the camera's pointing direction and its direction at the start) -
    /// angle`: rising when the camera deviates more than `angle` (rad) from where it pointed.
    CameraDeviation { angle: f64 },
    /// `(q_j - lower) (upper - q_j)` of joint stop `stop`: falls through 0 when the joint
    /// reaches either limit.
    JointStop { stop: usize },
}

impl EventKind {
    /// The built-in event of a name (`gimbal_rs.events`' kinds), with its index and value.
    pub fn named(kind: &str, index: usize, value: f64) -> Option<EventKind> {
        Some(match kind {
            "coordinate" => EventKind::Coordinate { index, value },
            "rate" => EventKind::Rate { index, value },
            "lock_index" => EventKind::LockIndex { value },
            "camera_deviation" => EventKind::CameraDeviation { angle: value },
            "joint_stop" => EventKind::JointStop { stop: index },
            _ => return None,
        })
    }

    /// The event function on `model` (`stops` are the run's joint stops).
    pub fn function<'a>(self, model: &'a Model, stops: &[JointStop]) -> Result<EventFn<'a>> {
        let k = model.ncoords();
        let finite = |name: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(CoreError::invalid(name, v, "must be finite"))
            }
        };
        let index = |i: usize| {
            if i < k {
                Ok(())
            } else {
                Err(CoreError::invalid(
                    "event coordinate",
                    i,
                    format!(
                        "this base has {k} coordinates ({}): give an index below {k}",
                        model.coordinate_names().join(", ")
                    ),
                ))
            }
        };
        Ok(match self {
            EventKind::Coordinate { index: i, value } => {
                index(i)?;
                finite("event value", value)?;
                Box::new(move |_, y| Ok(y[i] - value))
            }
            EventKind::Rate { index: i, value } => {
                index(i)?;
                finite("event value", value)?;
                Box::new(move |_, y| Ok(y[k + i] - value))
            }
            EventKind::LockIndex { value } => {
                finite("lock index value", value)?;
                Box::new(move |_, y| Ok(y[1].sin().abs() - value))
            }
            EventKind::CameraDeviation { angle } => {
                if !(angle > 0.0 && angle <= std::f64::consts::PI) {
                    return Err(CoreError::invalid(
                        "camera deviation angle",
                        angle,
                        "must be in (0, pi] rad",
                    ));
                }
                let mut d0: Option<[f64; 3]> = None;
                Box::new(move |t, y| {
                    let d = pointing(model, t, y);
                    let d0 = *d0.get_or_insert(d);
                    let cross = [
                        d[1] * d0[2] - d[2] * d0[1],
                        d[2] * d0[0] - d[0] * d0[2],
                        d[0] * d0[1] - d[1] * d0[0],
                    ];
                    let sin =
                        (cross[0] * cross[0] + cross[1] * cross[1] + cross[2] * cross[2]).sqrt();
                    let cos = d[0] * d0[0] + d[1] * d0[1] + d[2] * d0[2];
                    Ok(sin.atan2(cos) - angle)
                })
            }
            EventKind::JointStop { stop } => {
                let s = *stops.get(stop).ok_or_else(|| {
                    CoreError::invalid(
                        "joint stop event",
                        stop,
                        format!("this run has {} joint stops", stops.len()),
                    )
                })?;
                Box::new(move |_, y| Ok((y[s.joint] - s.lower) * (s.upper - y[s.joint])))
            }
        })
    }
}

/// The camera's pointing direction x_C at the state `y`.
pub(super) fn pointing(model: &Model, t: f64, y: &[f64]) -> [f64; 3] {
    let k = model.ncoords();
    let r = match k {
        3 => {
            model
                .kinematics::<3>(
                    t,
                    &SVector::from_column_slice(&y[..3]),
                    &SVector::from_column_slice(&y[3..6]),
                )
                .r[3]
        }
        _ => {
            model
                .kinematics::<4>(
                    t,
                    &SVector::from_column_slice(&y[..4]),
                    &SVector::from_column_slice(&y[4..8]),
                )
                .r[3]
        }
    };
    [r[(0, 0)], r[(1, 0)], r[(2, 0)]]
}

/// scipy's `brentq` (Brent 1973, as in scipy's `brentq.c`): a root of `f` in `[a, b]`, where
/// `f(a)` and `f(b)` differ in sign or one is zero.
pub fn brentq(
    mut f: impl FnMut(f64) -> Result<f64>,
    a: f64,
    b: f64,
    xtol: f64,
    rtol: f64,
    maxiter: usize,
) -> Result<f64> {
    let (mut xpre, mut xcur) = (a, b);
    let (mut xblk, mut fblk, mut spre, mut scur) = (0.0, 0.0, 0.0, 0.0);
    let mut fpre = f(xpre)?;
    let mut fcur = f(xcur)?;
    if fpre == 0.0 {
        return Ok(xpre);
    }
    if fcur == 0.0 {
        return Ok(xcur);
    }
    for _ in 0..maxiter {
        if fpre != 0.0 && fcur != 0.0 && (fpre.is_sign_negative() != fcur.is_sign_negative()) {
            xblk = xpre;
            fblk = fpre;
            spre = xcur - xpre;
            scur = spre;
        }
        if fblk.abs() < fcur.abs() {
            xpre = xcur;
            xcur = xblk;
            xblk = xpre;
            fpre = fcur;
            fcur = fblk;
            fblk = fpre;
        }
        let delta = (xtol + rtol * xcur.abs()) / 2.0;
        let sbis = (xblk - xcur) / 2.0;
        if fcur == 0.0 || sbis.abs() < delta {
            return Ok(xcur);
        }
        if spre.abs() > delta && fcur.abs() < fpre.abs() {
            let stry = if xpre == xblk {
                // interpolate
                -fcur * (xcur - xpre) / (fcur - fpre)
            } else {
                // extrapolate
                let dpre = (fpre - fcur) / (xpre - xcur);
                let dblk = (fblk - fcur) / (xblk - xcur);
                -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            };
            if 2.0 * stry.abs() < spre.abs().min(3.0 * sbis.abs() - delta) {
                spre = scur;
                scur = stry;
            } else {
                spre = sbis;
                scur = sbis;
            }
        } else {
            spre = sbis;
            scur = sbis;
        }
        xpre = xcur;
        fpre = fcur;
        if scur.abs() > delta {
            xcur += scur;
        } else {
            xcur += if sbis > 0.0 { delta } else { -delta };
        }
        fcur = f(xcur)?;
    }
    Ok(xcur)
}

/// scipy's `find_active_events`: the indices whose sign change between `g` and `g_new` counts
/// for their direction.
pub(super) fn active(g: &[f64], g_new: &[f64], direction: impl Fn(usize) -> f64) -> Vec<usize> {
    (0..g.len())
        .filter(|&i| {
            let up = g[i] <= 0.0 && g_new[i] >= 0.0;
            let down = g[i] >= 0.0 && g_new[i] <= 0.0;
            let d = direction(i);
            (up && d > 0.0) || (down && d < 0.0) || ((up || down) && d == 0.0)
        })
        .collect()
}

/// scipy's tolerance for event roots (`solve_event_equation`).
pub(super) const ROOT_TOL: f64 = 4.0 * f64::EPSILON;

/// Why an observed segment stopped.
#[derive(Debug, Clone, Copy)]
pub(super) enum Hit {
    Terminal,
    Impact { stop: usize, limit: f64 },
}

/// The [`Observer`] of a run: events, joint stops, dense output.
pub(super) struct Tracker<'m> {
    /// The state's components that events read and give out: [q, q'] (a continuous
    /// controller's states follow them in the solver's state).
    width: usize,
    events: Vec<Event<'m>>,
    g: Vec<f64>,
    count: Vec<usize>,
    pub(super) t_events: Vec<Vec<f64>>,
    pub(super) y_events: Vec<Vec<f64>>,
    pub(super) stops: Vec<JointStop>,
    gs: Vec<f64>,
    /// The functions at the end of the step (kept to reuse their room).
    g_new: Vec<f64>,
    gs_new: Vec<f64>,
    pub(super) dense: Option<DenseSolution>,
    pub(super) hit: Option<Hit>,
}

impl<'m> Tracker<'m> {
    pub(super) fn new(
        width: usize,
        events: Vec<Event<'m>>,
        stops: Vec<JointStop>,
        dense: Option<DenseSolution>,
    ) -> Self {
        let n = events.len();
        Tracker {
            width,
            events,
            g: vec![0.0; n],
            count: vec![0; n],
            t_events: vec![vec![]; n],
            y_events: vec![vec![]; n],
            stops,
            gs: vec![],
            g_new: vec![],
            gs_new: vec![],
            dense,
            hit: None,
        }
    }

    pub(super) fn idle(&self) -> bool {
        self.events.is_empty() && self.stops.is_empty() && self.dense.is_none()
    }

    /// The event functions at `(t, y)` into `out`.
    fn eval_g(&mut self, t: f64, y: &[f64], out: &mut Vec<f64>) -> Result<()> {
        out.clear();
        let y = &y[..self.width];
        for (i, e) in self.events.iter_mut().enumerate() {
            let v = (e.g)(t, y)?;
            if !v.is_finite() {
                return Err(CoreError::invalid(
                    format!("event {i}"),
                    v,
                    format!("its function returned a non-finite value at t = {}", g(t)),
                ));
            }
            out.push(v);
        }
        Ok(())
    }

    /// The stops' functions into `out`: `q - lower` and `upper - q` per stop, both falling at
    /// a contact.
    fn eval_stops(&self, y: &[f64], out: &mut Vec<f64>) {
        out.clear();
        out.extend(
            self.stops
                .iter()
                .flat_map(|s| [y[s.joint] - s.lower, s.upper - y[s.joint]]),
        );
    }

    fn stop_fn(&self, i: usize, y: &[f64]) -> f64 {
        let s = &self.stops[i / 2];
        if i % 2 == 0 {
            y[s.joint] - s.lower
        } else {
            s.upper - y[s.joint]
        }
    }
}

impl<const D: usize> Observer<D> for Tracker<'_> {
    fn start(&mut self, t0: f64, y0: &[f64; D]) -> Result<()> {
        let mut g = std::mem::take(&mut self.g);
        self.eval_g(t0, y0, &mut g)?;
        self.g = g;
        let mut gs = std::mem::take(&mut self.gs);
        self.eval_stops(y0, &mut gs);
        self.gs = gs;
        Ok(())
    }

    fn step(
        &mut self,
        t: f64,
        y: &[f64; D],
        interp: &mut dyn FnMut() -> Result<Interp<D>>,
    ) -> Result<Option<f64>> {
        let (mut g_new, mut gs_new) = (
            std::mem::take(&mut self.g_new),
            std::mem::take(&mut self.gs_new),
        );
        self.eval_g(t, y, &mut g_new)?;
        self.eval_stops(y, &mut gs_new);
        // (No crossing allocates nothing here.)
        let user = active(&self.g, &g_new, |i| self.events[i].direction);
        let contacts = active(&self.gs, &gs_new, |_| -1.0);
        // The step's end is the next step's start.
        self.g_new = std::mem::replace(&mut self.g, g_new);
        self.gs_new = std::mem::replace(&mut self.gs, gs_new);
        if user.is_empty() && contacts.is_empty() {
            if let Some(d) = self.dense.as_mut() {
                d.push(&interp()?, t)?;
            }
            return Ok(None);
        }
        let it = interp()?;
        let t_old = it.t_old();
        let forward = t > t_old;
        let earlier = |a: f64, b: f64| if forward { a < b } else { a > b };
        // The first contact with a stop ends the step there.
        let mut impact: Option<(f64, usize)> = None;
        for &i in &contacts {
            let r = brentq(
                |tt| Ok(self.stop_fn(i, &it.eval(tt))),
                t_old,
                t,
                ROOT_TOL,
                ROOT_TOL,
                100,
            )?;
            if impact.is_none_or(|(ri, _)| earlier(r, ri)) {
                impact = Some((r, i));
            }
        }
        // Events up to it (one located within the root tolerance of the contact counts).
        let mut found: Vec<(usize, f64)> = vec![];
        for &e in &user {
            let g = &mut self.events[e].g;
            let w = self.width;
            let r = brentq(
                |tt| g(tt, &it.eval(tt)[..w]),
                t_old,
                t,
                ROOT_TOL,
                ROOT_TOL,
                100,
            )?;
            let after = impact.is_some_and(|(ri, _)| {
                earlier(
                    ri + (if forward { 1.0 } else { -1.0 }) * 8.0 * ROOT_TOL * ri.abs().max(1.0),
                    r,
                )
            });
            if !after {
                found.push((e, r));
            }
        }
        for &(e, _) in &found {
            self.count[e] += 1;
        }
        // scipy's handle_events: when some event reaches its count, the run ends at the first
        // such one in time, and only the events up to it are recorded.
        let reached =
            |e: usize, c: &[usize], ev: &[Event]| ev[e].terminal.is_some_and(|m| c[e] >= m);
        let mut terminal_at: Option<f64> = None;
        if found
            .iter()
            .any(|&(e, _)| reached(e, &self.count, &self.events))
        {
            found.sort_by(|a, b| {
                if forward {
                    a.1.total_cmp(&b.1)
                } else {
                    b.1.total_cmp(&a.1)
                }
            });
            let k = found
                .iter()
                .position(|&(e, _)| reached(e, &self.count, &self.events))
                .expect("a terminal event");
            found.truncate(k + 1);
            terminal_at = Some(found[k].1);
        }
        for &(e, r) in &found {
            self.t_events[e].push(r);
            self.y_events[e].extend_from_slice(&it.eval(r)[..self.width]);
        }
        let stop = match (terminal_at, impact) {
            (Some(tt), _) => {
                self.hit = Some(Hit::Terminal);
                Some(tt)
            }
            (None, Some((tc, i))) => {
                let s = &self.stops[i / 2];
                let limit = if i % 2 == 0 { s.lower } else { s.upper };
                self.hit = Some(Hit::Impact { stop: i / 2, limit });
                Some(tc)
            }
            (None, None) => None,
        };
        if let Some(d) = self.dense.as_mut() {
            d.push(&it, stop.unwrap_or(t))?;
        }
        Ok(stop)
    }
}
