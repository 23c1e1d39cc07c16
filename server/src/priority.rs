//! Scheduling priority of the tick threads (docs/model.md, "The server": a fixed rate).
//!
//! A tick is a chain of fork-joins over the tick pool's threads (several
//! per substep). At normal priority, a pool thread that the kernel preempts
//! for a WebSocket writer in the middle of its share holds up the join for
//! a time slice (milliseconds). Under a hundred viewers of a 128² fabric
//! the p99 tick took 2.2× its median; under `SCHED_FIFO`, 1.2–1.3× (two A/B
//! pairs of `twill-client load`). With `realtime`, the session threads and
//! the tick pool run under `SCHED_FIFO` and no ordinary thread preempts
//! them; the I/O threads get the time the ticks leave.
//!
//! Not the default: on a machine shared with other work it takes the CPUs
//! from everything else whenever a tick runs. The end-to-end browser test
//! (Chromium rendering in software beside the server on two cores) timed
//! out in two of three runs with real-time ticks, and passed in two of two
//! without. It is for a dedicated server: the compose file turns it on.
//!
//! The guard against a session that cannot keep its period (which would
//! otherwise hold the CPUs at real-time priority, up to the kernel's 95 %
//! throttle, and starve the API that could pause it) is in the session
//! loop: after an overrun it idles at least [`OVERRUN_IDLE`] of a period.
//!
//! Raising needs `CAP_SYS_NICE` or an `RLIMIT_RTPRIO` (root has both; the
//! image runs as uid 10001: `--ulimit rtprio=10`). Without it the threads stay at normal
//! priority and the start-up log says so; nothing else changes.

use std::fmt;
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

/// `SCHED_FIFO` priority of the tick threads: low among real-time ones
/// (1..=99), so a kernel or audio thread at the usual 50 still comes first.
pub const REALTIME_PRIORITY: i32 = 10;

/// Least idle time after an overrunning tick under `realtime`, as a fraction
/// of the period.
pub const OVERRUN_IDLE: f32 = 0.125;

/// The `tick_priority` setting.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TickPriority {
    /// `SCHED_FIFO` where permitted, else normal.
    Realtime,
    /// The ordinary time-sharing scheduler (default).
    #[default]
    Normal,
}

impl FromStr for TickPriority {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> Result<TickPriority> {
        Ok(match s {
            "realtime" => TickPriority::Realtime,
            "normal" => TickPriority::Normal,
            _ => bail!("tick priority `{s}`: expected realtime or normal"),
        })
    }
}

impl fmt::Display for TickPriority {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            TickPriority::Realtime => "realtime",
            TickPriority::Normal => "normal",
        })
    }
}

/// Puts the calling thread under `SCHED_FIFO` at [`REALTIME_PRIORITY`].
/// One `libc` call: the crates that wrap it (`thread-priority`) add a
/// portable priority model this does not need.
#[cfg(target_os = "linux")]
pub fn raise_current_thread() -> std::io::Result<()> {
    let param = libc::sched_param {
        sched_priority: REALTIME_PRIORITY,
    };
    // SAFETY: `param` is a valid sched_param; pid 0 is the calling thread.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

#[cfg(not(target_os = "linux"))]
pub fn raise_current_thread() -> std::io::Result<()> {
    Err(std::io::Error::new(
        std::io::ErrorKind::Unsupported,
        "real-time scheduling is implemented for Linux only",
    ))
}

/// Whether the calling thread runs under `SCHED_FIFO`.
#[cfg(target_os = "linux")]
pub fn current_thread_is_realtime() -> bool {
    // SAFETY: no arguments to get wrong.
    unsafe { libc::sched_getscheduler(0) == libc::SCHED_FIFO }
}

#[cfg(not(target_os = "linux"))]
pub fn current_thread_is_realtime() -> bool {
    false
}

/// The thread pool every session's solver runs its parallel passes on.
/// At `realtime`, a pool of its own, apart from rayon's global pool
/// (tessellation for geometry clients, the Rerun recorder), whose threads
/// stay at normal priority. At `normal`, the global pool itself: servers
/// in one process (the tests run dozens at once) then share its threads
/// instead of each adding one per core.
pub struct TickPool {
    pool: Option<rayon::ThreadPool>,
    realtime: bool,
}

impl TickPool {
    /// One thread per core, raised as `priority` asks where permitted.
    pub fn new(priority: TickPriority) -> Result<TickPool> {
        if priority == TickPriority::Normal {
            return Ok(TickPool {
                pool: None,
                realtime: false,
            });
        }
        let refused = std::sync::Arc::new(AtomicBool::new(false));
        let flag = refused.clone();
        let pool = rayon::ThreadPoolBuilder::new()
            .thread_name(|i| format!("tick-{i}"))
            .start_handler(move |_| {
                if raise_current_thread().is_err() {
                    flag.store(true, Ordering::SeqCst);
                }
            })
            .build()?;
        // The start handlers have run once every thread has taken a job.
        pool.broadcast(|_| ());
        let realtime = !refused.load(Ordering::SeqCst);
        Ok(TickPool {
            pool: Some(pool),
            realtime,
        })
    }

    /// Whether its threads run under `SCHED_FIFO`.
    pub fn realtime(&self) -> bool {
        self.realtime
    }

    pub fn threads(&self) -> usize {
        match &self.pool {
            Some(p) => p.current_num_threads(),
            None => rayon::current_num_threads(),
        }
    }

    /// Runs `f` with the pool as rayon's current pool.
    pub fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        match &self.pool {
            Some(p) => p.install(f),
            None => f(),
        }
    }

    /// Runs `f` once on each of the pool's threads.
    #[cfg(test)]
    fn broadcast<R: Send>(&self, f: impl Fn() -> R + Sync) -> Vec<R> {
        match &self.pool {
            Some(p) => p.broadcast(|_| f()),
            None => rayon::broadcast(|_| f()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_prints() {
        for p in [TickPriority::Realtime, TickPriority::Normal] {
            assert_eq!(p.to_string().parse::<TickPriority>().unwrap(), p);
        }
        let err = "fifo".parse::<TickPriority>().unwrap_err().to_string();
        assert!(err.contains("fifo") && err.contains("realtime"), "{err}");
    }

    #[test]
    fn pool_threads_run_at_the_priority_it_reports() {
        let pool = TickPool::new(TickPriority::Realtime).unwrap();
        let permitted = std::thread::spawn(|| raise_current_thread().is_ok())
            .join()
            .unwrap();
        assert_eq!(pool.realtime(), permitted);
        let seen: Vec<bool> = pool.broadcast(current_thread_is_realtime);
        assert!(seen.iter().all(|&r| r == pool.realtime()), "{seen:?}");
        let normal = TickPool::new(TickPriority::Normal).unwrap();
        assert!(!normal.realtime());
        assert!(
            normal
                .broadcast(current_thread_is_realtime)
                .iter()
                .all(|r| !r)
        );
    }
}
