//! Studies: everything that turns `(seed, i)` into a sample (nominal parameters and the varied
//! ones, hand motion, initial state), each drawn from its own counter-based random stream.

use super::batch::{Job, SampleInput, SampleResult};
use super::disturbance::Disturbance;
use super::scheduler::{run_started, with_not_run, Control};
use crate::error::{CoreError, Result};
use crate::model::base::BaseMode;
use crate::model::equilibrium;
use crate::model::params::Params;
use crate::model::Model;
use crate::random::{self, Dist, Stream};

/// How a sample's initial state is made.
#[derive(Debug, Clone, PartialEq)]
pub struct Initial {
    /// Start at the static equilibrium for the base's pose at t0 (found from `guess`), plus
    /// the drawn `q` offsets; otherwise `q` are the angles themselves.
    pub equilibrium: bool,
    pub guess: [f64; 3],
    pub q: [Dist; 3],
    pub qd: [Dist; 3],
}

impl Default for Initial {
    fn default() -> Self {
        Initial {
            equilibrium: true,
            guess: [0.0; 3],
            q: std::array::from_fn(|_| Dist::Fixed(0.0)),
            qd: std::array::from_fn(|_| Dist::Fixed(0.0)),
        }
    }
}

/// One uncertain parameter: its index in the flat layout (`PARAM_LAYOUT`), stream key, law.
#[derive(Debug, Clone, PartialEq)]
pub struct Varied {
    pub index: usize,
    pub key: u64,
    pub dist: Dist,
}

/// A study: everything that turns `(seed, i)` into a sample.
#[derive(Debug, Clone)]
pub struct Study {
    /// The nominal parameters, flat (`Params::to_vec`).
    pub params: Vec<f64>,
    pub vary: Vec<Varied>,
    pub disturbance: Disturbance,
    pub initial: Initial,
}

/// Stream keys of the initial angles and rates.
const INITIAL_KEYS: [&str; 6] = [
    "initial.rho",
    "initial.phi",
    "initial.psi",
    "initial.rho_dot",
    "initial.phi_dot",
    "initial.psi_dot",
];

impl Study {
    pub fn validate(&self) -> Result<()> {
        Params::from_slice(&self.params)?;
        for v in &self.vary {
            if v.index >= self.params.len() {
                return Err(CoreError::invalid(
                    "varied parameter index",
                    v.index,
                    format!("the layout has {} entries", self.params.len()),
                ));
            }
        }
        self.disturbance.validate()
    }

    /// Sample `i` of the study drawn with `seed`.
    pub fn sample(&self, seed: u64, i: usize) -> Result<SampleInput> {
        let ii = i as u64;
        let mut flat = self.params.clone();
        let mut drawn = Vec::with_capacity(self.vary.len());
        for v in &self.vary {
            let x = v.dist.sample(&mut Stream::new(seed, v.key, ii));
            flat[v.index] = x;
            drawn.push(x);
        }
        let params = Params::from_slice(&flat)?;
        let channels = Box::new(self.disturbance.channels(seed, ii));
        let model = Model::new(params, BaseMode::Prescribed { channels }, None)?;
        let draw = |k: usize, d: &Dist| {
            d.sample(&mut Stream::new(seed, random::key_of(INITIAL_KEYS[k]), ii))
        };
        let mut q0: Vec<f64> = (0..3).map(|k| draw(k, &self.initial.q[k])).collect();
        let qd0: Vec<f64> = (0..3).map(|k| draw(3 + k, &self.initial.qd[k])).collect();
        if self.initial.equilibrium {
            let e = equilibrium::equilibrium(&model, 0.0, self.initial.guess)?;
            for k in 0..3 {
                q0[k] += e.q[k];
            }
        }
        Ok(SampleInput {
            model,
            q0,
            qd0,
            drawn,
        })
    }
}

/// Run samples `indices` of `study` (t_span must start at 0: the motion is drawn from t = 0).
pub fn run_study(
    study: &Study,
    seed: u64,
    indices: std::ops::Range<usize>,
    job: &Job,
    ctl: Control<'_>,
) -> Result<Vec<SampleResult>> {
    let started = run_study_started(study, seed, indices.clone(), job, ctl)?;
    Ok(with_not_run(indices, started))
}

/// [`run_study`] without rows for the samples a cancel kept from starting (see
/// [`run_started`]).
pub(crate) fn run_study_started(
    study: &Study,
    seed: u64,
    indices: std::ops::Range<usize>,
    job: &Job,
    ctl: Control<'_>,
) -> Result<Vec<SampleResult>> {
    study.validate()?;
    run_started(indices, |i| study.sample(seed, i), job, ctl)
}
