//! A batch's result table, column by column, allocated before the first sample runs and filled
//! as samples finish ([`Control::sink`](super::Control)): a cancel then hands over what is
//! there without a copy or a pass over the rows, whatever the size of the batch. A row no
//! sample wrote is a sample that never ran.

use super::batch::{code, SampleResult, NOT_RUN_MESSAGE, NTRAJ};
use super::statistics::{NSTAT, STAT_NAMES};
use crate::error::{try_reserve, CoreError, Result};
use std::collections::HashMap;

/// The columns of samples `start .. start + n`. Column-major where a column holds several
/// numbers per sample (`stats` is `NSTAT` columns of `n`, `q0` and `qd0` three, `drawn`
/// `ndrawn`), so that each named column is contiguous; `trajectory` is row-major `(n, nt,
/// NTRAJ)`. `message[i]` indexes `messages`, the distinct messages (`messages[0]` is
/// [`NOT_RUN_MESSAGE`]).
#[derive(Debug, Clone)]
pub struct Table {
    pub start: usize,
    pub n: usize,
    pub ndrawn: usize,
    pub nt: usize,
    pub record: bool,
    pub status: Vec<i32>,
    pub message: Vec<u32>,
    pub messages: Vec<String>,
    lookup: HashMap<String, u32>,
    pub t_final: Vec<f64>,
    pub t_event: Vec<f64>,
    pub n_impacts: Vec<i64>,
    pub energy_lost: Vec<f64>,
    pub nfev: Vec<i64>,
    pub n_accepted: Vec<i64>,
    pub n_rejected: Vec<i64>,
    pub stats: Vec<f64>,
    pub q0: Vec<f64>,
    pub qd0: Vec<f64>,
    pub drawn: Vec<f64>,
    pub trajectory: Vec<f64>,
    /// The first sample the core panicked on, and the panic's message (a bug, raised as one).
    pub internal: Option<(usize, String)>,
}

const FIX: &str = "run fewer samples per call (chunk_size), or record no trajectories";

/// A column of `len` copies of `v`, or [`CoreError::OutOfMemory`].
fn filled<T: Copy>(len: usize, v: T) -> Result<Vec<T>> {
    let mut c = Vec::new();
    try_reserve(&mut c, len, "a Monte Carlo result table", FIX)?;
    c.resize(len, v);
    Ok(c)
}

impl Table {
    /// The table of samples `indices`, every row "not run".
    pub fn new(
        indices: std::ops::Range<usize>,
        ndrawn: usize,
        nt: usize,
        record: bool,
    ) -> Result<Table> {
        let n = indices.len();
        let nan = f64::NAN;
        let big = |k: usize| {
            n.checked_mul(k).ok_or_else(|| CoreError::OutOfMemory {
                what: format!("a Monte Carlo result table of {n} samples"),
                bytes: usize::MAX,
                fix: FIX.into(),
            })
        };
        let traj = if record {
            big(nt.saturating_mul(NTRAJ))?
        } else {
            0
        };
        Ok(Table {
            start: indices.start,
            n,
            ndrawn,
            nt,
            record,
            status: filled(n, code::NOT_RUN)?,
            message: filled(n, 0)?,
            messages: vec![NOT_RUN_MESSAGE.to_string()],
            lookup: HashMap::from([(NOT_RUN_MESSAGE.to_string(), 0)]),
            t_final: filled(n, nan)?,
            t_event: filled(n, nan)?,
            n_impacts: filled(n, 0)?,
            energy_lost: filled(n, nan)?,
            nfev: filled(n, 0)?,
            n_accepted: filled(n, 0)?,
            n_rejected: filled(n, 0)?,
            stats: filled(big(NSTAT)?, nan)?,
            q0: filled(big(3)?, nan)?,
            qd0: filled(big(3)?, nan)?,
            drawn: filled(big(ndrawn)?, nan)?,
            trajectory: filled(traj, nan)?,
            internal: None,
        })
    }

    fn message_code(&mut self, m: &str) -> u32 {
        if let Some(&c) = self.lookup.get(m) {
            return c;
        }
        let c = self.messages.len() as u32;
        self.messages.push(m.to_string());
        self.lookup.insert(m.to_string(), c);
        c
    }

