//! What the server as a whole shares with its sessions.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64};

use crate::backend::Backend;
use crate::config::Config;
use crate::metrics::Metrics;
use crate::priority::TickPool;

/// What the server as a whole shares with its sessions.
pub struct ServerCtx {
    pub config: Config,
    pub metrics: Metrics,
    /// Particles over every session, against `limits.max_particles_per_server`.
    pub particles: AtomicU64,
    pub shutting_down: AtomicBool,
    /// Sessions streamed by `rerun.stream` so far (each `serve` stream takes
    /// the next port, each `save` the next file).
    pub rerun_streams: AtomicU32,
    /// The solver backend every fabric of the process runs on.
    pub backend: Backend,
    /// The threads every session's solver runs its parallel passes on.
    pub tick_pool: TickPool,
    /// Bodies being read and gridded now, over the server (uploads take
    /// one of [`BODY_BUILDS`] permits or are refused as busy: a body's
    /// grid costs a core for seconds).
    pub body_builds: Arc<tokio::sync::Semaphore>,
}

/// Bodies read and gridded at once, over the server.
pub const BODY_BUILDS: usize = 2;

impl ServerCtx {
    /// With the backend `config.backend` asks for (an error: `gpu` without
    /// an adapter).
    pub fn new(config: Config) -> anyhow::Result<Arc<ServerCtx>> {
        let backend = Backend::select(config.backend)?;
        ServerCtx::with_backend(config, backend)
    }

    pub fn with_backend(config: Config, backend: Backend) -> anyhow::Result<Arc<ServerCtx>> {
        let tick_pool = TickPool::new(config.tick_priority)?;
        let mut metrics = Metrics::new(&config.instance_id);
        metrics.register_backend(
            backend.name(),
            &backend.adapter().unwrap_or_else(|| "cpu".into()),
        );
        metrics.tick_realtime.set(tick_pool.realtime() as i64);
        Ok(Arc::new(ServerCtx {
            metrics,
            config,
            particles: AtomicU64::new(0),
            body_builds: Arc::new(tokio::sync::Semaphore::new(BODY_BUILDS)),
            shutting_down: AtomicBool::new(false),
            rerun_streams: AtomicU32::new(0),
            backend,
            tick_pool,
        }))
    }
}
