//! Attaching and detaching a Rerun stream.

use twill_proto::v1 as pb;

use super::{Applied, outcome};
use crate::api::{self, ApiError, ApiResult, RerunAttach};
use crate::session::Session;

use pb::ErrorCode;

impl Session {
    pub(super) fn attach_rerun(&mut self, attach: RerunAttach) -> Applied {
        let target = self.rerun_target(&attach.target)?;
        let field = match attach.target {
            api::RerunWhere::Connect(_) => "attach_rerun.connect_url",
            api::RerunWhere::ServePort(_) => "attach_rerun.serve_port",
            api::RerunWhere::SaveFile(_) => "attach_rerun.save_file",
        };
        // Re-attaching to the stream's own port or file: the old one lets go
        // of it first. Otherwise the new one starts first, so a refusal
        // leaves the old one running.
        if self
            .rerun
            .as_ref()
            .is_some_and(|old| old.target() == &target)
        {
            self.set_rerun(None);
        }
        let stream = twill_rerun::Stream::start(target.clone(), &self.name, attach.options)
            .map_err(|e| ApiError::new(ErrorCode::FailedPrecondition, field, e.to_string()))?;
        // A recording is named by its place under the state directory:
        // clients learn nothing of the server's file system.
        let rerun = match (&attach.target, &target) {
            (api::RerunWhere::SaveFile(name), _) => format!("recordings/{}/{name}", self.name),
            (_, t) => t.viewer_url().unwrap_or_default(),
        };
        tracing::info!(session = %self.name, rerun = %target, "rerun stream attached");
        self.set_rerun(Some(stream));
        outcome(pb::Outcome {
            rerun,
            ..Default::default()
        })
    }

    pub(super) fn detach_rerun(&mut self) -> Applied {
        if self.rerun.is_none() {
            return Err(ApiError::new(
                ErrorCode::FailedPrecondition,
                "detach_rerun",
                "this session has no Rerun stream",
            ));
        }
        self.set_rerun(None);
        Ok(None)
    }
    /// Where an `AttachRerun` goes, under this server's configuration.
    fn rerun_target(&self, target: &api::RerunWhere) -> ApiResult<twill_rerun::Target> {
        let config = &self.ctx.config.rerun;
        Ok(match target {
            api::RerunWhere::Connect(url) => {
                if !config.allow_connect.iter().any(|a| a == "*" || a == url) {
                    return Err(ApiError::new(
                        ErrorCode::PermissionDenied,
                        "attach_rerun.connect_url",
                        format!(
                            "this server does not connect to {url:?}: it is not in rerun.allow_connect"
                        ),
                    ));
                }
                twill_rerun::Target::Connect { url: url.clone() }
            }
            api::RerunWhere::ServePort(port) if !config.allow_serve_ports.contains(port) => {
                return Err(ApiError::new(
                    ErrorCode::PermissionDenied,
                    "attach_rerun.serve_port",
                    format!(
                        "this server does not open port {port}: it is not in rerun.allow_serve_ports"
                    ),
                ));
            }
            api::RerunWhere::ServePort(port) => twill_rerun::Target::Serve {
                addr: std::net::SocketAddr::new(
                    config.bind.parse().unwrap_or([127, 0, 0, 1].into()),
                    *port,
                )
                .to_string(),
                memory_limit: config.memory_limit.clone(),
            },
            api::RerunWhere::SaveFile(name) => {
                let dir = self.ctx.config.state_dir.as_ref().ok_or_else(|| ApiError::new(ErrorCode::FailedPrecondition, "attach_rerun.save_file", "this server keeps no files (start it with --state-dir to record .rrd files)"))?;
                // Each session's recordings in a folder of its own.
                let folder = dir.join("recordings").join(&self.name);
                std::fs::create_dir_all(&folder).map_err(|e| {
                    ApiError::new(
                        ErrorCode::Internal,
                        "attach_rerun.save_file",
                        format!("the recordings folder could not be made: {e}"),
                    )
                })?;
                twill_rerun::Target::Save {
                    path: folder.join(name),
                }
            }
        })
    }
}
