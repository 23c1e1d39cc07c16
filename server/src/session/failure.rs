//! A session that failed: a panic in a command or a solver, or the loss of
//! its GPU device, stops the session thread alone. Its clients get `Closing` with the reason and are
//! disconnected, its particle budget goes back, its saved state is let go
//! (not overwritten: what the panic left is not trusted), and its handle
//! reports it dead, so the server drops it and a saved session is restored
//! from its snapshot and journal on the next connection (on the CPU, once
//! the GPU device is lost: `Backend::solver` makes CPU fabrics then).

use std::any::Any;
use std::sync::atomic::Ordering;

use super::*;

/// What a panic said, in words.
pub(super) fn panic_message(panic: &(dyn Any + Send)) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic".to_owned())
}

impl Session {
    /// Whether a fabric of this session runs on a GPU device that was lost
    /// (checked after each tick; a tick on it may also have panicked).
    pub(super) fn device_lost(&self) -> Option<String> {
        if crate::fault::hit("lose-gpu") {
            self.ctx.backend.lose_gpu();
        }
        let on_gpu = self.fabrics.values().any(|f| f.solver.backend() == "gpu");
        (on_gpu && self.ctx.backend.gpu_lost()).then(|| {
            self.ctx.metrics.gpu_lost.inc();
            "the GPU device was lost; its fabrics continue on the CPU".to_owned()
        })
    }

    /// Stops the session: dead first (budget back, lock released), so a
    /// client that hears of the failure and reconnects finds it gone and
    /// restores it; then every client, and every join still on its way in
    /// (`pending`, and what the channel holds), gets `Closing` and 1011.
    pub(super) fn fail(&mut self, why: &str, pending: Vec<Inbound>) {
        tracing::error!(session = %self.name, why, "session stopped after a failure");
        self.ctx.metrics.session_failures.inc();
        let reason = if self.store.is_some() {
            format!(
                "session {} stopped: {why}; reconnect to restore it from its last saved state",
                self.name
            )
        } else {
            format!("session {} stopped: {why}; it is gone", self.name)
        };
        self.set_rerun(None);
        self.fabrics.clear();
        self.store = None;
        self.ctx.metrics.sessions.dec();
        self.alive.store(false, Ordering::SeqCst);

        let closing = encode(pb::server_message::Body::Closing(pb::Closing {
            reason: reason.clone(),
        }));
        let close = |control: &ControlTx| {
            let _ = control.try_send(Outgoing::Message(closing.clone()));
            let _ = control.try_send(Outgoing::Close(1011, reason.chars().take(120).collect()));
        };
        for c in self.clients.values() {
            close(&c.control);
        }
        self.clients.clear();
        // A join sent before `alive` went false is in `pending` or the
        // channel now (`SessionHandle::join` checks `alive` after sending).
        for m in pending.into_iter().chain(self.rx.try_iter()) {
            if let Inbound::Join { control, .. } = m {
                close(&control);
            }
        }
    }
}
