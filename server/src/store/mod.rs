//! Saved sessions: a snapshot plus a write-ahead journal of the edits since.
//!
//! `STATE_DIR/{session}/snapshot.bin` holds the whole session (postcard:
//! scene, clock, tokens, and every fabric's bit-exact `FabricState`),
//! followed by a trailer: the snapshot's generation (`u64`), a CRC-32 of
//! everything before it (`u32`) and the tag `TWS2`. (A file without the tag
//! is a snapshot of an earlier build: generation 0, no checksum.)
//!
//! `STATE_DIR/{session}/journal.bin` starts with the tag `TWJRNL02`, then
//! one record per journaled command: its length (`u32`), a CRC-32 of its
//! body (`u32`), and the body: the kind (`u8`: 0 an edit, 1 "the edit
//! before was refused"), the generation of the snapshot it follows
//! (`u64`), the session tick it was applied at (`u64`), the author's client
//! id (`u32`) and the `twill.v1.ClientMessage` bytes; all little-endian.
//!
//! The rules that make an ack mean "saved":
//! - a command's record is written and `fdatasync`ed *before* the command
//!   is applied; if the write fails, the command is refused and nothing of
//!   it happens (a command the session then refuses gets a second record
//!   saying so, so a replay refuses it too whatever else has changed);
//! - on restore, records are read up to the first one that is short or
//!   fails its checksum, and the file is cut there before anything is
//!   appended (a torn tail is the normal trace of a crash; anything after
//!   a bad record is also copied aside, as `journal.bin.corrupt-…`);
//! - only records of the snapshot's generation are replayed: a crash
//!   between a snapshot's rename and the journal's truncation leaves
//!   records the snapshot already holds, of the generation before;
//! - a snapshot goes to a temporary file of its own writer, is fsynced,
//!   renamed into place, and the directory is fsynced;
//! - a snapshot that does not read is renamed aside
//!   (`snapshot.bin.corrupt-…`, with its journal): the session starts
//!   empty instead of the server not starting.
//!
//! One instance owns a session's directory at a time: `owner.lock` is held
//! under an exclusive `flock` for as long as the session runs (the kernel
//! lets go when the process dies, `kill -9` included), and says who holds
//! it and the how-many-th owner that is (its epoch). A second instance
//! cannot open the store, so it neither restores nor writes the session.
//! `access` holds the session's two tokens, so that an instance can check
//! a client's token before it restores anything. Every file is 0600.
//!
//! The solver is deterministic, so the snapshot, stepped to each record's
//! tick with the record applied, is the session as the clients were told it
//! was: nothing acknowledged is lost when the process dies.

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Seek, SeekFrom, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use prost::Message;
use serde::{Deserialize, Serialize};
use twill_proto::v1 as pb;
use twill_sim::{Collider, Edge, FabricState, Shape, SimParams, Wind};

pub const SNAPSHOT_VERSION: u32 = 7;

const SNAPSHOT_TAG: &[u8; 4] = b"TWS2";
const JOURNAL_TAG: &[u8; 8] = b"TWJRNL02";
/// Kind, generation, tick, client.
const BODY_HEAD: usize = 1 + 8 + 8 + 4;
const KIND_EDIT: u8 = 0;
const KIND_REFUSED: u8 = 1;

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
    /// Colliders moved since the last tick: the shape each had when it
    /// ended (format 3 on).
    pub moved_from: Vec<(u32, Shape)>,
    /// The bodies colliders may name that none stands as now (those are
    /// saved with their colliders), format 3 on; each rebuilds its distance
    /// grid on load.
    pub bodies: Vec<std::sync::Arc<twill_sim::Body>>,
    /// Each fabric's contact, where it is on (format 4 on).
    pub contact: Vec<(u32, twill_sim::Contact)>,
    /// Posed body colliders' vertices by collider id, those posed since
    /// the last tick's tick-start vertices, and the bodies' skins by body
    /// name (format 5 on).
    pub poses: Vec<(u32, Vec<glam::Vec3>)>,
    pub posed_from: Vec<(u32, Vec<glam::Vec3>)>,
    pub skins: Vec<(String, twill_sim::body::Skin)>,
}

