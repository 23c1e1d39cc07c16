//! Saved sessions: a snapshot plus a journal of the edits accepted since.
//!
//! `STATE_DIR/{session}/snapshot.bin` holds the whole session (postcard):
//! scene, clock, tokens, and every fabric's bit-exact `FabricState`.
//! `STATE_DIR/{session}/journal.bin` holds every accepted edit since that
//! snapshot, written before its ack is sent: `u32` length, then the session
//! tick it was applied at (`u64`), the author's client id (`u32`) and the
//! `twill.v1.ClientMessage` bytes, all little-endian. The solver is
//! deterministic, so the snapshot, stepped to each record's tick with the
//! record applied, is the session as the clients were told it was: nothing
//! acknowledged is lost when the process dies. (A journal record reaches the
//! OS before its ack; snapshots are fsynced. A power cut can lose the edits
//! since the last fsync.)

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};

use prost::Message;
use serde::{Deserialize, Serialize};
use twill_proto::v1 as pb;
use twill_sim::{Collider, Edge, FabricState, SimParams, Wind};

pub const SNAPSHOT_VERSION: u32 = 1;

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FabricSnapshot {
    pub id: u32,
    pub name: String,
    pub preset: String,
    pub pin_edge: Option<Edge>,
    pub state: FabricState,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SessionSnapshot {
    pub version: u32,
    pub name: String,
    pub viewer_token: String,
    pub editor_token: String,
    pub tick: u64,
    pub params: SimParams,
    pub paused: bool,
    pub steps_pending: u32,
    pub wind: Wind,
    pub colliders: Vec<(u32, Collider)>,
    pub next_collider: u32,
    pub fabrics: Vec<FabricSnapshot>,
    pub next_fabric: u32,
}

/// One journaled edit.
#[derive(Clone, Debug, PartialEq)]
pub struct Record {
    pub tick: u64,
    pub client: u32,
    pub msg: pb::ClientMessage,
}

/// A session's directory.
pub struct Store {
    dir: PathBuf,
    journal: File,
}

impl Store {
    fn snapshot_path(dir: &Path) -> PathBuf {
        dir.join("snapshot.bin")
    }

    fn journal_path(dir: &Path) -> PathBuf {
        dir.join("journal.bin")
    }

    /// Opens (creating) `root/session`.
    pub fn open(root: &Path, session: &str) -> io::Result<Store> {
        let dir = root.join(session);
        std::fs::create_dir_all(&dir)?;
        let journal = OpenOptions::new()
            .create(true)
            .append(true)
            .open(Self::journal_path(&dir))?;
        Ok(Store { dir, journal })
    }

    /// Whether `root/session` holds a saved session.
    pub fn exists(root: &Path, session: &str) -> bool {
        Self::snapshot_path(&root.join(session)).is_file()
    }

    /// The saved snapshot and the journal after it. A torn last record (the
    /// process died while writing it) is dropped: it was never acked.
    pub fn load(&self) -> io::Result<Option<(SessionSnapshot, Vec<Record>)>> {
        let path = Self::snapshot_path(&self.dir);
        if !path.is_file() {
            return Ok(None);
        }
        let bytes = std::fs::read(&path)?;
        let snap: SessionSnapshot = postcard::from_bytes(&bytes).map_err(|e| {
            io::Error::new(
                io::ErrorKind::InvalidData,
                format!("{}: {e}", path.display()),
            )
        })?;
        if snap.version != SNAPSHOT_VERSION {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!(
                    "{}: version {} (this build reads {SNAPSHOT_VERSION})",
                    path.display(),
                    snap.version
                ),
            ));
        }
        let mut raw = Vec::new();
        File::open(Self::journal_path(&self.dir))?.read_to_end(&mut raw)?;
        let mut records = Vec::new();
        let mut at = 0usize;
        while at + 4 <= raw.len() {
            let len = u32::from_le_bytes(raw[at..at + 4].try_into().expect("4 bytes")) as usize;
            let Some(body) = raw.get(at + 4..at + 4 + len) else {
                break;
            };
            if len < 12 {
                break;
            }
            let tick = u64::from_le_bytes(body[..8].try_into().expect("8 bytes"));
            let client = u32::from_le_bytes(body[8..12].try_into().expect("4 bytes"));
            let Ok(msg) = pb::ClientMessage::decode(&body[12..]) else {
                break;
            };
            records.push(Record { tick, client, msg });
            at += 4 + len;
        }
        Ok(Some((snap, records)))
    }

    /// Appends an accepted edit; it has reached the OS when this returns.
    pub fn append(&mut self, tick: u64, client: u32, msg: &pb::ClientMessage) -> io::Result<()> {
        let body = msg.encode_to_vec();
        let mut rec = Vec::with_capacity(16 + body.len());
        rec.extend_from_slice(&((12 + body.len()) as u32).to_le_bytes());
        rec.extend_from_slice(&tick.to_le_bytes());
        rec.extend_from_slice(&client.to_le_bytes());
        rec.extend_from_slice(&body);
        self.journal.write_all(&rec)
    }

    /// Writes a snapshot (to a temporary file, fsynced, renamed into place)
    /// and empties the journal it supersedes.
    pub fn snapshot(&mut self, snap: &SessionSnapshot) -> io::Result<()> {
        let bytes = postcard::to_allocvec(snap).map_err(|e| io::Error::other(e.to_string()))?;
        let tmp = self.dir.join("snapshot.bin.tmp");
        let mut f = File::create(&tmp)?;
        f.write_all(&bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, Self::snapshot_path(&self.dir))?;
        self.journal.set_len(0)?;
        self.journal.sync_all()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn journal_round_trips_and_a_torn_tail_is_dropped() {
        let root = std::env::temp_dir().join(format!("twill-store-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let mut store = Store::open(&root, "s").unwrap();
        let snap = SessionSnapshot {
            version: SNAPSHOT_VERSION,
            name: "s".into(),
            viewer_token: "v".into(),
            editor_token: "e".into(),
            tick: 7,
            params: SimParams::default(),
            paused: false,
            steps_pending: 0,
            wind: Wind::default(),
            colliders: vec![],
            next_collider: 1,
            fabrics: vec![],
            next_fabric: 1,
        };
        store.snapshot(&snap).unwrap();
        let msg = pb::ClientMessage {
            seq: 3,
            command: Some(pb::client_message::Command::Pause(pb::Pause {})),
        };
        store.append(9, 2, &msg).unwrap();
        store.append(11, 2, &msg).unwrap();
        // A record cut short by a crash.
        store.journal.write_all(&[40, 0, 0, 0, 1, 2]).unwrap();
        let (back, records) = store.load().unwrap().unwrap();
        assert_eq!(back.tick, 7);
        assert_eq!(
            records,
            vec![
                Record {
                    tick: 9,
                    client: 2,
                    msg: msg.clone()
                },
                Record {
                    tick: 11,
                    client: 2,
                    msg
                }
            ]
        );
        store.snapshot(&back).unwrap();
        assert!(
            store.load().unwrap().unwrap().1.is_empty(),
            "a snapshot empties the journal"
        );
    }
}
