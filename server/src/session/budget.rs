//! [`ParticleBudget`]: a fabric's share of the server's particle limit,
//! given back when the fabric goes, on every path (removal, a failed
//! creation, the session's end).

use std::sync::Arc;
use std::sync::atomic::Ordering;

use super::ServerCtx;

/// Particles taken from the server-wide count
/// (`limits.max_particles_per_server`) and the particles gauge; both are
/// given back on drop.
pub(super) struct ParticleBudget {
    ctx: Arc<ServerCtx>,
    count: u64,
}

impl ParticleBudget {
    /// Takes `count` particles if the server stays within `max`; else the
    /// particles already in use.
    pub(super) fn take(ctx: &Arc<ServerCtx>, count: u64, max: u64) -> Result<ParticleBudget, u64> {
        let before = ctx.particles.fetch_add(count, Ordering::SeqCst);
        if before + count > max {
            ctx.particles.fetch_sub(count, Ordering::SeqCst);
            return Err(before);
        }
        Ok(ParticleBudget::held(ctx, count))
    }

    /// Takes `count` particles whatever the limit: a restored session holds
    /// what it held when it was saved.
    pub(super) fn restored(ctx: &Arc<ServerCtx>, count: u64) -> ParticleBudget {
        ctx.particles.fetch_add(count, Ordering::SeqCst);
        ParticleBudget::held(ctx, count)
    }

    fn held(ctx: &Arc<ServerCtx>, count: u64) -> ParticleBudget {
        ctx.metrics.particles.inc_by(count as i64);
        ParticleBudget {
            ctx: ctx.clone(),
            count,
        }
    }

    pub(super) fn count(&self) -> u64 {
        self.count
    }
}

impl Drop for ParticleBudget {
    fn drop(&mut self) {
        self.ctx.particles.fetch_sub(self.count, Ordering::SeqCst);
        self.ctx.metrics.particles.dec_by(self.count as i64);
    }
}