/// One journaled edit.
#[derive(Clone, Debug, PartialEq)]
pub struct Record {
    pub tick: u64,
    pub client: u32,
    pub msg: pb::ClientMessage,
}

/// What a session's directory held.
#[derive(Debug, Default)]
pub struct Loaded {
    /// The snapshot and the edits after it; `None` for a new session (or
    /// one whose snapshot did not read and was set aside).
    pub saved: Option<(SessionSnapshot, Vec<Record>)>,
    /// Files renamed aside because they did not read, and why.
    pub quarantined: Vec<(PathBuf, String)>,
    /// Bytes cut from the journal's end (a torn last record).
    pub cut_bytes: u64,
    /// The journal was in an earlier build's format: the caller snapshots
    /// at once, so that new records are never appended to it.
    pub legacy_journal: bool,
}

/// A session's directory, owned by this process while the value lives.
pub struct Store {
    dir: PathBuf,
    /// Held under `flock` (released on drop, or by the kernel on death).
    _owner: File,
    /// The tokens last written to `access`.
    access: Option<(String, String)>,
    journal: File,
    /// Bytes of the journal that hold whole, checked records.
    journal_len: u64,
    generation: u64,
}

/// Names each writer's temporary snapshot apart from any other's.
static TEMP_FILES: AtomicU64 = AtomicU64::new(0);

impl Store {
    fn snapshot_path(dir: &Path) -> PathBuf {
        dir.join("snapshot.bin")
    }

    fn journal_path(dir: &Path) -> PathBuf {
        dir.join("journal.bin")
    }

    /// Opens (creating) `root/session` and takes its ownership for
    /// `instance`; `ErrorKind::WouldBlock` if another process owns it.
    pub fn open(root: &Path, session: &str, instance: &str) -> io::Result<Store> {
        let dir = root.join(session);
        std::fs::create_dir_all(&dir)?;
        let owner = take_ownership(&dir, session, instance)?;
        let journal = private()
            .create(true)
            .read(true)
            .append(true)
            .open(Self::journal_path(&dir))?;
        let journal_len = journal.metadata()?.len();
        Ok(Store {
            dir,
            _owner: owner,
            access: None,
            journal,
            journal_len,
            generation: 0,
        })
    }

