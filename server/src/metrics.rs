//! Prometheus metrics, served as text at `GET /metrics`.

use prometheus_client::encoding::text::encode;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::{Metric, Registry};

/// Every metric the server exports; clone the handles freely (they share
/// their values).
pub struct Metrics {
    registry: Registry,
    pub sessions: Gauge,
    pub clients: Gauge,
    pub particles: Gauge,
    pub ticks: Counter,
    pub tick_overruns: Counter,
    /// 1 when the tick threads run at real-time priority (`tick_priority`).
    pub tick_realtime: Gauge,
    /// Fabric ticks whose state went non-finite and was rolled back.
    pub rollbacks: Counter,
    /// Wall time of a tick's work (commands, substeps, publishing), seconds.
    pub tick_duration: Histogram,
    /// Wall time spent encoding one fabric's frame (quantize, predict, zlib), seconds.
    pub frame_encode: Histogram,
    /// Wall time between the starts of consecutive ticks, seconds.
    pub tick_interval: Histogram,
    pub frames_sent: Counter,
    pub frames_dropped: Counter,
    pub bytes_out: Counter,
    pub commands_accepted: Counter,
    pub commands_rejected: Counter,
    pub connections_refused: Counter,
    /// Clients disconnected: too slow for their control queue, silent past
    /// the idle timeout.
    pub clients_too_slow: Counter,
    pub clients_idle: Counter,
    /// Session threads stopped by a panic or a lost GPU device.
    pub session_failures: Counter,
    /// Sessions that found their GPU device lost.
    pub gpu_lost: Counter,
    /// Frames handed to Rerun streams, and those dropped because a stream's
    /// worker was still busy (a slow viewer or disk).
    pub rerun_frames: Counter,
    pub rerun_frames_dropped: Counter,
    /// Rerun streams running.
    pub rerun_streams: Gauge,
    /// Journal writes that failed (the edit was refused).
    pub journal_failures: Counter,
    /// Saved files set aside because they did not read.
    pub state_quarantined: Counter,
}

impl Default for Metrics {
    fn default() -> Self {
        Metrics::new("twill")
    }
}

/// Buckets above 40 ms, where a tick has long overrun.
const COARSE: [f64; 6] = [0.05, 0.1, 0.25, 0.5, 1.0, 2.5];

/// Buckets of a tick's work and of the interval between ticks, seconds.
fn tick_buckets() -> (Vec<f64>, Vec<f64>) {
    // Half-millisecond buckets up to 40 ms, where ticks of any useful
    // rate fall (a p50 or p99 read off doubling buckets could be off by
    // a third of a 60 Hz tick), coarser beyond.
    let work = [0.00025]
        .into_iter()
        .chain((1..80).map(|i| i as f64 * 0.0005))
        .collect();
    // Half-millisecond buckets from 5 to 40 ms (a 60 Hz tick is 16.7 ms,
    // so a p99 within 2 ms of nominal can be read off), coarser beyond.
    let fine = (10..80).map(|i| i as f64 * 0.0005).collect();
    (work, fine)
}

impl Metrics {
    /// `twill_backend_info{backend="gpu",adapter="…"} 1`: what the solver runs on.
    pub fn register_backend(&mut self, backend: &str, adapter: &str) {
        self.registry.register(
            "backend",
            "The solver backend and its adapter",
            prometheus_client::metrics::info::Info::new(vec![
                ("backend".to_owned(), backend.to_owned()),
                ("adapter".to_owned(), adapter.to_owned()),
            ]),
        );
    }

