//! What passes between a client's connection task and its session: the
//! messages a connection sends in ([`Inbound`]) and the client's two queues
//! out, the ordered control queue and the frame queue that drops its oldest
//! frame when full.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use axum::body::Bytes;
use tokio::sync::{Notify, mpsc};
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
    pub control_tx: mpsc::Sender<Outgoing>,
    pub control: mpsc::Receiver<Outgoing>,
    pub frames: Arc<FrameQueue>,
}

/// What connections send a session.
pub enum Inbound {
    Join {
        id: ClientId,
        name: String,
        role: pb::Role,
        control: mpsc::Sender<Outgoing>,
        frames: Arc<FrameQueue>,
    },
    Leave {
        id: ClientId,
    },
    Command {
        client: ClientId,
        msg: Box<pb::ClientMessage>,
        cmd: Command,
    },
}
