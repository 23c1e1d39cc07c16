//! Where a session's recording goes, and the worker thread that logs it.

use std::path::PathBuf;
use std::str::FromStr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rerun::RecordingStreamBuilder;
use rerun::sink::{GrpcSink, GrpcSinkConnectionState, LogSink};

use crate::record::TickRecord;
use crate::recorder::{Options, Recorder};

/// The default viewer address (`rerun`'s own default).
pub const DEFAULT_CONNECT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";
/// Where `serve` listens unless told: loopback only.
pub const DEFAULT_SERVE_ADDR: &str = "127.0.0.1:9876";
/// What `serve` keeps for late viewers unless told.
pub const DEFAULT_MEMORY_LIMIT: &str = "512MiB";
/// Frames waiting for the worker; beyond this they are dropped.
pub const QUEUE_FRAMES: usize = 2;

/// Where a recording goes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Target {
    /// Push to a running viewer (`rerun` listens on 9876 by default). If the
    /// viewer goes away the stream reconnects and logs everything again.
    Connect { url: String },
    /// Host a gRPC server viewers connect to (`rerun rerun+http://HOST:PORT/proxy`);
    /// it keeps up to `memory_limit` of history for viewers that join late.
    Serve { addr: String, memory_limit: String },
    /// Write an `.rrd` file.
    Save { path: PathBuf },
}

#[derive(Debug, thiserror::Error)]
pub enum TargetError {
    #[error("rerun target `{0}`: expected `connect[:URL]`, `serve[:HOST:PORT]` or `save:PATH`")]
    Syntax(String),
    #[error("rerun connect URL `{url}`: {why} (expected e.g. {DEFAULT_CONNECT_URL})")]
    Url { url: String, why: String },
    #[error("rerun serve address `{addr}`: {why}")]
    Addr { addr: String, why: String },
    #[error("rerun memory limit `{0}`: expected e.g. 512MiB or 2GB")]
    MemoryLimit(String),
    #[error("rerun recording `{path}`: {why}")]
    File { path: String, why: String },
    #[error("rerun: {0}")]
    Sdk(String),
}

impl FromStr for Target {
    type Err = TargetError;

    /// `connect`, `connect:URL`, `serve`, `serve:HOST:PORT`, `save:PATH`.
    fn from_str(s: &str) -> Result<Target, TargetError> {
        let (kind, rest) = s.split_once(':').map_or((s, None), |(k, r)| (k, Some(r)));
        match (kind, rest) {
            ("connect", None) => Ok(Target::Connect {
                url: DEFAULT_CONNECT_URL.into(),
            }),
            ("connect", Some(url)) => Ok(Target::Connect { url: url.into() }),
            ("serve", None) => Ok(Target::Serve {
                addr: DEFAULT_SERVE_ADDR.into(),
                memory_limit: DEFAULT_MEMORY_LIMIT.into(),
            }),
            ("serve", Some(addr)) => Ok(Target::Serve {
                addr: addr.into(),
                memory_limit: DEFAULT_MEMORY_LIMIT.into(),
            }),
            ("save", Some(path)) if !path.is_empty() => Ok(Target::Save { path: path.into() }),
            _ => Err(TargetError::Syntax(s.into())),
        }
    }
}

impl std::fmt::Display for Target {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Target::Connect { url } => write!(f, "connect:{url}"),
            Target::Serve { addr, .. } => write!(f, "serve:{addr}"),
            Target::Save { path } => write!(f, "save:{}", path.display()),
        }
    }
}

impl Target {
    /// The URL a viewer opens to see this stream, where there is one.
    pub fn viewer_url(&self) -> Option<String> {
        match self {
            Target::Connect { url } => Some(url.clone()),
            Target::Serve { addr, .. } => Some(format!("rerun+http://{addr}/proxy")),
            Target::Save { .. } => None,
        }
    }

