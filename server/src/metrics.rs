//! Prometheus metrics, served as text at `GET /metrics`.

use prometheus_client::encoding::text::encode;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::Registry;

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
    /// Frames handed to Rerun streams, and those dropped because a stream's
    /// worker was still busy (a slow viewer or disk).
    pub rerun_frames: Counter,
    pub rerun_frames_dropped: Counter,
    /// Rerun streams running.
    pub rerun_streams: Gauge,
}

impl Default for Metrics {
    fn default() -> Self {
        Metrics::new("twill")
    }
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
        let mut registry = Registry::with_prefix("twill");
        registry.register(
            "instance",
            "This server instance",
            prometheus_client::metrics::info::Info::new(vec![(
                "instance".to_owned(),
                instance.to_owned(),
            )]),
        );
        let sessions = Gauge::default();
        let clients = Gauge::default();
        let particles = Gauge::default();
        let ticks = Counter::default();
        let tick_overruns = Counter::default();
        let tick_realtime = Gauge::default();
        let rollbacks = Counter::default();
        // Half-millisecond buckets up to 40 ms, where ticks of any useful
        // rate fall (a p50 or p99 read off doubling buckets could be off by
        // a third of a 60 Hz tick), coarser beyond.
        let coarse = [0.05, 0.1, 0.25, 0.5, 1.0, 2.5];
        let work = [0.00025]
            .into_iter()
            .chain((1..80).map(|i| i as f64 * 0.0005));
        let tick_duration = Histogram::new(work.chain(coarse));
        // Half-millisecond buckets from 5 to 40 ms (a 60 Hz tick is 16.7 ms,
        // so a p99 within 2 ms of nominal can be read off), coarser beyond.
        let fine = (10..80).map(|i| i as f64 * 0.0005);
        let tick_interval = Histogram::new(fine.chain(coarse));
        let frame_encode = Histogram::new(exponential_buckets(0.0001, 1.5, 20));
        let frames_sent = Counter::default();
        let frames_dropped = Counter::default();
        let bytes_out = Counter::default();
        let commands_accepted = Counter::default();
        let commands_rejected = Counter::default();
        let connections_refused = Counter::default();
        let rerun_frames = Counter::default();
        let rerun_frames_dropped = Counter::default();
        let rerun_streams = Gauge::default();
        registry.register(
            "rerun_frames",
            "Session frames handed to Rerun streams",
            rerun_frames.clone(),
        );
        registry.register(
            "rerun_frames_dropped",
            "Rerun frames dropped because the stream was still busy",
            rerun_frames_dropped.clone(),
        );
        registry.register(
            "rerun_streams",
            "Rerun streams running",
            rerun_streams.clone(),
        );
        registry.register("sessions", "Sessions running", sessions.clone());
        registry.register("clients", "WebSocket clients connected", clients.clone());
        registry.register(
            "particles",
            "Particles simulated over all sessions",
            particles.clone(),
        );
        registry.register("ticks", "Session ticks run", ticks.clone());
        registry.register(
            "tick_overruns",
            "Ticks whose work took longer than the tick period",
            tick_overruns.clone(),
        );
        registry.register(
            "tick_realtime",
            "1 when the session threads and the solver's pool run under SCHED_FIFO",
            tick_realtime.clone(),
        );
        registry.register(
            "rollbacks",
            "Fabric ticks rolled back after the state went non-finite",
            rollbacks.clone(),
        );
        registry.register(
            "tick_duration_seconds",
            "Wall time of a tick's work",
            tick_duration.clone(),
        );
        registry.register(
            "tick_interval_seconds",
            "Wall time between consecutive tick starts",
            tick_interval.clone(),
        );
        registry.register(
            "frame_encode_seconds",
            "Wall time encoding one fabric's frame",
            frame_encode.clone(),
        );
        registry.register(
            "frames_sent",
            "Particle frames written to clients",
            frames_sent.clone(),
        );
        registry.register(
            "frames_dropped",
            "Particle frames dropped because a client's queue was full",
            frames_dropped.clone(),
        );
        registry.register(
            "bytes_out",
            "Bytes of WebSocket payload written to clients",
            bytes_out.clone(),
        );
        registry.register(
            "commands_accepted",
            "Client commands acknowledged",
            commands_accepted.clone(),
        );
        registry.register(
            "commands_rejected",
            "Client messages answered with an error",
            commands_rejected.clone(),
        );
        registry.register(
            "connections_refused",
            "WebSocket handshakes refused (token, origin, limits)",
            connections_refused.clone(),
        );
        Metrics {
            registry,
            sessions,
            clients,
            particles,
            ticks,
            tick_overruns,
            tick_realtime,
            rollbacks,
            tick_duration,
            tick_interval,
            frame_encode,
            frames_sent,
            frames_dropped,
            bytes_out,
            commands_accepted,
            commands_rejected,
            connections_refused,
            rerun_frames,
            rerun_frames_dropped,
            rerun_streams,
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
