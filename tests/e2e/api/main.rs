//! The API end to end: the real server on 127.0.0.1:0, real WebSocket
//! clients, every command's ack and effect, events, late join, roles, the
//! handshake, and bad input. One test binary; a file per concern:
//! `fabrics.rs`, `panels.rs`, `garments.rs`, `scene.rs`, `clients.rs`, `bad_input.rs`, `streams.rs`, `fuzz.rs`.

mod bad_input;
mod clients;
mod fabrics;
mod fuzz;
mod garments;
mod panels;
mod scene;
mod streams;

use std::time::Duration;

use anyhow::{Result, bail};
use twill_client::{Body, Client, Command, cmd};
use twill_proto::v1 as pb;
use twill_proto::v1::ErrorCode;

/// Runs a test body with a deadline, so a hang fails instead of stalling CI.
async fn within<F: std::future::Future<Output = Result<()>>>(secs: u64, f: F) -> Result<()> {
    match tokio::time::timeout(Duration::from_secs(secs), f).await {
        Ok(r) => r,
        Err(_) => bail!("test timed out after {secs} s"),
    }
}

const M: u32 = 24;

/// A 24×24 hanging cotton curtain, 1 cm weave points, top edge pinned, its
/// top-left corner at (0, 1.5, 0): weave point (s, t) rests at
/// (s·0.01, 1.5 − t·0.01, 0).
fn curtain() -> Command {
    Command::CreateFabric(pb::CreateFabric {
        name: "curtain".into(),
        preset: "cotton-plain".into(),
        spacing_m: 0.01,
        ..cmd::hanging(M, [0.0, 1.5, 0.0])
    })
}

fn calm() -> Command {
    Command::SetWind(pb::SetWind {
        wind: Some(pb::Wind::default()),
    })
}

fn code(e: &pb::Error) -> ErrorCode {
    ErrorCode::try_from(e.code).unwrap_or(ErrorCode::Unspecified)
}

/// The ticks of the frames of `fabric` that arrive within `span`.
async fn frame_ticks(c: &mut Client, fabric: u32, span: Duration) -> Result<Vec<u64>> {
    let end = tokio::time::Instant::now() + span;
    let mut ticks = Vec::new();
    while let Ok(m) = tokio::time::timeout_at(end, c.next()).await {
        if let Some(Body::Frame(f)) = m?.body
            && f.fabric_id == fabric
        {
            ticks.push(f.tick);
        }
    }
    Ok(ticks)
}

/// The error answering `seq`, failing on an ack.
async fn refused(c: &mut Client, command: Command) -> Result<pb::Error> {
    match c.request(command).await? {
        Ok(a) => bail!("expected a refusal, got {a:?}"),
        Err(e) => Ok(e),
    }
}