    /// Metrics of the instance named `instance` (exported as
    /// `twill_instance_info{instance="…"} 1`).
    pub fn new(instance: &str) -> Self {
        let mut r = Registry::with_prefix("twill");
        r.register(
            "instance",
            "This server instance",
            prometheus_client::metrics::info::Info::new(vec![(
                "instance".to_owned(),
                instance.to_owned(),
            )]),
        );
        let (work, fine) = tick_buckets();
        let coarse = COARSE;
        // Fields in the order they are registered (and exported).
        Metrics {
            rerun_frames: add(
                &mut r,
                "rerun_frames",
                "Session frames handed to Rerun streams",
            ),
            rerun_frames_dropped: add(
                &mut r,
                "rerun_frames_dropped",
                "Rerun frames dropped because the stream was still busy",
            ),
            rerun_streams: add(&mut r, "rerun_streams", "Rerun streams running"),
            sessions: add(&mut r, "sessions", "Sessions running"),
            clients: add(&mut r, "clients", "WebSocket clients connected"),
            particles: add(&mut r, "particles", "Particles simulated over all sessions"),
            ticks: add(&mut r, "ticks", "Session ticks run"),
            tick_overruns: add(
                &mut r,
                "tick_overruns",
                "Ticks whose work took longer than the tick period",
            ),
            tick_realtime: add(
                &mut r,
                "tick_realtime",
                "1 when the session threads and the solver's pool run under SCHED_FIFO",
            ),
            rollbacks: add(
                &mut r,
                "rollbacks",
                "Fabric ticks rolled back after the state went non-finite",
            ),
            tick_duration: add_histogram(
                &mut r,
                "tick_duration_seconds",
                "Wall time of a tick's work",
                Histogram::new(work.into_iter().chain(coarse)),
            ),
            tick_interval: add_histogram(
                &mut r,
                "tick_interval_seconds",
                "Wall time between consecutive tick starts",
                Histogram::new(fine.into_iter().chain(coarse)),
            ),
            frame_encode: add_histogram(
                &mut r,
                "frame_encode_seconds",
                "Wall time encoding one fabric's frame",
                Histogram::new(exponential_buckets(0.0001, 1.5, 20)),
            ),
            frames_sent: add(&mut r, "frames_sent", "Particle frames written to clients"),
            frames_dropped: add(
                &mut r,
                "frames_dropped",
                "Particle frames dropped because a client's queue was full",
            ),
            bytes_out: add(
                &mut r,
                "bytes_out",
                "Bytes of WebSocket payload written to clients",
            ),
            commands_accepted: add(&mut r, "commands_accepted", "Client commands acknowledged"),
            commands_rejected: add(
                &mut r,
                "commands_rejected",
                "Client messages answered with an error",
            ),
            connections_refused: add(
                &mut r,
                "connections_refused",
                "Connections and WebSocket handshakes refused (token, origin, limits)",
            ),
            clients_too_slow: add(
                &mut r,
                "clients_too_slow",
                "Clients cut off: control queue full",
            ),
            session_failures: add(
                &mut r,
                "session_failures",
                "Sessions stopped by a panic or a lost GPU",
            ),
            gpu_lost: add(
                &mut r,
                "gpu_lost",
                "Sessions moved to the CPU: GPU device lost",
            ),
            clients_idle: add(
                &mut r,
                "clients_idle",
                "Clients closed after the idle timeout",
            ),
            journal_failures: add(
                &mut r,
                "journal_failures",
                "Journal writes that failed; each edit was refused",
            ),
            state_quarantined: add(
                &mut r,
                "state_quarantined",
                "Saved session files set aside because they did not read",
            ),
            registry: r,
        }
    }

    /// The Prometheus text exposition of every metric.
    pub fn render(&self) -> String {
        let mut out = String::new();
        // Writing into a String cannot fail.
        encode(&mut out, &self.registry).expect("metrics encode into a String");
        out
    }
}

/// A new counter or gauge, registered as `name`.
fn add<M: Metric + Clone + Default>(r: &mut Registry, name: &str, help: &str) -> M {
    let m = M::default();
    r.register(name, help, m.clone());
    m
}

/// `h`, registered as `name`.
fn add_histogram(r: &mut Registry, name: &str, help: &str, h: Histogram) -> Histogram {
    r.register(name, help, h.clone());
    h
}
