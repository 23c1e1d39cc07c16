//! Fault injection for the crash tests: `TWILL_FAULT=NAME:N` in the
//! environment makes the `N`th pass of the point `NAME` fail, as a crash
//! (abort: no destructors, no flush) or as a bug (a panic) would.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

/// `TWILL_FAULT` as (point, N), read once: the points sit on the tick and
/// on every command, where reading the environment each time would cost.
fn spec() -> Option<&'static (String, u64)> {
    static SPEC: OnceLock<Option<(String, u64)>> = OnceLock::new();
    SPEC.get_or_init(|| {
        let spec = std::env::var("TWILL_FAULT").ok()?;
        let (point, nth) = spec.split_once(':')?;
        Some((point.to_owned(), nth.parse().ok()?))
    })
    .as_ref()
}

/// Whether this pass of `name` is the one `TWILL_FAULT` names. Each point
/// counts its own passes.
fn due(name: &str, passes: &AtomicU64) -> bool {
    spec().is_some_and(|(point, nth)| {
        point == name && passes.fetch_add(1, Ordering::SeqCst) + 1 == *nth
    })
}

/// Aborts the process at the `N`th pass of `name`.
pub fn abort_at(name: &str) {
    static PASSES: AtomicU64 = AtomicU64::new(0);
    if due(name, &PASSES) {
        eprintln!("twill: TWILL_FAULT: aborting at {name}");
        std::process::abort();
    }
}

/// Whether this is the `N`th pass of `name`, for a fault the caller makes
/// (one such point per process: they share a count).
pub fn hit(name: &str) -> bool {
    static PASSES: AtomicU64 = AtomicU64::new(0);
    due(name, &PASSES)
}

/// Panics at the `N`th pass of `name` (a bug in the code that runs there).
pub fn panic_at(name: &str) {
    static PASSES: AtomicU64 = AtomicU64::new(0);
    if due(name, &PASSES) {
        panic!("TWILL_FAULT: a panic injected at {name}");
    }
}