    /// The (viewer, editor) tokens of a saved session, read without taking
    /// it (from `access`, or from the snapshot of an earlier build);
    /// `None` if there is none.
    pub fn tokens(root: &Path, session: &str) -> io::Result<Option<(String, String)>> {
        let dir = root.join(session);
        match std::fs::read_to_string(dir.join("access")) {
            Ok(text) => {
                let mut lines = text.lines();
                if let (Some(v), Some(e)) = (lines.next(), lines.next()) {
                    return Ok(Some((v.to_owned(), e.to_owned())));
                }
            }
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
        let path = Self::snapshot_path(&dir);
        if !path.is_file() {
            return Ok(None);
        }
        Ok(read_snapshot(&std::fs::read(&path)?)
            .ok()
            .map(|(s, _)| (s.viewer_token, s.editor_token)))
    }

    /// Whether `root/session` holds a saved session.
    pub fn exists(root: &Path, session: &str) -> bool {
        Self::snapshot_path(&root.join(session)).is_file()
    }

    /// The saved snapshot and the journal after it, with the journal cut
    /// after its last good record so that appends follow it.
    pub fn load(&mut self) -> io::Result<Loaded> {
        let mut loaded = Loaded::default();
        let path = Self::snapshot_path(&self.dir);
        if !path.is_file() {
            return Ok(loaded);
        }
        let snap = match read_snapshot(&std::fs::read(&path)?) {
            Ok((snap, generation)) => {
                self.generation = generation;
                snap
            }
            Err(why) => {
                loaded.quarantined.push((self.quarantine(&path)?, why));
                let journal = Self::journal_path(&self.dir);
                loaded.quarantined.push((
                    self.quarantine_copy(&journal)?,
                    "its snapshot did not read".into(),
                ));
                self.truncate(0)?;
                return Ok(loaded);
            }
        };
        let mut raw = Vec::new();
        self.journal.seek(SeekFrom::Start(0))?;
        self.journal.read_to_end(&mut raw)?;
        let records = if raw.is_empty() || raw.starts_with(JOURNAL_TAG) {
            let read = read_journal(&raw, self.generation);
            if read.good_len < raw.len() as u64 {
                if let Some(why) = read.corrupt {
                    let copy = self.quarantine_copy(&Self::journal_path(&self.dir))?;
                    loaded.quarantined.push((copy, why));
                }
                loaded.cut_bytes = raw.len() as u64 - read.good_len;
                self.truncate(read.good_len)?;
            }
            read.records
        } else {
            loaded.legacy_journal = true;
            read_legacy_journal(&raw)
        };
        loaded.saved = Some((snap, records));
        Ok(loaded)
    }

    /// Writes `msg`'s record and waits for the disk to have it; an error
    /// means nothing was added (the command must be refused).
    /// Bytes of whole records in the journal (since the last snapshot).
    pub fn journal_bytes(&self) -> u64 {
        self.journal_len
    }

    pub fn append(&mut self, tick: u64, client: u32, msg: &pb::ClientMessage) -> io::Result<()> {
        self.write_record(KIND_EDIT, tick, client, &msg.encode_to_vec())
    }

    /// Records that the edit appended last was refused when applied.
    pub fn refused(&mut self, tick: u64, client: u32) -> io::Result<()> {
        self.write_record(KIND_REFUSED, tick, client, &[])
    }

    fn write_record(&mut self, kind: u8, tick: u64, client: u32, msg: &[u8]) -> io::Result<()> {
        let mut body = Vec::with_capacity(BODY_HEAD + msg.len());
        body.push(kind);
        body.extend_from_slice(&self.generation.to_le_bytes());
        body.extend_from_slice(&tick.to_le_bytes());
        body.extend_from_slice(&client.to_le_bytes());
        body.extend_from_slice(msg);
        let mut rec = Vec::with_capacity(JOURNAL_TAG.len() + 8 + body.len());
        if self.journal_len == 0 {
            rec.extend_from_slice(JOURNAL_TAG);
        }
        rec.extend_from_slice(&(body.len() as u32).to_le_bytes());
        rec.extend_from_slice(&crc32fast::hash(&body).to_le_bytes());
        rec.extend_from_slice(&body);
        let written = self
            .journal
            .write_all(&rec)
            .and_then(|()| self.journal.sync_data());
        match written {
            Ok(()) => {
                self.journal_len += rec.len() as u64;
                Ok(())
            }
            Err(e) => {
                // Whatever part of it reached the file goes again: the next
                // record must follow the last whole one.
                let _ = self.truncate(self.journal_len);
                Err(e)
            }
        }
    }

    /// Writes a snapshot of the next generation (to a temporary file of
    /// this writer, fsynced, renamed into place, the directory fsynced) and
    /// empties the journal it supersedes.
    pub fn snapshot(&mut self, snap: &SessionSnapshot) -> io::Result<()> {
        let generation = self.generation + 1;
        let mut bytes = postcard::to_allocvec(snap).map_err(|e| io::Error::other(e.to_string()))?;
        bytes.extend_from_slice(&generation.to_le_bytes());
        let crc = crc32fast::hash(&bytes);
        bytes.extend_from_slice(&crc.to_le_bytes());
        bytes.extend_from_slice(SNAPSHOT_TAG);
        let tmp = self.dir.join(format!(
            "snapshot.bin.tmp-{}-{}",
            std::process::id(),
            TEMP_FILES.fetch_add(1, Ordering::Relaxed)
        ));
        let written = (|| {
            let mut f = private().write(true).create_new(true).open(&tmp)?;
            f.write_all(&bytes)?;
            f.sync_all()?;
            std::fs::rename(&tmp, Self::snapshot_path(&self.dir))?;
            File::open(&self.dir)?.sync_all()
        })();
        if let Err(e) = written {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
        self.generation = generation;
        self.write_access(&snap.viewer_token, &snap.editor_token)?;
        crate::fault::abort_at("snapshot-renamed");
        self.truncate(0)
    }

    /// Sets the snapshot and the journal aside (a session that reads but
    /// does not restore), so the session starts anew.
    pub fn set_aside(&mut self, why: &str) -> io::Result<Vec<(PathBuf, String)>> {
        let mut files = Vec::new();
        let snapshot = Self::snapshot_path(&self.dir);
        if snapshot.is_file() {
            files.push((self.quarantine(&snapshot)?, why.to_owned()));
        }
        files.push((
            self.quarantine_copy(&Self::journal_path(&self.dir))?,
            why.to_owned(),
        ));
        self.generation = 0;
        self.truncate(0)?;
        Ok(files)
    }

    /// Writes `access` (tokens) when they changed: temporary file, fsync,
    /// rename.
    fn write_access(&mut self, viewer: &str, editor: &str) -> io::Result<()> {
        let tokens = (viewer.to_owned(), editor.to_owned());
        if self.access.as_ref() == Some(&tokens) {
            return Ok(());
        }
        let tmp = self.dir.join(format!("access.tmp-{}", std::process::id()));
        let mut f = private()
            .write(true)
            .create(true)
            .truncate(true)
            .open(&tmp)?;
        f.write_all(format!("{viewer}\n{editor}\n").as_bytes())?;
        f.sync_all()?;
        std::fs::rename(&tmp, self.dir.join("access"))?;
        self.access = Some(tokens);
        Ok(())
    }

    /// Cuts the journal to `len` bytes, durably.
    fn truncate(&mut self, len: u64) -> io::Result<()> {
        self.journal.set_len(len)?;
        self.journal.sync_all()?;
        self.journal_len = len;
        Ok(())
    }

    /// Renames `path` aside as `NAME.corrupt-SECONDS`.
    fn quarantine(&self, path: &Path) -> io::Result<PathBuf> {
        let aside = aside_name(path);
        std::fs::rename(path, &aside)?;
        Ok(aside)
    }

    /// Copies `path` aside as `NAME.corrupt-SECONDS` (the journal stays
    /// open, to be cut).
    fn quarantine_copy(&self, path: &Path) -> io::Result<PathBuf> {
        let aside = aside_name(path);
        std::fs::copy(path, &aside)?;
        Ok(aside)
    }
}

/// Options for a file only this user reads: it may hold tokens.
fn private() -> OpenOptions {
    let mut o = OpenOptions::new();
    o.mode(0o600);
    o
}

/// Takes `dir/owner.lock` under an exclusive `flock` and writes who holds
/// it, with the epoch one past the last owner's.
fn take_ownership(dir: &Path, session: &str, instance: &str) -> io::Result<File> {
    let mut f = private()
        .create(true)
        .read(true)
        .write(true)
        .truncate(false)
        .open(dir.join("owner.lock"))?;
    // SAFETY: `f` is an open file; flock only reads its descriptor.
    if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        let err = io::Error::last_os_error();
        if err.kind() != io::ErrorKind::WouldBlock {
            return Err(err);
        }
        let mut holder = String::new();
        let _ = f.read_to_string(&mut holder);
        return Err(io::Error::new(
            io::ErrorKind::WouldBlock,
            format!(
                "session {session} is owned by another instance ({})",
                holder.trim()
            ),
        ));
    }
    let mut last = String::new();
    f.read_to_string(&mut last)?;
    let epoch = last
        .split_whitespace()
        .skip_while(|w| *w != "epoch")
        .nth(1)
        .and_then(|e| e.parse::<u64>().ok())
        .unwrap_or(0)
        + 1;
    f.set_len(0)?;
    f.seek(SeekFrom::Start(0))?;
    writeln!(
        f,
        "instance {instance} pid {} epoch {epoch}",
        std::process::id()
    )?;
    f.sync_all()?;
    Ok(f)
}

fn aside_name(path: &Path) -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let mut name = path.as_os_str().to_owned();
    name.push(format!(".corrupt-{secs}"));
    PathBuf::from(name)
}

