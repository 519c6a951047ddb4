//! The steps' interpolants of a run (`dense_output`), evaluated like scipy's `OdeSolution`.

use crate::error::Result;
use crate::integrate::{Interp, Method};

/// Every accepted step's interpolant, in time order: `ts` are the n + 1 step boundaries (the
/// last one where the run ended, which a terminal event may put inside its step), `hs` the
/// steps' own lengths, and `data` holds per step the state at its start, then its coefficient
/// rows (4 for RK45, 7 for DOP853), each `dim` long. Evaluated like scipy's `OdeSolution`.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseSolution {
    pub method: Method,
    pub dim: usize,
    pub ts: Vec<f64>,
    pub hs: Vec<f64>,
    pub data: Vec<f64>,
}

impl DenseSolution {
    pub(super) fn new(method: Method, dim: usize) -> Self {
        DenseSolution {
            method,
            dim,
            ts: vec![],
            hs: vec![],
            data: vec![],
        }
    }

    pub(super) fn push<const D: usize>(&mut self, i: &Interp<D>, t_end: f64) -> Result<()> {
        let (y_old, rows) = i.rows();
        let (what, fix) = (
            "the dense output",
            "integrate a shorter t_span, or without dense_output",
        );
        let w = self.dim;
        crate::error::try_reserve(&mut self.data, w * (1 + rows.len()), what, fix)?;
        if self.ts.is_empty() {
            self.ts.push(i.t_old());
        }
        self.ts.push(t_end);
        self.hs.push(i.t() - i.t_old());
        // The first `dim` components: [q, q'] (a continuous controller's states are not
        // given out).
        self.data.extend_from_slice(&y_old[..w]);
        for r in rows {
            self.data.extend_from_slice(&r[..w]);
        }
        Ok(())
    }

    /// One step of length zero at `t` holding the state `y` (a run that took no step).
    pub(super) fn push_constant<const D: usize>(&mut self, t: f64, y: &[f64; D]) -> Result<()> {
        let i = match self.method {
            Method::Rk45 => Interp::Rk45 {
                t_old: t,
                h: 0.0,
                y_old: *y,
                q: [[0.0; D]; 4],
            },
            Method::Dop853 => Interp::Dop853 {
                t_old: t,
                h: 0.0,
                y_old: *y,
                f: [[0.0; D]; 7],
            },
        };
        self.push(&i, t)
    }

    /// Number of steps.
    pub fn n_segments(&self) -> usize {
        self.hs.len()
    }

    /// The step that holds `t`, as scipy's `OdeSolution` picks it: at a boundary the earlier
    /// step in the direction of integration; beyond the ends, the first or last step.
    pub fn segment(&self, t: f64) -> usize {
        let n = self.n_segments();
        if self.ts[n] >= self.ts[0] {
            let ind = self.ts.partition_point(|&b| b < t);
            ind.saturating_sub(1).min(n - 1)
        } else {
            let ind = n + 1 - self.ts.partition_point(|&b| b > t);
            n - 1 - ind.saturating_sub(1).min(n - 1)
        }
    }

    /// The state at `t` into `out` (`dim` values; NaN for a solution without steps).
    pub fn eval_into(&self, t: f64, out: &mut [f64]) {
        if self.n_segments() == 0 {
            out.fill(f64::NAN);
            return;
        }
        let seg = self.segment(t);
        match self.dim {
            6 => out.copy_from_slice(&self.interp::<6>(seg).eval(t)),
            8 => out.copy_from_slice(&self.interp::<8>(seg).eval(t)),
            d => unreachable!("states have 6 or 8 components, not {d}"),
        }
    }

    /// Step `seg`'s interpolant.
    pub(super) fn interp<const D: usize>(&self, seg: usize) -> Interp<D> {
        let w = D * (1 + self.method.dense_rows());
        let block = &self.data[seg * w..(seg + 1) * w];
        let row = |r: usize| -> [f64; D] { std::array::from_fn(|c| block[D * r + c]) };
        let (t_old, h, y_old) = (self.ts[seg], self.hs[seg], row(0));
        match self.method {
            Method::Rk45 => Interp::Rk45 {
                t_old,
                h,
                y_old,
                q: std::array::from_fn(|r| row(r + 1)),
            },
            Method::Dop853 => Interp::Dop853 {
                t_old,
                h,
                y_old,
                f: std::array::from_fn(|r| row(r + 1)),
            },
        }
    }
}