    /// Check everything that can be checked before starting.
    pub fn validate(&self) -> Result<(), TargetError> {
        match self {
            Target::Connect { url } => match url.parse::<rerun::external::re_uri::RedapUri>() {
                Ok(rerun::external::re_uri::RedapUri::Proxy(_)) => Ok(()),
                Ok(_) => Err(TargetError::Url {
                    url: url.clone(),
                    why: "not a proxy endpoint (the path must be /proxy)".into(),
                }),
                Err(e) => Err(TargetError::Url {
                    url: url.clone(),
                    why: e.to_string(),
                }),
            },
            Target::Serve { addr, memory_limit } => {
                addr.parse::<std::net::SocketAddr>()
                    .map_err(|e| TargetError::Addr {
                        addr: addr.clone(),
                        why: e.to_string(),
                    })?;
                rerun::MemoryLimit::parse(memory_limit)
                    .map_err(|_| TargetError::MemoryLimit(memory_limit.clone()))?;
                Ok(())
            }
            Target::Save { path } => {
                if path.extension().is_none_or(|e| e != "rrd") {
                    return Err(TargetError::File {
                        path: path.display().to_string(),
                        why: "the file name must end in .rrd".into(),
                    });
                }
                Ok(())
            }
        }
    }
}

/// What a stream has done, shared with whoever reports it (metrics, acks).
#[derive(Debug, Default)]
pub struct Counters {
    /// Frames handed to the stream.
    pub offered: AtomicU64,
    /// Frames logged.
    pub logged: AtomicU64,
    /// Frames dropped because the worker was still busy with earlier ones
    /// (the viewer or the disk falling behind).
    pub dropped: AtomicU64,
    /// Times the stream reconnected to a viewer that had gone away.
    pub reconnects: AtomicU64,
    /// Frames the SDK refused to log.
    pub errors: AtomicU64,
    /// Wall time spent logging, µs, in total.
    pub log_us: AtomicU64,
}

impl Counters {
    pub fn get(&self, c: &AtomicU64) -> u64 {
        c.load(Ordering::Relaxed)
    }
}

/// A `GrpcSink` whose connection state the worker can still read after the
/// recording stream owns it (the SDK gives no way back to a sink once set).
struct Watched(Arc<GrpcSink>);

impl LogSink for Watched {
    fn send(&self, msg: rerun::log::LogMsg) {
        self.0.send(msg)
    }

    fn flush_blocking(&self, timeout: Duration) -> Result<(), rerun::sink::SinkFlushError> {
        self.0.flush_blocking(timeout)
    }

    fn default_batcher_config(&self) -> rerun::log::ChunkBatcherConfig {
        self.0.default_batcher_config()
    }
}

enum Msg {
    Record(Box<TickRecord>),
    Flush(SyncSender<()>),
}

/// A recording fed from a session: a worker thread that owns the
/// [`Recorder`], behind a queue of [`QUEUE_FRAMES`] frames.
pub struct Stream {
    target: Target,
    options: Options,
    tx: Option<SyncSender<Msg>>,
    counters: Arc<Counters>,
    thread: Mutex<Option<JoinHandle<()>>>,
}

fn connect(url: &str) -> Result<Arc<GrpcSink>, TargetError> {
    match url.parse::<rerun::external::re_uri::RedapUri>() {
        Ok(rerun::external::re_uri::RedapUri::Proxy(uri)) => Ok(Arc::new(GrpcSink::new(uri))),
        _ => Err(TargetError::Url {
            url: url.into(),
            why: "not a Rerun proxy URL".into(),
        }),
    }
}

