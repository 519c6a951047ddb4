//! Runs: a single run of the model through the integrator ([`simulate`]: segments, events,
//! joint-stop impacts, dense output, derived outputs) and the Monte Carlo batches
//! ([`montecarlo`]: samples drawn, scheduled over threads and SIMD lanes, their statistics).

pub mod montecarlo;
pub mod simulate;