/// A snapshot file's session and generation, or why it does not read.
fn read_snapshot(bytes: &[u8]) -> Result<(SessionSnapshot, u64), String> {
    let (body, generation) = match bytes.strip_suffix(SNAPSHOT_TAG) {
        Some(rest) if rest.len() >= 12 => {
            let (signed, crc) = rest.split_at(rest.len() - 4);
            let crc = u32::from_le_bytes(crc.try_into().expect("4 bytes"));
            if crc32fast::hash(signed) != crc {
                return Err("its checksum does not match".into());
            }
            let (body, generation) = signed.split_at(signed.len() - 8);
            (
                body,
                u64::from_le_bytes(generation.try_into().expect("8 bytes")),
            )
        }
        // An earlier build's snapshot: no trailer.
        _ => (bytes, 0),
    };
    // The version leads the body; an earlier format is read by its mirror.
    let (version, _) = postcard::take_from_bytes::<u32>(body).map_err(|e| e.to_string())?;
    let snap: SessionSnapshot = if version == v1::VERSION {
        postcard::from_bytes::<v1::Session>(body)
            .map_err(|e| e.to_string())?
            .into()
    } else if version == v2::VERSION {
        postcard::from_bytes::<v2::Session>(body)
            .map_err(|e| e.to_string())?
            .into()
    } else if version == v3::VERSION {
        postcard::from_bytes::<v3::Session>(body)
            .map_err(|e| e.to_string())?
            .into()
    } else if version == v4::VERSION {
        postcard::from_bytes::<v4::Session>(body)
            .map_err(|e| e.to_string())?
            .into()
    } else if version == v5::VERSION {
        postcard::from_bytes::<v5::Session>(body)
            .map_err(|e| e.to_string())?
            .into()
    } else if version == v6::VERSION {
        postcard::from_bytes::<v6::Session>(body)
            .map_err(|e| e.to_string())?
            .into()
    } else {
        postcard::from_bytes(body).map_err(|e| e.to_string())?
    };
    if snap.version != SNAPSHOT_VERSION {
        return Err(format!(
            "version {} (this build reads {SNAPSHOT_VERSION})",
            snap.version
        ));
    }
    Ok((snap, generation))
}

