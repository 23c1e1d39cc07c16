//! The GPU solver (docs/model.md, "Backends"): the CPU solver's substep on wgpu compute,
//! WGSL in `shaders/`.
//!
//! **What lives where.** Particle state (three rotating position buffers,
//! the tick-start copy and the rollback checkpoint), link statics
//! (connectivity as gains, rest lengths), inverse masses and tethers stay
//! resident on the GPU. A *host mirror* — a [`CpuSolver`](crate::CpuSolver) that never steps —
//! keeps what commands need: the spec, pins, the connectivity matrices and
//! the geodesic tethers. Commands run on the mirror (reading positions back
//! first where they need them: pin, cut, save); what they change goes up
//! before the next tick, by rows. So every command validates and refuses
//! exactly as on the CPU.
//!
//! **A tick** is one submission: the tick-start copy, one compute pass with
//! every substep's dispatches (forces by gather, pins, strain limiting,
//! tethers, collisions; at the last substep the measurement), and copies of
//! the small report — max strain, a non-finite flag, the links past their
//! tear strain as a compact list, kinetic energy partial sums — into a
//! mapped buffer. The host waits for that report (a tick's tears must be
//! known when it returns), applies the tear rule (`TEAR_TICKS`)
//! on the mirror and uploads the changed gain rows.
//!
//! **Streaming.** Once [`Solver::particles`](crate::Solver::particles) has been asked for, each tick
//! also copies its final positions into one of two staging buffers, in the
//! same submission; `particles()` reads the one the last tick filled while
//! the next tick writes the other, so reading never waits on the GPU.

pub mod layout;

#[cfg(feature = "gpu")]
mod buffers;
#[cfg(feature = "gpu")]
mod context;
#[cfg(feature = "gpu")]
mod encode;
#[cfg(feature = "gpu")]
mod readback;
#[cfg(feature = "gpu")]
mod solver;
#[cfg(feature = "gpu")]
mod upload;

#[cfg(feature = "gpu")]
pub use context::{AdapterPolicy, GpuContext, GpuError};
#[cfg(feature = "gpu")]
pub use solver::GpuSolver;
