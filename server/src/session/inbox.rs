//! The first stage of the tick: what connections sent, handled in order
//! (joins answered with `Welcome`, leaves announced, commands applied,
//! journaled and acked or refused).

use std::collections::HashMap;

use twill_proto::v1 as pb;

use crate::api::{self, ApiError, ApiResult, Command};
use pb::ErrorCode;

use super::*;

/// Who hears how a command went.
struct Answer {
    client: ClientId,
    reply: Option<Reply>,
}

impl Session {
    pub(super) fn handle(&mut self, m: Inbound) {
        match m {
            Inbound::Join {
                id,
                name,
                role,
                control,
                frames,
            } => {
                let client = Client {
                    name,
                    role,
                    control,
                    frames,
                    sub: None,
                    base: HashMap::new(),
                    camera: None,
                    dead: false,
                };
                let info = client.info(id);
                self.clients.insert(id, client);
                let welcome = self.welcome(id, role);
                self.send_to(id, encode(pb::server_message::Body::Welcome(welcome)));
                let ev = pb::Event {
                    client_id: id,
                    client_name: info.name.clone(),
                    tick: self.tick,
                    what: Some(pb::event::What::Joined(info)),
                    outcome: None,
                };
                self.broadcast(Some(id), encode(pb::server_message::Body::Event(ev)));
            }
            Inbound::Leave { id } => {
                if let Some(c) = self.clients.remove(&id) {
                    self.announce_left(id, c);
                }
            }
            Inbound::Command {
                client,
                msg,
                cmd,
                bytes,
                reply,
            } => {
                self.inbox
                    .fetch_sub(bytes, std::sync::atomic::Ordering::SeqCst);
                let mut answer = Answer { client, reply };
                self.command(&mut answer, msg, cmd)
            }
        }
    }

    /// One command: journaled (written and synced) before it is applied,
    /// so an ack means saved; a command whose record cannot be written is
    /// refused and nothing of it happens.
    fn command(&mut self, to: &mut Answer, msg: Box<pb::ClientMessage>, cmd: Command) {
        let client = to.client;
        let shared = cmd.is_shared();
        let warnings = cmd.warnings();
        let journaled = cmd.is_journaled() && self.store.is_some();
        let tick = self.tick + 1;
        // Rate-limited by cost before anything is written: a replay never
        // meets this (it applies what was accepted).
        if let Command::Cut { fabric, .. } = &cmd
            && let Err(e) = self.spend_on_cut(*fabric)
        {
            self.refuse(to, msg.seq, &e);
            return;
        }
        if journaled && let Err(e) = self.journal(client, &msg) {
            self.refuse(to, msg.seq, &e);
            return;
        }
        let applied = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            if client != SERVER_CLIENT {
                crate::fault::panic_at("apply");
            }
            self.apply(client, cmd)
        }));
        let applied = match applied {
            Ok(a) => a,
            Err(panic) => {
                // Marked refused, so the restore replays around it; the
                // session stops (what the panic left is not trusted).
                if journaled {
                    self.journal_refusal(client);
                }
                let e = ApiError::new(
                    ErrorCode::Internal,
                    "",
                    format!(
                        "the command failed inside the server ({}); nothing of it was kept",
                        failure::panic_message(&*panic)
                    ),
                );
                self.refuse(to, msg.seq, &e);
                std::panic::resume_unwind(panic);
            }
        };
        match applied {
            Ok(outcome) => {
                self.ctx.metrics.commands_accepted.inc();
                let ack = pb::Ack {
                    seq: msg.seq,
                    tick,
                    outcome: outcome.clone(),
                    warnings,
                };
                self.answer(to, pb::server_message::Body::Ack(ack));
                if shared {
                    let name = self
                        .clients
                        .get(&client)
                        .map_or_else(|| "server".to_owned(), |c| c.name.clone());
                    let ev = pb::Event {
                        client_id: client,
                        client_name: name,
                        tick,
                        what: Some(pb::event::What::Command(api::without_body_data(*msg))),
                        outcome,
                    };
                    self.broadcast(Some(client), encode(pb::server_message::Body::Event(ev)));
                }
            }
            Err(e) => {
                if journaled {
                    self.journal_refusal(client);
                }
                self.refuse(to, msg.seq, &e);
            }
        }
    }

    /// A command refused: counted, and the sender told why.
    fn refuse(&mut self, to: &mut Answer, seq: u32, e: &ApiError) {
        self.ctx.metrics.commands_rejected.inc();
        self.answer(to, pb::server_message::Body::Error(e.to_proto(seq)));
    }

    /// A command's Ack or Error, to its HTTP request or its client.
    fn answer(&mut self, to: &mut Answer, body: pb::server_message::Body) {
        match to.reply.take() {
            // The request may have gone (its client hung up): moot.
            Some(reply) => drop(reply.send(body)),
            None => self.send_to(to.client, encode(body)),
        }
    }

    /// Writes a command's record ahead of applying it.
    fn journal(&mut self, client: ClientId, msg: &pb::ClientMessage) -> ApiResult<()> {
        let Some(store) = self.store.as_mut() else {
            return Ok(());
        };
        store.append(self.tick, client, msg).map_err(|e| {
            tracing::error!(session = %self.name, error = %e, "journal write failed: edit refused");
            self.ctx.metrics.journal_failures.inc();
            ApiError::new(
                ErrorCode::Internal,
                "",
                format!("the edit could not be saved ({e}), so it was not applied"),
            )
        })
    }

    /// Marks the journaled command before as refused, so that a replay,
    /// which might find room where the original did not (the server's
    /// particle budget), refuses it too. If even that cannot be written,
    /// a snapshot (which supersedes the journal) is the way out.
    fn journal_refusal(&mut self, client: ClientId) {
        let Some(store) = self.store.as_mut() else {
            return;
        };
        if let Err(e) = store.refused(self.tick, client) {
            tracing::error!(session = %self.name, error = %e, "journal: the refusal mark did not write; saving a snapshot");
            self.ctx.metrics.journal_failures.inc();
            self.save();
        }
    }
}
