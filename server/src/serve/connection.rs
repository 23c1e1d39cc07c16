//! One client's connection: the reader (size, rate limit, decode,
//! validate, role; refusals answered here) and the writer (control first,
//! then frames).

use std::sync::Arc;
use std::time::Duration;

use anyhow::Result;
use axum::extract::ws::{CloseFrame, Message, WebSocket};
use futures_util::{SinkExt, StreamExt};
use twill_proto::v1 as pb;

use crate::api::{self, ApiError};
use crate::session::{ClientLink, ControlRx, ControlTx, Outgoing, ServerCtx, SessionHandle};

use pb::ErrorCode;

use super::*;

fn error_bytes(e: &ApiError, seq: u32) -> axum::body::Bytes {
    api::encode(pb::server_message::Body::Error(e.to_proto(seq)))
}

/// How the reader goes on after a message.
enum Flow {
    Next,
    /// Stop reading (the client closed, or its control queue is full).
    Stop,
    /// Stop reading, and give the client a moment before closing: the
    /// unread rest of an oversized message sits in the socket, and closing
    /// at once would reset the connection before it reads our close frame.
    StopAndLinger,
}

/// The reading half of a connection: limits, decoding, validation and the
/// role check, with refusals answered on the client's control queue.
struct Reader {
    ctx: Arc<ServerCtx>,
    session: Arc<SessionHandle>,
    id: u32,
    role: pb::Role,
    control_tx: ControlTx,
    /// This connection's, and its address's (shared across reconnects).
    bucket: crate::bucket::Bucket,
    shared: super::rate::Shared,
    /// Refused messages since the last accepted one.
    refusals: u32,
}

/// Messages larger than this are validated off the async runtime (a WIF
/// draft or an ASCII weave is parsed there).
const HEAVY_MESSAGE_BYTES: usize = 16 << 10;

