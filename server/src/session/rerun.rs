//! The session's Rerun stream: the one the configuration asks for, the
//! one a client attaches, and the owned frame of a tick handed to it.

use std::sync::atomic::Ordering;

use super::*;

impl Session {
    /// Starts the stream `rerun.stream` asks for every session, if any.
    pub(super) fn start_configured_rerun(&mut self) {
        let Some(spec) = self.ctx.config.rerun.stream.clone() else {
            return;
        };
        let nth = self.ctx.rerun_streams.fetch_add(1, Ordering::SeqCst);
        let target = match spec.parse::<twill_rerun::Target>() {
            Ok(twill_rerun::Target::Serve { addr, .. }) => nth_target(
                twill_rerun::Target::Serve {
                    addr,
                    memory_limit: self.ctx.config.rerun.memory_limit.clone(),
                },
                &self.name,
                nth,
            ),
            Ok(t) => nth_target(t, &self.name, nth),
            Err(e) => {
                tracing::error!(session = %self.name, error = %e, "no rerun stream");
                return;
            }
        };
        match twill_rerun::Stream::start(target.clone(), &self.name, self.ctx.config.rerun.log) {
            Ok(stream) => {
                tracing::info!(session = %self.name, rerun = %target, viewer = target.viewer_url().unwrap_or_default(), "rerun stream started");
                self.set_rerun(Some(stream));
            }
            Err(e) => tracing::error!(session = %self.name, error = %e, "no rerun stream"),
        }
    }

    /// Replaces (or ends) the session's Rerun stream.
    pub(super) fn set_rerun(&mut self, stream: Option<twill_rerun::Stream>) {
        if stream.is_some() {
            self.ctx.metrics.rerun_streams.inc();
        }
        if let Some(old) = std::mem::replace(&mut self.rerun, stream) {
            self.ctx.metrics.rerun_streams.dec();
            // A file is closed before the ack (it must be complete when the
            // client hears it is); a viewer's stream may take a while to
            // flush to a slow viewer, so it ends on a thread of its own.
            if matches!(old.target(), twill_rerun::Target::Save { .. }) {
                old.finish();
            } else {
                std::thread::spawn(move || old.finish());
            }
        }
    }

    /// The Rerun stream, if there is one and this tick is due to it.
    pub(super) fn rerun_due(&self) -> Option<&twill_rerun::Stream> {
        let stream = self.rerun.as_ref()?;
        self.tick
            .is_multiple_of(stream.options().every.max(1) as u64)
            .then_some(stream)
    }

    /// Hands this tick to the Rerun stream, if there is one and it is due.
    pub(super) fn record(&self) {
        let Some(stream) = self.rerun_due() else {
            return;
        };
        let frame = self.rerun_record();
        self.ctx.metrics.rerun_frames.inc();
        if !stream.offer(frame) {
            self.ctx.metrics.rerun_frames_dropped.inc();
        }
    }

    /// Ends a recording once its file passes `limits.max_recording_bytes`
    /// (looked at once a second of ticks; the file is closed whole).
    pub(super) fn bound_recording(&mut self) {
        if !self
            .tick
            .is_multiple_of(self.params.rate_hz.max(1.0) as u64)
        {
            return;
        }
        let Some(twill_rerun::Target::Save { path }) = self.rerun.as_ref().map(|r| r.target())
        else {
            return;
        };
        let max = self.ctx.config.limits.max_recording_bytes;
        let size = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        if size > max {
            tracing::warn!(session = %self.name, file = %path.display(), size, max, "recording stopped: limits.max_recording_bytes");
            self.set_rerun(None);
        }
    }

    /// The session as the Rerun stream logs it: owned copies.
    pub(super) fn rerun_record(&self) -> twill_rerun::TickRecord {
        let fabrics = self
            .fabrics
            .values()
            .map(|f| {
                twill_rerun::FabricRecord::of(
                    f.id,
                    &f.name,
                    &*f.solver,
                    f.topology,
                    f.stats.kinetic_energy_j,
                    [f.stats.max_strain_weft, f.stats.max_strain_warp],
                )
            })
            .collect();
        twill_rerun::TickRecord {
            tick: self.tick,
            time_s: self.time_s,
            wind: self.scene.wind,
            colliders: self
                .collider_ids
                .iter()
                .zip(&self.scene.colliders)
                .map(|(&id, collider)| twill_rerun::ColliderRecord {
                    id,
                    collider: collider.clone(),
                    pose: self.poses.get(&id).cloned(),
                })
                .collect(),
            fabrics,
            tick_ms: self.step_ms,
            substeps: self.params.substeps,
        }
    }
}

/// The `nth` session's share of a server-wide Rerun target: the next port
/// for `serve`, a file of its own for `save`.
pub(super) fn nth_target(
    target: twill_rerun::Target,
    session: &str,
    nth: u32,
) -> twill_rerun::Target {
    use twill_rerun::Target;
    match target {
        Target::Serve { addr, memory_limit } => {
            let addr = match addr.parse::<std::net::SocketAddr>() {
                Ok(mut a) => {
                    a.set_port(a.port().saturating_add(nth as u16));
                    a.to_string()
                }
                Err(_) => addr,
            };
            Target::Serve { addr, memory_limit }
        }
        Target::Save { path } => {
            let text = path.to_string_lossy();
            let safe: String = session
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                        c
                    } else {
                        '_'
                    }
                })
                .collect();
            if text.contains("{session}") {
                Target::Save {
                    path: text.replace("{session}", &safe).into(),
                }
            } else if nth == 0 {
                Target::Save { path }
            } else {
                Target::Save {
                    path: path.with_file_name(format!(
                        "{}-{safe}.rrd",
                        path.file_stem().unwrap_or_default().to_string_lossy()
                    )),
                }
            }
        }
        t => t,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_session_gets_its_own_share_of_a_server_wide_rerun_target() {
        use twill_rerun::Target;
        let serve = Target::Serve {
            addr: "127.0.0.1:9876".into(),
            memory_limit: "1GiB".into(),
        };
        assert_eq!(nth_target(serve.clone(), "demo", 0), serve);
        assert_eq!(
            nth_target(serve, "b", 2),
            Target::Serve {
                addr: "127.0.0.1:9878".into(),
                memory_limit: "1GiB".into()
            }
        );
        let save = Target::Save {
            path: "rec/twill.rrd".into(),
        };
        assert_eq!(nth_target(save.clone(), "demo", 0), save);
        assert_eq!(
            nth_target(save, "fit 2", 1),
            Target::Save {
                path: "rec/twill-fit_2.rrd".into()
            }
        );
        assert_eq!(
            nth_target(
                Target::Save {
                    path: "{session}.rrd".into()
                },
                "a/b",
                0
            ),
            Target::Save {
                path: "a_b.rrd".into()
            }
        );
    }
}