impl Stream {
    /// Start a stream named `recording` (the session name) to `target`.
    pub fn start(target: Target, recording: &str, options: Options) -> Result<Stream, TargetError> {
        target.validate()?;
        let builder = RecordingStreamBuilder::new("twill").recording_name(recording);
        let sdk = |e: rerun::RecordingStreamError| TargetError::Sdk(e.to_string());
        let (rec, watch) = match &target {
            Target::Connect { url } => {
                let sink = connect(url)?;
                let rec = builder.buffered().map_err(sdk)?;
                rec.set_sink(Box::new(Watched(sink.clone())));
                (rec, Some((url.clone(), sink)))
            }
            Target::Serve { addr, memory_limit } => {
                let socket: std::net::SocketAddr =
                    addr.parse()
                        .map_err(|e: std::net::AddrParseError| TargetError::Addr {
                            addr: addr.clone(),
                            why: e.to_string(),
                        })?;
                // The SDK binds on its own thread and only logs a failure:
                // try the address here first so a taken port is an error.
                std::net::TcpListener::bind(socket).map_err(|e| TargetError::Addr {
                    addr: addr.clone(),
                    why: e.to_string(),
                })?;
                let memory_limit = rerun::MemoryLimit::parse(memory_limit)
                    .map_err(|_| TargetError::MemoryLimit(memory_limit.clone()))?;
                let options = rerun::ServerOptions {
                    memory_limit,
                    ..Default::default()
                };
                (
                    builder
                        .serve_grpc_opts(socket.ip().to_string(), socket.port(), options)
                        .map_err(sdk)?,
                    None,
                )
            }
            Target::Save { path } => {
                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir).map_err(|e| TargetError::File {
                        path: path.display().to_string(),
                        why: e.to_string(),
                    })?;
                }
                (
                    builder.save(path).map_err(|e| TargetError::File {
                        path: path.display().to_string(),
                        why: e.to_string(),
                    })?,
                    None,
                )
            }
        };
        let counters = Arc::new(Counters::default());
        let (tx, rx) = sync_channel(QUEUE_FRAMES);
        let worker_counters = counters.clone();
        let thread = std::thread::Builder::new()
            .name(format!("rerun-{recording}"))
            .spawn(move || worker(Recorder::new(rec, options), watch, rx, worker_counters))
            .map_err(|e| TargetError::Sdk(format!("no worker thread: {e}")))?;
        Ok(Stream {
            target,
            options,
            tx: Some(tx),
            counters,
            thread: Mutex::new(Some(thread)),
        })
    }

    pub fn target(&self) -> &Target {
        &self.target
    }

    pub fn options(&self) -> &Options {
        &self.options
    }

    pub fn counters(&self) -> &Arc<Counters> {
        &self.counters
    }

    /// Hand over a frame without waiting: `false` if the queue was full and
    /// the frame was dropped (and counted).
    pub fn offer(&self, record: TickRecord) -> bool {
        self.counters.offered.fetch_add(1, Ordering::Relaxed);
        let Some(tx) = &self.tx else { return false };
        match tx.try_send(Msg::Record(Box::new(record))) {
            Ok(()) => true,
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Hand over a frame, waiting for room (offline baking: nothing dropped).
    pub fn send(&self, record: TickRecord) {
        self.counters.offered.fetch_add(1, Ordering::Relaxed);
        if let Some(tx) = &self.tx
            && tx.send(Msg::Record(Box::new(record))).is_err()
        {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Wait until every frame handed over so far has been logged and
    /// flushed to the sink.
    pub fn flush(&self) {
        let (done_tx, done_rx) = sync_channel(1);
        if let Some(tx) = &self.tx
            && tx.send(Msg::Flush(done_tx)).is_ok()
        {
            done_rx.recv().ok();
        }
    }

    /// Log what is queued, flush, close the recording (an `.rrd` gets its
    /// footer) and stop the worker.
    pub fn finish(mut self) {
        self.stop();
    }

    fn stop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.lock().ok().and_then(|mut t| t.take()) {
            t.join().ok();
        }
    }
}

impl Drop for Stream {
    fn drop(&mut self) {
        self.stop();
    }
}

/// How long a frame's flush may wait for a slow viewer before the worker
/// moves on (frames arriving meanwhile are dropped at the queue).
const FLUSH_TIMEOUT: Duration = Duration::from_secs(2);

fn worker(
    mut recorder: Recorder,
    mut watch: Option<(String, Arc<GrpcSink>)>,
    rx: Receiver<Msg>,
    counters: Arc<Counters>,
) {
    while let Ok(msg) = rx.recv() {
        match msg {
            Msg::Record(record) => {
                // A viewer that went away: connect again (the SDK's client
                // gives up once a connection is lost) and log everything
                // again for the viewer that comes back.
                if let Some((url, sink)) = &mut watch
                    && matches!(sink.status(), GrpcSinkConnectionState::Disconnected(_))
                    && let Ok(fresh) = connect(url)
                {
                    *sink = fresh.clone();
                    recorder.stream().set_sink(Box::new(Watched(fresh)));
                    recorder.resend();
                    counters.reconnects.fetch_add(1, Ordering::Relaxed);
                    tracing::info!(url = %url, "rerun viewer gone; reconnecting");
                }
                let t0 = Instant::now();
                match recorder.log(&record) {
                    Ok(()) => {
                        counters.logged.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(e) => {
                        counters.errors.fetch_add(1, Ordering::Relaxed);
                        tracing::warn!(error = %e, "rerun frame not logged");
                    }
                }
                // Wait for the sink to take the frame, so that a slow
                // viewer backs up into the bounded queue (where frames are
                // dropped and counted), not into unbounded SDK buffers.
                if recorder.stream().flush_with_timeout(FLUSH_TIMEOUT).is_err() {
                    tracing::debug!("rerun sink slow to flush");
                }
                counters
                    .log_us
                    .fetch_add(t0.elapsed().as_micros() as u64, Ordering::Relaxed);
            }
            Msg::Flush(done) => {
                recorder.stream().flush_blocking().ok();
                done.send(()).ok();
            }
        }
    }
    recorder.stream().flush_blocking().ok();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_parse_and_name_their_mistakes() {
        assert_eq!(
            "connect".parse::<Target>().unwrap(),
            Target::Connect {
                url: DEFAULT_CONNECT_URL.into()
            }
        );
        assert_eq!(
            "serve:0.0.0.0:9000".parse::<Target>().unwrap(),
            Target::Serve {
                addr: "0.0.0.0:9000".into(),
                memory_limit: DEFAULT_MEMORY_LIMIT.into()
            }
        );
        assert_eq!(
            "save:out/a.rrd".parse::<Target>().unwrap(),
            Target::Save {
                path: "out/a.rrd".into()
            }
        );
        for bad in ["save:", "save", "bogus", "record:x.rrd"] {
            assert!(
                matches!(bad.parse::<Target>(), Err(TargetError::Syntax(_))),
                "{bad}"
            );
        }
        assert!(
            Target::Save {
                path: "a.txt".into()
            }
            .validate()
            .is_err()
        );
        let e = Target::Connect {
            url: "http://127.0.0.1:9876".into(),
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(e.contains("http://127.0.0.1:9876"), "{e}");
        assert!(
            Target::Connect {
                url: DEFAULT_CONNECT_URL.into()
            }
            .validate()
            .is_ok()
        );
        assert!(
            Target::Serve {
                addr: "nowhere".into(),
                memory_limit: "1GiB".into()
            }
            .validate()
            .is_err()
        );
        assert!(
            Target::Serve {
                addr: "127.0.0.1:1".into(),
                memory_limit: "lots".into()
            }
            .validate()
            .is_err()
        );
        assert_eq!(
            Target::Serve {
                addr: "127.0.0.1:9000".into(),
                memory_limit: "1GiB".into()
            }
            .viewer_url()
            .unwrap(),
            "rerun+http://127.0.0.1:9000/proxy"
        );
    }

    #[test]
    fn a_taken_port_is_an_error_not_a_log_line() {
        let held = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = held.local_addr().unwrap().to_string();
        let e = Stream::start(
            Target::Serve {
                addr: addr.clone(),
                memory_limit: "64MiB".into(),
            },
            "t",
            Options::default(),
        )
        .err()
        .expect("port in use");
        assert!(e.to_string().contains(&addr), "{e}");
    }
}
