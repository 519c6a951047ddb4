//! The scheduler: a batch's samples, in chunks, over the SIMD lanes of rayon's threads, with the
//! thread count, cancel flag and progress counter of [`Control`].

use super::batch::{code, Job, SampleInput, SampleResult, NOT_RUN_MESSAGE};
use super::lanes;
use crate::error::{CoreError, Result};
use crate::kernel::simd;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicUsize};

/// Shared controls of a batch: thread count, cancel flag, progress counter.
#[derive(Default, Clone, Copy)]
pub struct Control<'a> {
    /// Rayon threads; `None` uses the global pool (all cores).
    pub threads: Option<usize>,
    pub cancel: Option<&'a AtomicBool>,
    /// Incremented once per finished (or failed, or skipped) sample.
    pub progress: Option<&'a AtomicUsize>,
    /// Run the samples one at a time (one lane of the same engine) instead of `simd::W`
    /// side by side: the same numbers, for speed comparisons.
    pub scalar: bool,
    /// Where finished samples go as their chunk ends (e.g. into a preallocated
    /// [`Table`](super::Table)); [`run_started`] then returns none. `None` collects them.
    pub sink: Option<&'a (dyn Fn(Vec<SampleResult>) + Sync)>,
}

/// Run samples `indices`, each built by `build(i)`, in parallel. A sample that fails to build
/// or to integrate is recorded with its status and message; the others go on. After a cancel,
/// the remaining samples come back as `code::NOT_RUN`.
pub fn run_indexed<B>(
    indices: std::ops::Range<usize>,
    build: B,
    job: &Job,
    ctl: Control<'_>,
) -> Result<Vec<SampleResult>>
where
    B: Fn(usize) -> Result<SampleInput> + Sync,
{
    let started = run_started(indices.clone(), build, job, ctl)?;
    Ok(with_not_run(indices, started))
}

/// `started` (in index order) with a `code::NOT_RUN` row for every index of `indices` it
/// lacks.
pub(crate) fn with_not_run(
    indices: std::ops::Range<usize>,
    started: Vec<SampleResult>,
) -> Vec<SampleResult> {
    if started.len() == indices.len() {
        return started;
    }
    let mut got = started.into_iter().peekable();
    indices
        .map(|i| match got.next_if(|r| r.index == i) {
            Some(r) => r,
            None => SampleResult::empty(i, code::NOT_RUN, NOT_RUN_MESSAGE.into()),
        })
        .collect()
}

/// [`run_indexed`] without rows for the samples a cancel kept from starting: the results of
/// the samples that started, in index order. A cancel then costs the same whatever the size
/// of the batch.
pub(crate) fn run_started<B>(
    indices: std::ops::Range<usize>,
    build: B,
    job: &Job,
    ctl: Control<'_>,
) -> Result<Vec<SampleResult>>
where
    B: Fn(usize) -> Result<SampleInput> + Sync,
{
    job.validate()?;
    let build = &build;
    let work = || {
        // Chunks of samples for the lanes: small enough to spread over the threads, large
        // enough that lanes rarely idle while a chunk drains. Results do not depend on it.
        let n = indices.len();
        let threads = rayon::current_num_threads().max(1);
        let (chunk, width) = if ctl.scalar {
            (1, 1)
        } else {
            ((n / (threads * 2)).clamp(simd::W, 1024), simd::W)
        };
        let starts: Vec<usize> = indices.clone().step_by(chunk).collect();
        let run = |a: usize| {
            let b = (a + chunk).min(indices.end);
            lanes::run_chunk(a..b, build, job, ctl.cancel, ctl.progress, width)
        };
        match ctl.sink {
            Some(sink) => {
                starts
                    .into_par_iter()
                    .with_min_len(1)
                    .for_each(|a| sink(run(a)));
                Vec::new()
            }
            None => starts
                .into_par_iter()
                .with_min_len(1)
                .flat_map_iter(run)
                .collect::<Vec<_>>(),
        }
    };
    match ctl.threads {
        None => Ok(work()),
        Some(n) => {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n.max(1))
                .build()
                .map_err(|e| CoreError::invalid("threads", n, e.to_string()))?;
            Ok(pool.install(work))
        }
    }
}

/// Run fully specified samples.
pub fn run_samples(
    samples: &[SampleInput],
    job: &Job,
    ctl: Control<'_>,
) -> Result<Vec<SampleResult>> {
    run_indexed(0..samples.len(), |i| Ok(samples[i].clone()), job, ctl)
}