    /// Write a finished sample's row. A successful sample (status 0, or 1: ended by an event) whose statistics or trajectory
    /// overflowed is a failed one (success never carries NaN or inf): its numbers are NaN, its
    /// status -1 and its message names the first output that was not finite.
    pub fn put(&mut self, mut r: SampleResult) {
        debug_assert!(r.index >= self.start && r.index - self.start < self.n);
        let Some(i) = r.index.checked_sub(self.start).filter(|i| *i < self.n) else {
            return;
        };
        if r.status >= code::SUCCESS {
            let bad_stat = r.stats.iter().position(|v| !v.is_finite());
            // A run an event ended has no rows after it (all NaN): only those may be.
            let ended = r.status == code::EVENT;
            let bad_traj = r.trajectory.chunks(NTRAJ).any(|row| {
                row.iter().any(|v| !v.is_finite()) && !(ended && row.iter().all(|v| v.is_nan()))
            });
            if bad_stat.is_some() || bad_traj {
                let what = bad_stat.map_or("the recorded trajectory", |k| STAT_NAMES[k]);
                r.status = code::INTEGRATION_FAILED;
                r.message = CoreError::non_finite(what, r.t_final).to_string();
                r.stats = [f64::NAN; NSTAT];
                r.trajectory.iter_mut().for_each(|v| *v = f64::NAN);
            }
        }
        if r.status == code::INTERNAL_ERROR && self.internal.is_none() {
            self.internal = Some((r.index, r.message.clone()));
        }
        let n = self.n;
        self.status[i] = r.status;
        self.message[i] = self.message_code(&r.message);
        self.t_final[i] = r.t_final;
        self.t_event[i] = r.t_event.unwrap_or(f64::NAN);
        self.n_impacts[i] = r.n_impacts as i64;
        self.energy_lost[i] = r.energy_lost;
        self.nfev[i] = r.solver.nfev as i64;
        self.n_accepted[i] = r.solver.n_accepted as i64;
        self.n_rejected[i] = r.solver.n_rejected as i64;
        for (j, v) in r.stats.iter().enumerate() {
            self.stats[j * n + i] = *v;
        }
        for k in 0..3 {
            self.q0[k * n + i] = r.q0[k];
            self.qd0[k * n + i] = r.qd0[k];
        }
        if r.drawn.len() == self.ndrawn {
            for (k, v) in r.drawn.iter().enumerate() {
                self.drawn[k * n + i] = *v;
            }
        }
        let len = self.nt * NTRAJ;
        if self.record && r.trajectory.len() == len {
            self.trajectory[i * len..(i + 1) * len].copy_from_slice(&r.trajectory);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_land_in_their_columns_and_unwritten_rows_are_not_run() {
        let mut t = Table::new(10..14, 1, 2, true).unwrap();
        let mut r = SampleResult::empty(12, code::SUCCESS, "ok".into());
        r.stats = [1.0; NSTAT];
        r.stats[3] = 4.0;
        r.q0 = [0.1, 0.2, 0.3];
        r.qd0 = [0.0; 3];
        r.drawn = vec![7.0];
        r.trajectory = vec![2.0; 2 * NTRAJ];
        r.t_final = 1.0;
        t.put(r.clone());
        r.index = 13;
        r.stats[5] = f64::INFINITY;
        t.put(r);
        assert_eq!(
            t.status,
            [code::NOT_RUN, code::NOT_RUN, 0, code::INTEGRATION_FAILED]
        );
        assert_eq!(t.messages[t.message[0] as usize], NOT_RUN_MESSAGE);
        assert_eq!(t.messages[t.message[2] as usize], "ok");
        assert!(t.messages[t.message[3] as usize].contains(STAT_NAMES[5]));
        assert_eq!(t.stats[3 * 4 + 2], 4.0);
        assert!(t.stats[3 * 4 + 3].is_nan() && t.stats[0].is_nan());
        assert_eq!((t.q0[2], t.q0[4 + 2], t.q0[8 + 2]), (0.1, 0.2, 0.3));
        assert_eq!(t.drawn[2], 7.0);
        assert!(t.drawn[0].is_nan() && t.drawn[3] == 7.0);
        let len = 2 * NTRAJ;
        assert!(t.trajectory[2 * len..3 * len].iter().all(|v| *v == 2.0));
        assert!(t.trajectory[3 * len..].iter().all(|v| v.is_nan()));
        assert!(t.internal.is_none());
    }
}