/// What a journal held.
struct Journal {
    /// The edits of the generation asked for, refused ones left out.
    records: Vec<Record>,
    /// Bytes up to the end of the last whole, checked record.
    good_len: u64,
    /// Why the bytes after `good_len` are not a torn last record, if not.
    corrupt: Option<String>,
}

fn read_journal(raw: &[u8], generation: u64) -> Journal {
    let mut records = Vec::new();
    let mut at = if raw.is_empty() { 0 } else { JOURNAL_TAG.len() };
    let mut corrupt = None;
    while at < raw.len() {
        let Some(head) = raw.get(at..at + 8) else {
            break;
        };
        let len = u32::from_le_bytes(head[..4].try_into().expect("4 bytes")) as usize;
        let crc = u32::from_le_bytes(head[4..].try_into().expect("4 bytes"));
        let Some(body) = raw.get(at + 8..at + 8 + len) else {
            // Runs past the end: the write the crash interrupted.
            break;
        };
        if len < BODY_HEAD || crc32fast::hash(body) != crc {
            corrupt = Some(format!("the record at byte {at} fails its checksum"));
            break;
        }
        let next = at + 8 + len;
        let kind = body[0];
        let record_generation = u64::from_le_bytes(body[1..9].try_into().expect("8 bytes"));
        let tick = u64::from_le_bytes(body[9..17].try_into().expect("8 bytes"));
        let client = u32::from_le_bytes(body[17..21].try_into().expect("4 bytes"));
        at = next;
        if record_generation != generation {
            // Already in the snapshot (a crash before the journal was cut).
            continue;
        }
        match kind {
            KIND_EDIT => match pb::ClientMessage::decode(&body[BODY_HEAD..]) {
                Ok(msg) => records.push(Record { tick, client, msg }),
                Err(e) => {
                    corrupt = Some(format!("the record before byte {at} does not decode: {e}"));
                    at -= 8 + len;
                    break;
                }
            },
            KIND_REFUSED => {
                records.pop();
            }
            other => {
                corrupt = Some(format!("the record before byte {at} has kind {other}"));
                at -= 8 + len;
                break;
            }
        }
    }
    Journal {
        records,
        good_len: at.min(raw.len()) as u64,
        corrupt,
    }
}

/// An earlier build's journal: `u32` length, tick, client, message; no
/// checksum. Read up to the first record that does not.
fn read_legacy_journal(raw: &[u8]) -> Vec<Record> {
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
    records
}

#[cfg(test)]
mod tests;
mod v1;
mod v2;
mod v3;
mod v4;
mod v5;
mod v6;