pub(super) async fn connection(
    socket: WebSocket,
    app: Arc<App>,
    session: Arc<SessionHandle>,
    role: pb::Role,
    name: String,
    peer: std::net::IpAddr,
) {
    let (mut sink, mut stream) = socket.split();
    let link = match session.join(name, role) {
        Ok(l) => l,
        Err(e) => {
            let _ = sink.send(Message::Binary(error_bytes(&e, 0))).await;
            let _ = sink
                .send(Message::Close(Some(CloseFrame {
                    code: 1013,
                    reason: e.message.into(),
                })))
                .await;
            return;
        }
    };
    let ClientLink {
        id,
        control_tx,
        control,
        frames,
    } = link;
    let ctx = app.ctx.clone();
    let mut killed = control.killed.clone();
    let writer = tokio::spawn(write_loop(sink, control, frames, ctx.clone()));
    let limits = &ctx.config.limits;
    let idle = Duration::from_secs_f32(limits.idle_timeout_s);
    let mut reader = Reader {
        bucket: crate::bucket::Bucket::new(
            limits.commands_per_second as f64,
            limits.command_burst as f64,
        ),
        shared: app.rates.bucket(
            &session.name,
            role,
            peer,
            super::rate::ADDRESS_SHARE * limits.commands_per_second as f64,
            super::rate::ADDRESS_SHARE * limits.command_burst as f64,
        ),
        ctx: ctx.clone(),
        session: session.clone(),
        id,
        role,
        control_tx,
        refusals: 0,
    };
    let mut linger = false;
    loop {
        let next = tokio::select! {
            biased;
            // Killed (too slow): the writer closes; nothing more is read.
            _ = killed.changed() => break,
            next = tokio::time::timeout(idle, stream.next()) => next,
        };
        let msg = match next {
            Ok(Some(msg)) => msg,
            Ok(None) => break,
            Err(_) => {
                ctx.metrics.clients_idle.inc();
                reader.control_tx.kill(format!(
                    "idle: no message or pong for {} s (limits.idle_timeout_s)",
                    limits.idle_timeout_s
                ));
                break;
            }
        };
        match reader.on_message(msg).await {
            Flow::Next => {}
            Flow::Stop => break,
            Flow::StopAndLinger => {
                linger = true;
                break;
            }
        }
    }
    session.leave(id);
    drop(reader);
    // The writer ends once the session drops its sender (on leave) or after
    // writing a close.
    let _ = tokio::time::timeout(WRITE_TIMEOUT, writer).await;
    if linger {
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    drop(stream);
}

impl Reader {
    /// One WebSocket message: a binary one goes on to [`Reader::on_bytes`].
    async fn on_message(&mut self, msg: Result<Message, axum::Error>) -> Flow {
        match msg {
            Ok(Message::Binary(b)) => self.on_bytes(b).await,
            Ok(Message::Text(_)) => self.refuse(
                ApiError::new(
                    ErrorCode::Malformed,
                    "",
                    "text frames are not part of the API: send binary twill.v1.ClientMessage frames",
                ),
                0,
            ),
            Ok(Message::Close(_)) => Flow::Stop,
            Ok(_) => Flow::Next,
            Err(e) => {
                // Past the transport's hard size cap, or a broken frame.
                let reason = format!("unreadable WebSocket message: {e}");
                let _ = self.control_tx.try_send(Outgoing::Message(error_bytes(
                    &ApiError::new(ErrorCode::TooLarge, "", reason.clone()),
                    0,
                )));
                let _ = self
                    .control_tx
                    .try_send(Outgoing::Close(1009, truncate(&reason, 120)));
                Flow::StopAndLinger
            }
        }
    }

    /// A binary message: the refusal limit, the size limit, the rate limit,
    /// then decoding, the role (before any costly parsing), validation (off
    /// the runtime for a large message) and the session's inbox.
    async fn on_bytes(&mut self, bytes: axum::body::Bytes) -> Flow {
        let limits = &self.ctx.config.limits;
        if self.refusals >= limits.max_refusals_in_a_row {
            let reason = format!("{} refused messages in a row", self.refusals);
            let closing = api::encode(pb::server_message::Body::Closing(pb::Closing {
                reason: reason.clone(),
            }));
            let _ = self.control_tx.try_send(Outgoing::Message(closing));
            let _ = self.control_tx.try_send(Outgoing::Close(1008, reason));
            return Flow::Stop;
        }
        if bytes.len() > limits.max_message_bytes as usize {
            let e = ApiError::new(
                ErrorCode::TooLarge,
                "",
                format!(
                    "message of {} bytes is over the limit of {}",
                    bytes.len(),
                    limits.max_message_bytes
                ),
            );
            return self.refuse(e, 0);
        }
        if !(self.bucket.take() && self.shared.lock().unwrap_or_else(|e| e.into_inner()).take()) {
            let seq = api::decode(&bytes).map(|m| m.seq).unwrap_or(0);
            let e = ApiError::new(
                ErrorCode::RateLimited,
                "",
                format!(
                    "over {} commands per second (burst {}); command dropped",
                    limits.commands_per_second, limits.command_burst
                ),
            );
            return self.refuse(e, seq);
        }
        let msg = match api::decode(&bytes) {
            Ok(m) => m,
            Err(e) => return self.refuse(e, 0),
        };
        let seq = msg.seq;
        if self.role != pb::Role::Editor && !api::viewer_may_send(&msg) {
            let e = ApiError::new(
                ErrorCode::PermissionDenied,
                "",
                "this client joined with the viewer token: it may only subscribe and set its camera",
            );
            return self.refuse(e, seq);
        }
        // A body is read and gridded under one of the server's permits
        // (seconds of a core, whatever the message's size).
        let permit = if matches!(msg.command, Some(pb::client_message::Command::AddBody(_))) {
            match self.ctx.body_builds.clone().try_acquire_owned() {
                Ok(p) => Some(p),
                Err(_) => {
                    let e = ApiError::new(
                        ErrorCode::RateLimited,
                        "add_body",
                        format!(
                            "{} bodies are being read on this server now; send it again shortly",
                            crate::context::BODY_BUILDS
                        ),
                    );
                    return self.refuse(e, seq);
                }
            }
        } else {
            None
        };
        let (msg, checked) = if bytes.len() > HEAVY_MESSAGE_BYTES || permit.is_some() {
            match tokio::task::spawn_blocking(move || {
                let checked = api::validate(&msg);
                drop(permit);
                (msg, checked)
            })
            .await
            {
                Ok(done) => done,
                Err(_) => {
                    let e = ApiError::new(ErrorCode::Internal, "", "validation failed");
                    return self.refuse(e, seq);
                }
            }
        } else {
            let checked = api::validate(&msg);
            (msg, checked)
        };
        let cmd = match checked {
            Ok(cmd) => cmd,
            Err(e) => return self.refuse(e, seq),
        };
        match self.session.command(self.id, msg, cmd, bytes.len()) {
            Ok(()) => {
                self.refusals = 0;
                Flow::Next
            }
            Err(e) => self.refuse(e, seq),
        }
    }

    /// Answers a refused message; stops when the control queue is full.
    fn refuse(&mut self, e: ApiError, seq: u32) -> Flow {
        self.ctx.metrics.commands_rejected.inc();
        self.refusals += 1;
        match self
            .control_tx
            .try_send(Outgoing::Message(error_bytes(&e, seq)))
        {
            Ok(()) => Flow::Next,
            Err(_) => Flow::Stop,
        }
    }
}

fn truncate(s: &str, max: usize) -> String {
    s.chars().take(max).collect()
}

/// The writing half: the control queue first, then frames, and a ping
/// every third of the idle timeout; a killed queue closes at once.
async fn write_loop(
    mut sink: futures_util::stream::SplitSink<WebSocket, Message>,
    mut control: ControlRx,
    frames: Arc<crate::session::FrameQueue>,
    ctx: Arc<ServerCtx>,
) {
    let m = &ctx.metrics;
    let mut killed = control.killed.clone();
    let mut ping = tokio::time::interval(Duration::from_secs_f32(
        ctx.config.limits.idle_timeout_s / 3.0,
    ));
    ping.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    ping.tick().await;
    // The kill signal's sender goes when the session and the reader both
    // have: that is not a kill, and what they queued (a `Closing` with its
    // reason) is still to be written.
    let mut kill_live = true;
    loop {
        tokio::select! {
            biased;
            changed = killed.changed(), if kill_live => {
                if changed.is_err() {
                    kill_live = false;
                    continue;
                }
                let reason = killed.borrow().clone().unwrap_or_default();
                let closing = api::encode(pb::server_message::Body::Closing(pb::Closing {
                    reason: reason.clone(),
                }));
                let quick = Duration::from_secs(1);
                let _ = tokio::time::timeout(quick, sink.send(Message::Binary(closing))).await;
                let close = Message::Close(Some(CloseFrame { code: 1008, reason: truncate(&reason, 120).into() }));
                let _ = tokio::time::timeout(quick, sink.send(close)).await;
                return;
            }
            out = control.recv() => match out {
                Some(Outgoing::Message(b)) => {
                    let n = b.len();
                    if !matches!(tokio::time::timeout(WRITE_TIMEOUT, sink.send(Message::Binary(b))).await, Ok(Ok(()))) {
                        return;
                    }
                    m.bytes_out.inc_by(n as u64);
                }
                Some(Outgoing::Close(code, reason)) => {
                    let _ = tokio::time::timeout(WRITE_TIMEOUT, sink.send(Message::Close(Some(CloseFrame { code, reason: reason.into() })))).await;
                    return;
                }
                None => {
                    let _ = sink.close().await;
                    return;
                }
            },
            _ = frames.notify.notified() => {
                while let Some(b) = frames.pop() {
                    let n = b.len();
                    if !matches!(tokio::time::timeout(WRITE_TIMEOUT, sink.send(Message::Binary(b))).await, Ok(Ok(()))) {
                        return;
                    }
                    m.frames_sent.inc();
                    m.bytes_out.inc_by(n as u64);
                }
            }
            _ = ping.tick() => {
                if !matches!(tokio::time::timeout(WRITE_TIMEOUT, sink.send(Message::Ping(Default::default()))).await, Ok(Ok(()))) {
                    return;
                }
            }
        }
    }
}
