//! The first stage of the tick: what connections sent, handled in order
//! (joins answered with `Welcome`, leaves announced, commands applied,
//! journaled and acked or refused).

use std::collections::HashMap;

use twill_proto::v1 as pb;

use super::*;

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
            Inbound::Command { client, msg, cmd } => {
                let shared = cmd.is_shared();
                let journaled = cmd.is_journaled();
                let tick = self.tick + 1;
                match self.apply(client, cmd) {
                    Ok(outcome) => {
                        self.ctx.metrics.commands_accepted.inc();
                        if journaled {
                            // Journaled before the ack: what a client was told
                            // happened survives a crash.
                            if let Some(store) = self.store.as_mut()
                                && let Err(e) = store.append(self.tick, client, &msg)
                            {
                                tracing::error!(session = %self.name, error = %e, "journal write failed");
                            }
                        }
                        let ack = pb::Ack {
                            seq: msg.seq,
                            tick,
                            outcome: outcome.clone(),
                        };
                        self.send_to(client, encode(pb::server_message::Body::Ack(ack)));
                        if shared {
                            let name = self
                                .clients
                                .get(&client)
                                .map_or_else(|| "server".to_owned(), |c| c.name.clone());
                            let ev = pb::Event {
                                client_id: client,
                                client_name: name,
                                tick,
                                what: Some(pb::event::What::Command(*msg)),
                                outcome,
                            };
                            self.broadcast(
                                Some(client),
                                encode(pb::server_message::Body::Event(ev)),
                            );
                        }
                    }
                    Err(e) => {
                        self.ctx.metrics.commands_rejected.inc();
                        self.send_to(
                            client,
                            encode(pb::server_message::Body::Error(e.to_proto(msg.seq))),
                        );
                    }
                }
            }
        }
    }
}
