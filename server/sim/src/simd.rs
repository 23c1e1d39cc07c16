//! Which vector builds the hot kernels may take (`simd_dispatch!`): the
//! best the CPU has, unless capped. The cap exists so that one process can
//! run the same work on each build and compare the bits (the claim that
//! the builds agree is tested, not assumed), and so that a user can rule
//! a build out.

use std::sync::atomic::{AtomicU8, Ordering};

/// A kernel build, from the baseline up.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Simd {
    /// The target's baseline (SSE2 on x86-64).
    Baseline = 0,
    Avx2 = 1,
    Avx512 = 2,
}

static CAP: AtomicU8 = AtomicU8::new(Simd::Avx512 as u8);

/// Kernels use no build above `cap` from now on (process-wide).
pub fn cap(cap: Simd) {
    CAP.store(cap as u8, Ordering::Relaxed);
}

/// Whether `build` is allowed (it still needs the CPU to have it).
#[doc(hidden)]
#[inline]
pub fn allows(build: Simd) -> bool {
    CAP.load(Ordering::Relaxed) >= build as u8
}

/// Whether this CPU has `build` (the features its kernels are compiled with).
#[inline]
fn has(build: Simd) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        match build {
            Simd::Baseline => true,
            Simd::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            Simd::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512vl")
                    && std::arch::is_x86_feature_detected!("avx512bw")
                    && std::arch::is_x86_feature_detected!("avx512dq")
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        build == Simd::Baseline
    }
}

/// Whether kernels may run `build` now: the CPU has it and the cap allows it.
#[doc(hidden)]
#[inline]
pub fn usable(build: Simd) -> bool {
    allows(build) && has(build)
}

/// The builds this CPU has, the baseline first.
pub fn available() -> Vec<Simd> {
    [Simd::Baseline, Simd::Avx2, Simd::Avx512]
        .into_iter()
        .filter(|&b| has(b))
        .collect()
}
