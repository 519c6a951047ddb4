//! The SIMD lanes: `W` Monte Carlo samples stepped side by side over the kernel's vector type
//! ([`crate::kernel::simd`], with the instruction-set dispatch): `model` the kernel's equations
//! over it, `engine` the Dormand-Prince integrator of the lanes that the scheduler feeds with
//! samples.

mod engine;
mod model;

pub(crate) use engine::run_chunk;
