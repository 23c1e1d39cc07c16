//! What passes between a client's connection task and its session: the
//! messages a connection sends in ([`Inbound`]) and the client's two queues
//! out, the ordered control queue and the frame queue that drops its oldest
//! frame when full.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use axum::body::Bytes;
use tokio::sync::{Notify, mpsc, watch};
use twill_proto::v1 as pb;

use crate::api::Command;

use super::*;

/// Something for a connection to write.
#[derive(Debug)]
pub enum Outgoing {
    Message(Bytes),
    /// Close the WebSocket with this code and reason (after a `Closing` message).
    Close(u16, String),
}

/// The sending end of a client's control queue, bounded by count and by
/// bytes; [`ControlTx::kill`] ends the connection at once (its queue
/// dropped unsent), which frees the client's slot.
#[derive(Clone)]
pub struct ControlTx {
    tx: mpsc::Sender<Outgoing>,
    queued: Arc<AtomicUsize>,
    max_bytes: usize,
    kill: Arc<watch::Sender<Option<String>>>,
}

/// The control queue is full (by count or by bytes) or its connection gone.
#[derive(Debug)]
pub struct Full;

impl ControlTx {
    pub fn try_send(&self, out: Outgoing) -> Result<(), Full> {
        if self.kill.borrow().is_some() {
            return Err(Full);
        }
        let n = match &out {
            Outgoing::Message(b) => b.len(),
            Outgoing::Close(..) => 0,
        };
        if self.queued.fetch_add(n, Ordering::SeqCst) + n > self.max_bytes {
            self.queued.fetch_sub(n, Ordering::SeqCst);
            return Err(Full);
        }
        self.tx.try_send(out).map_err(|_| {
            self.queued.fetch_sub(n, Ordering::SeqCst);
            Full
        })
    }

    /// Ends the connection now, for `reason` (its close frame's).
    pub fn kill(&self, reason: String) {
        self.kill.send_if_modified(|k| {
            let first = k.is_none();
            if first {
                *k = Some(reason);
            }
            first
        });
    }

    /// Bytes queued now.
    pub fn queued_bytes(&self) -> usize {
        self.queued.load(Ordering::SeqCst)
    }
}

/// The receiving end of a control queue, and the kill signal.
pub struct ControlRx {
    rx: mpsc::Receiver<Outgoing>,
    queued: Arc<AtomicUsize>,
    pub killed: watch::Receiver<Option<String>>,
}

impl ControlRx {
    pub async fn recv(&mut self) -> Option<Outgoing> {
        let out = self.rx.recv().await?;
        if let Outgoing::Message(b) = &out {
            self.queued.fetch_sub(b.len(), Ordering::SeqCst);
        }
        Some(out)
    }
}

/// A control queue of `count` messages and `max_bytes` bytes at most.
pub fn control_queue(count: usize, max_bytes: usize) -> (ControlTx, ControlRx) {
    let (tx, rx) = mpsc::channel(count);
    let queued = Arc::new(AtomicUsize::new(0));
    let (kill, killed) = watch::channel(None);
    (
        ControlTx {
            tx,
            queued: queued.clone(),
            max_bytes,
            kill: Arc::new(kill),
        },
        ControlRx { rx, queued, killed },
    )
}

pub(super) struct QueuedFrame {
    pub(super) fabric: u32,
    /// `Some(id)` for a keyframe.
    pub(super) key: Option<u64>,
    /// `Some(id)` for a geometry frame carrying topology `id`.
    pub(super) topology: Option<u64>,
    pub(super) bytes: Bytes,
}

/// A client's frame queue: bounded, dropping the oldest frame when full.
pub struct FrameQueue {
    pub(super) inner: Mutex<VecDeque<QueuedFrame>>,
    pub(super) cap: usize,
    pub notify: Notify,
}

impl FrameQueue {
    pub(super) fn new(cap: usize) -> FrameQueue {
        FrameQueue {
            inner: Mutex::new(VecDeque::with_capacity(cap)),
            cap: cap.max(1),
            notify: Notify::new(),
        }
    }

    /// Queues a frame; returns the frame it pushed out, if the queue was full.
    pub(super) fn push(&self, frame: QueuedFrame) -> Option<QueuedFrame> {
        let mut q = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        let dropped = if q.len() >= self.cap {
            q.pop_front()
        } else {
            None
        };
        q.push_back(frame);
        drop(q);
        self.notify.notify_one();
        dropped
    }

    /// The oldest queued frame.
    pub fn pop(&self) -> Option<Bytes> {
        self.inner
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .pop_front()
            .map(|f| f.bytes)
    }
}

/// The connection's ends of a client's queues.
pub struct ClientLink {
    pub id: ClientId,
    /// For the connection's own answers (refusals of what never reached the
    /// session), ordered with the session's.
    pub control_tx: ControlTx,
    pub control: ControlRx,
    pub frames: Arc<FrameQueue>,
}

/// What connections send a session.
pub enum Inbound {
    Join {
        id: ClientId,
        name: String,
        role: pb::Role,
        control: ControlTx,
        frames: Arc<FrameQueue>,
    },
    Leave {
        id: ClientId,
    },
    Command {
        client: ClientId,
        msg: Box<pb::ClientMessage>,
        cmd: Command,
        /// Its size on the wire, counted against `limits.inbox_bytes`
        /// until the session takes it.
        bytes: usize,
        /// Where its Ack or Error goes, when not to a joined client (an
        /// HTTP request's).
        reply: Option<Reply>,
    },
}

/// The answer to one command sent over HTTP: its Ack or Error.
pub type Reply = tokio::sync::oneshot::Sender<pb::server_message::Body>;
