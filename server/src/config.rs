//! Server configuration: built-in defaults, overridden by an optional TOML
//! file, overridden by environment variables and flags (clap reads both).
//! Every field's default is documented here and in the README.

use std::net::SocketAddr;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use serde::{Deserialize, Serialize};

/// Limits, as the named constants their defaults are.
pub mod limits {
    /// Largest client message, bytes (a WIF file fits; a frame of commands does not).
    pub const MAX_MESSAGE_BYTES: u32 = 1 << 20;
    /// Particles per session: two 512² pair fabrics.
    pub const MAX_PARTICLES_PER_SESSION: u64 = 2 * 2 * 512 * 512;
    /// Particles over all sessions of the server.
    pub const MAX_PARTICLES_PER_SERVER: u64 = 4 * MAX_PARTICLES_PER_SESSION;
    /// Sustained commands per second per client (a drag at 120 Hz fits).
    pub const COMMANDS_PER_SECOND: u32 = 200;
    /// Commands a client may send at once before the rate applies.
    pub const COMMAND_BURST: u32 = 400;
    /// Clients per session.
    pub const MAX_CLIENTS_PER_SESSION: u32 = 256;
    /// Frames queued per client before the oldest is dropped.
    pub const FRAME_QUEUE: usize = 4;
    /// Acks, errors and events queued per client before it is disconnected as too slow.
    pub const CONTROL_QUEUE: usize = 8192;
    /// Refusals in a row (rate limit, malformed) after which a client is disconnected.
    pub const MAX_REFUSALS_IN_A_ROW: u32 = 1000;
    /// Bytes of acks, errors and events queued per client before it is
    /// disconnected as too slow: 16 MiB holds several large edits' echoes
    /// (a WIF is at most `MAX_MESSAGE_BYTES`) and bounds 256 slow clients
    /// to 4 GiB at the very worst.
    pub const CONTROL_QUEUE_BYTES: usize = 16 << 20;
    /// Bytes of commands waiting for a session's tick (all its clients):
    /// past it a command is refused as busy. 64 MiB is 64 full-size
    /// messages, more than a session applies in a second.
    pub const INBOX_BYTES: usize = 64 << 20;
    /// Fabrics per session: a try-on scene has a garment's panels and a
    /// few test swatches; each fabric's draft goes in every `Welcome`.
    pub const MAX_FABRICS_PER_SESSION: u32 = 32;
    /// Pins per fabric: both edges of the largest fabric (2 × 2048 weave
    /// points) and then some for drags.
    pub const MAX_PINS_PER_FABRIC: u32 = 8192;
    /// Colliders per session: the GPU backend's collider block
    /// (`twill_sim::scene::MAX_COLLIDERS`); both backends hold this one limit.
    pub const MAX_COLLIDERS_PER_SESSION: u32 = twill_sim::scene::MAX_COLLIDERS as u32;
    /// Cells of a fabric's weave repeat (ends × picks): 512 × 512 covers
    /// jacquard-size WIF drafts; every `Welcome` carries each fabric's
    /// repeat at a byte per cell.
    pub const MAX_DRAFT_CELLS: u64 = 512 * 512;
    /// Crossing tests one cut may cost (`twill_sim::cut::MAX_CUT_WORK`,
    /// about a tick of one core); a costlier cut is refused, nothing torn.
    pub const MAX_CUT_WORK: u64 = twill_sim::cut::MAX_CUT_WORK;
    /// Links a session's cuts may visit per second (each cut visits every
    /// link of its fabric, ~50 ns each on one core here: 2 M is a tenth
    /// of a core). A cut is let through while the budget is positive and
    /// may take it into debt, so a fabric of any size can be cut, just
    /// not at 200 cuts a second.
    pub const CUT_LINKS_PER_SECOND: u64 = 2_000_000;
    /// Bytes one `.rrd` recording may grow to before it is stopped.
    pub const MAX_RECORDING_BYTES: u64 = 1 << 30;
    /// Open connections (HTTP and WebSocket) over the whole server.
    pub const MAX_CONNECTIONS: u32 = 2048;
    /// Seconds a client has to send its request headers.
    pub const HEADER_READ_TIMEOUT_S: f32 = 10.0;
    /// Seconds a WebSocket may stay silent (no message, no pong to our
    /// pings, sent every third of it) before it is closed and its slot freed.
    pub const IDLE_TIMEOUT_S: f32 = 60.0;
    /// Largest body file a client uploads (`PUT …/bodies/{name}`), bytes:
    /// a 70k-triangle GLB is ~1.3 MB, a 500k-triangle scan as GLB ~10 MB.
    pub const MAX_BODY_BYTES: u32 = 16 << 20;
    /// Bodies per session: each holds its mesh and a distance grid of at
    /// most 16 M samples (~18 MiB for the mannequin at 4 mm).
    pub const MAX_BODIES_PER_SESSION: u32 = 8;
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Limits {
    pub max_message_bytes: u32,
    pub max_particles_per_session: u64,
    pub max_particles_per_server: u64,
    pub commands_per_second: u32,
    pub command_burst: u32,
    pub max_clients_per_session: u32,
    pub frame_queue: usize,
    pub control_queue: usize,
    pub max_refusals_in_a_row: u32,
    pub control_queue_bytes: usize,
    pub inbox_bytes: usize,
    pub max_fabrics_per_session: u32,
    pub max_pins_per_fabric: u32,
    pub max_colliders_per_session: u32,
    pub max_draft_cells: u64,
    pub max_cut_work: u64,
    pub cut_links_per_second: u64,
    pub max_recording_bytes: u64,
    pub max_connections: u32,
    pub header_read_timeout_s: f32,
    pub idle_timeout_s: f32,
    pub max_body_bytes: u32,
    pub max_bodies_per_session: u32,
}

impl Default for Limits {
    fn default() -> Self {
        use limits::*;
        Limits {
            max_message_bytes: MAX_MESSAGE_BYTES,
            max_particles_per_session: MAX_PARTICLES_PER_SESSION,
            max_particles_per_server: MAX_PARTICLES_PER_SERVER,
            commands_per_second: COMMANDS_PER_SECOND,
            command_burst: COMMAND_BURST,
            max_clients_per_session: MAX_CLIENTS_PER_SESSION,
            frame_queue: FRAME_QUEUE,
            control_queue: CONTROL_QUEUE,
            max_refusals_in_a_row: MAX_REFUSALS_IN_A_ROW,
            control_queue_bytes: CONTROL_QUEUE_BYTES,
            inbox_bytes: INBOX_BYTES,
            max_fabrics_per_session: MAX_FABRICS_PER_SESSION,
            max_pins_per_fabric: MAX_PINS_PER_FABRIC,
            max_colliders_per_session: MAX_COLLIDERS_PER_SESSION,
            max_draft_cells: MAX_DRAFT_CELLS,
            max_cut_work: MAX_CUT_WORK,
            cut_links_per_second: CUT_LINKS_PER_SECOND,
            max_recording_bytes: MAX_RECORDING_BYTES,
            max_connections: MAX_CONNECTIONS,
            header_read_timeout_s: HEADER_READ_TIMEOUT_S,
            idle_timeout_s: IDLE_TIMEOUT_S,
            max_body_bytes: MAX_BODY_BYTES,
            max_bodies_per_session: MAX_BODIES_PER_SESSION,
        }
    }
}

impl Limits {
    pub fn validate(&self) -> Result<()> {
        if self.frame_queue == 0 || self.control_queue == 0 {
            anyhow::bail!("limits.frame_queue and limits.control_queue must be at least 1");
        }
        if self.control_queue_bytes < 2 * self.max_message_bytes as usize {
            anyhow::bail!(
                "limits.control_queue_bytes = {} must hold two messages of limits.max_message_bytes",
                self.control_queue_bytes
            );
        }
        if self.inbox_bytes < self.max_message_bytes as usize {
            anyhow::bail!("limits.inbox_bytes must hold one message of limits.max_message_bytes");
        }
        let most = (crate::body::MAX_BODY_FILE_BYTES as u64).min(self.inbox_bytes as u64);
        if u64::from(self.max_body_bytes) > most {
            anyhow::bail!(
                "limits.max_body_bytes = {} is over {most} (limits.inbox_bytes, and the body reader's limit)",
                self.max_body_bytes
            );
        }
        let colliders = twill_sim::scene::MAX_COLLIDERS as u32;
        if self.max_colliders_per_session > colliders {
            anyhow::bail!(
                "limits.max_colliders_per_session = {} is over the {colliders} both backends hold",
                self.max_colliders_per_session
            );
        }
        if self.max_fabrics_per_session == 0 || self.max_connections == 0 {
            anyhow::bail!(
                "limits.max_fabrics_per_session and limits.max_connections must be at least 1"
            );
        }
        for (name, s) in [
            ("header_read_timeout_s", self.header_read_timeout_s),
            ("idle_timeout_s", self.idle_timeout_s),
        ] {
            if !(s.is_finite() && (0.1..=86400.0).contains(&s)) {
                anyhow::bail!("limits.{name} = {s} is outside 0.1..=86400 seconds");
            }
        }
        Ok(())
    }
}

/// Rerun streams (README "Rerun").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RerunConfig {
    /// Stream every session to Rerun from its start: `connect[:URL]` (a
    /// running viewer), `serve[:HOST:PORT]` (host a gRPC server; each further
    /// session takes the next port), `save:PATH.rrd` (`{session}` in PATH is
    /// the session's name; without it, sessions after the first get
    /// `-NAME` before `.rrd`). Default none: only `AttachRerun` starts one.
    pub stream: Option<String>,
    /// Host `serve` binds for `AttachRerun { serve_port }` (default
    /// 127.0.0.1: viewers on this machine only).
    pub bind: String,
    /// History a `serve` stream keeps for late viewers (default 512MiB).
    pub memory_limit: String,
    /// What is logged: geometry scale and colours (default panel mesh,
    /// colours by yarn, every tick).
    pub log: twill_rerun::Options,
    /// Viewer URLs a client's `AttachRerun { connect_url }` may make the
    /// server connect to, exactly as written (`"*"`: any). Default none: a
    /// client cannot make the server open connections; the operator's
    /// `--rerun connect:URL` is not affected.
    pub allow_connect: Vec<String>,
    /// Ports a client's `AttachRerun { serve_port }` may open on `bind`.
    /// Default none: a client cannot open listeners.
    pub allow_serve_ports: Vec<u16>,
}

impl Default for RerunConfig {
    fn default() -> Self {
        RerunConfig {
            stream: None,
            bind: "127.0.0.1".into(),
            memory_limit: "512MiB".into(),
            log: twill_rerun::Options::default(),
            allow_connect: Vec::new(),
            allow_serve_ports: Vec::new(),
        }
    }
}

/// The demo session created at start.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DemoConfig {
    /// Create it (default true).
    pub enabled: bool,
    /// Weave points per side of its fabric (default 64).
    pub size: u32,
    /// Tokens; unset: random ones, printed at start.
    pub viewer_token: Option<String>,
    pub editor_token: Option<String>,
    /// A scenario file (`server/scenarios/`) the demo session runs instead
    /// of the curtain: its bodies, and its commands at their times.
    pub scenario: Option<PathBuf>,
}

impl Default for DemoConfig {
    fn default() -> Self {
        DemoConfig {
            enabled: true,
            size: 64,
            viewer_token: None,
            editor_token: None,
            scenario: None,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Listen address (default 127.0.0.1:7878; port 0 picks a free one).
    pub addr: SocketAddr,
    /// Session tick rate, Hz (default 60).
    pub tick_rate_hz: f32,
    /// Browser origins allowed to open a WebSocket besides the server's own
    /// (an `Origin` whose host:port is the request's `Host`). Default none.
    /// `"*"` allows every origin.
    pub allowed_origins: Vec<String>,
    /// Most ticks between particle keyframes (default 60: one a second);
    /// a paused session counts its idle ticks too. A delta that codes
    /// larger than its keyframe brings the next one sooner.
    pub keyframe_interval_ticks: u32,
    /// zlib level of frame data, 1 (fast) ..= 9 (small); default 1. It
    /// sets the string search of geometry frames; particle frames search
    /// for runs only (see `twill_proto::codec::encode_values`), which no
    /// level changes.
    pub frame_compression_level: u8,
    /// Directory of the built browser viewer, served at `/` (default: the
    /// source tree's `clients/web/dist`, which `scripts/run` builds).
    pub web_root: PathBuf,
    /// Where sessions are saved (snapshot + journal per session) and restored
    /// from at start. Default none: sessions live in memory only.
    pub state_dir: Option<PathBuf>,
    /// Seconds between snapshots of a saved session (default 10); accepted
    /// edits are journaled in between.
    pub snapshot_interval_s: f32,
    /// A saved session whose journal grows past this many bytes snapshots
    /// early (default 32 MiB), so a client streaming large edits (poses of
    /// a whole body, 200 a second) cannot fill the disk between snapshots.
    pub journal_snapshot_bytes: u64,
    /// This instance's name in metrics and logs (default: the host name).
    pub instance_id: String,
    /// The URL clients reach this instance at, when it differs from the
    /// listen address (behind a gateway), e.g. `https://fabric.example.com`.
    pub public_url: Option<String>,
    /// Bearer token for `POST /v1/sessions` (creating sessions). Default
    /// none: only the demo session (and saved ones) exist.
    pub admin_token: Option<String>,
    pub limits: Limits,
    pub demo: DemoConfig,
    pub rerun: RerunConfig,
    /// Solver backend: `auto` (a hardware GPU when Vulkan has one, else the
    /// CPU), `cpu`, or `gpu` (any Vulkan adapter, software included; an
    /// error without one). Default `auto`.
    pub backend: crate::backend::BackendKind,
    /// Scheduling of the session threads and the solver's thread pool:
    /// `realtime` (`SCHED_FIFO` where the process may, else normal, said in
    /// the start-up log and `twill_tick_realtime`; for a dedicated server)
    /// or `normal`. Default `normal`.
    pub tick_priority: crate::priority::TickPriority,
    /// Solver method of new sessions: `capped` (explicit springs, the
    /// default) or `faithful` (each material's real stiffness, as
    /// constraints; `SimParams::faithful()`). The faithful solver runs on
    /// the CPU whatever `backend` says: the GPU backend has the capped one
    /// only.
    pub solver: twill_sim::Method,
}

fn parse_method(name: &str) -> Result<twill_sim::Method, String> {
    twill_sim::Method::parse(name).ok_or_else(|| format!("{name:?}: expected capped or faithful"))
}

/// The host name (`/etc/hostname`, `$HOSTNAME`), or "twill".
pub fn default_instance_id() -> String {
    std::fs::read_to_string("/etc/hostname")
        .ok()
        .map(|s| s.trim().to_owned())
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "twill".to_owned())
}

/// Where `npm run build` in `clients/web` puts the viewer.
pub fn default_web_root() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../clients/web/dist"))
}

impl Default for Config {
    fn default() -> Self {
        Config {
            addr: SocketAddr::from(([127, 0, 0, 1], 7878)),
            tick_rate_hz: 60.0,
            allowed_origins: Vec::new(),
            keyframe_interval_ticks: 60,
            frame_compression_level: 1,
            web_root: default_web_root(),
            state_dir: None,
            snapshot_interval_s: 10.0,
            journal_snapshot_bytes: 32 << 20,
            instance_id: default_instance_id(),
            public_url: None,
            admin_token: None,
            limits: Limits::default(),
            demo: DemoConfig::default(),
            rerun: RerunConfig::default(),
            backend: crate::backend::BackendKind::Auto,
            tick_priority: crate::priority::TickPriority::Normal,
            solver: twill_sim::Method::Capped,
        }
    }
}

/// `twill serve` flags. Each also reads an environment variable.
#[derive(Args, Debug, Default, Clone)]
pub struct ServeArgs {
    /// Listen address [default 127.0.0.1:7878].
    #[arg(long, env = "TWILL_ADDR")]
    pub addr: Option<SocketAddr>,
    /// Solver backend: auto, cpu or gpu [default auto].
    #[arg(long, env = "TWILL_BACKEND")]
    pub backend: Option<crate::backend::BackendKind>,
    /// Tick threads' scheduling: realtime or normal [default normal].
    #[arg(long, env = "TWILL_TICK_PRIORITY")]
    pub tick_priority: Option<crate::priority::TickPriority>,
    /// TOML configuration file (fields as in `Config`; flags and environment win).
    #[arg(long, env = "TWILL_CONFIG")]
    pub config: Option<PathBuf>,
    /// Session tick rate, Hz [default 60].
    #[arg(long, env = "TWILL_TICK_RATE")]
    pub tick_rate: Option<f32>,
    /// Solver method of new sessions: capped or faithful [default capped].
    #[arg(long, env = "TWILL_SOLVER", value_parser = parse_method)]
    pub solver: Option<twill_sim::Method>,
    /// Extra allowed browser origins, comma separated.
    #[arg(long, env = "TWILL_ALLOWED_ORIGINS", value_delimiter = ',')]
    pub allowed_origin: Vec<String>,
    /// Weave points per side of the demo fabric [default 64].
    #[arg(long, env = "TWILL_DEMO_SIZE")]
    pub demo_size: Option<u32>,
    /// A scenario file the demo session runs instead of the curtain (its
    /// bodies, its commands at their times; its solver unless --solver).
    #[arg(long, env = "TWILL_DEMO_SCENARIO")]
    pub demo_scenario: Option<PathBuf>,
    /// Directory of the built browser viewer [default: clients/web/dist].
    #[arg(long, env = "TWILL_WEB_ROOT")]
    pub web_root: Option<PathBuf>,
    /// Save sessions here and restore them at start [default: not saved].
    #[arg(long, env = "TWILL_STATE_DIR")]
    pub state_dir: Option<PathBuf>,
    /// This instance's name in metrics and logs [default: host name].
    #[arg(long, env = "TWILL_INSTANCE_ID")]
    pub instance_id: Option<String>,
    /// The public base URL printed and listed for clients (behind a gateway).
    #[arg(long, env = "TWILL_PUBLIC_URL")]
    pub public_url: Option<String>,
    /// Bearer token that allows `POST /v1/sessions` [default: none, disabled].
    #[arg(long, env = "TWILL_ADMIN_TOKEN")]
    pub admin_token: Option<String>,
    /// Start without the demo session.
    #[arg(long, env = "TWILL_NO_DEMO")]
    pub no_demo: bool,
    /// Demo session viewer token [default: random].
    #[arg(long, env = "TWILL_VIEWER_TOKEN")]
    pub viewer_token: Option<String>,
    /// Demo session editor token [default: random].
    #[arg(long, env = "TWILL_EDITOR_TOKEN")]
    pub editor_token: Option<String>,
    /// Stream every session to Rerun: connect[:URL] | serve[:HOST:PORT] |
    /// save:PATH.rrd [default: none].
    #[arg(long, env = "TWILL_RERUN")]
    pub rerun: Option<String>,
    /// Geometry in the Rerun stream: panel, yarn, fiber or none [default panel].
    #[arg(long, env = "TWILL_RERUN_SCALE")]
    pub rerun_scale: Option<String>,
}

/// `panel`, `yarn`, `fiber` or `none`.
pub fn parse_scale(s: &str) -> Result<Option<twill_sim::tessellate::Scale>> {
    use twill_sim::tessellate::Scale;
    Ok(match s {
        "panel" => Some(Scale::Panel),
        "yarn" => Some(Scale::Yarn),
        "fiber" => Some(Scale::Fiber),
        "none" => None,
        _ => anyhow::bail!("scale `{s}`: expected panel, yarn, fiber or none"),
    })
}

impl ServeArgs {
    /// The configuration these flags, the environment and the file give.
    pub fn resolve(&self) -> Result<Config> {
        let mut config = match &self.config {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("reading {}", path.display()))?;
                toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?
            }
            None => Config::default(),
        };
        if let Some(a) = self.addr {
            config.addr = a;
        }
        if let Some(b) = self.backend {
            config.backend = b;
        }
        if let Some(p) = self.tick_priority {
            config.tick_priority = p;
        }
        if let Some(r) = self.tick_rate {
            config.tick_rate_hz = r;
        }
        if let Some(m) = self.solver {
            config.solver = m;
        }
        config.allowed_origins.extend(
            self.allowed_origin
                .iter()
                .filter(|o| !o.is_empty())
                .cloned(),
        );
        if let Some(s) = self.demo_size {
            config.demo.size = s;
        }
        if self.demo_scenario.is_some() {
            config.demo.scenario = self.demo_scenario.clone();
        }
        if let Some(path) = config
            .demo
            .scenario
            .as_ref()
            .filter(|_| self.solver.is_none())
        {
            config.solver = crate::scenario::Scenario::load(path)?.solver;
        }
        if let Some(w) = &self.web_root {
            config.web_root = w.clone();
        }
        if self.state_dir.is_some() {
            config.state_dir = self.state_dir.clone();
        }
        if let Some(i) = &self.instance_id {
            config.instance_id = i.clone();
        }
        if self.public_url.is_some() {
            config.public_url = self.public_url.clone();
        }
        if self.admin_token.is_some() {
            config.admin_token = self.admin_token.clone();
        }
        if self.no_demo {
            config.demo.enabled = false;
        }
        if self.viewer_token.is_some() {
            config.demo.viewer_token = self.viewer_token.clone();
        }
        if self.editor_token.is_some() {
            config.demo.editor_token = self.editor_token.clone();
        }
        if self.rerun.is_some() {
            config.rerun.stream = self.rerun.clone();
        }
        if let Some(scale) = &self.rerun_scale {
            config.rerun.log.scale = parse_scale(scale)?;
        }
        config.validate()?;
        Ok(config)
    }
}

impl Config {
    pub fn validate(&self) -> Result<()> {
        if !crate::api::TICK_RATE_RANGE.contains(&self.tick_rate_hz) {
            anyhow::bail!("tick_rate_hz = {} is outside 1..=240", self.tick_rate_hz);
        }
        if !(1..=9).contains(&self.frame_compression_level) {
            anyhow::bail!(
                "frame_compression_level = {} is outside 1..=9",
                self.frame_compression_level
            );
        }
        if self.keyframe_interval_ticks == 0 {
            anyhow::bail!("keyframe_interval_ticks must be at least 1");
        }
        self.limits.validate()?;
        if self.journal_snapshot_bytes < 1 << 16 {
            anyhow::bail!(
                "journal_snapshot_bytes = {} must be at least 65536",
                self.journal_snapshot_bytes
            );
        }
        if !(self.snapshot_interval_s.is_finite() && self.snapshot_interval_s >= 0.1) {
            anyhow::bail!(
                "snapshot_interval_s = {} must be at least 0.1",
                self.snapshot_interval_s
            );
        }
        if let Some(stream) = &self.rerun.stream {
            stream.parse::<twill_rerun::Target>()?.validate()?;
        }
        self.rerun
            .bind
            .parse::<std::net::IpAddr>()
            .with_context(|| format!("rerun.bind = {:?} is not an IP address", self.rerun.bind))?;
        twill_rerun::rerun::MemoryLimit::parse(&self.rerun.memory_limit).map_err(|_| {
            anyhow::anyhow!(
                "rerun.memory_limit = {:?}: expected e.g. 512MiB",
                self.rerun.memory_limit
            )
        })?;
        if !(1..=600).contains(&self.rerun.log.every) {
            anyhow::bail!(
                "rerun.log.every = {} is outside 1..=600",
                self.rerun.log.every
            );
        }
        if self.demo.enabled && !(3..=1024).contains(&self.demo.size) {
            anyhow::bail!("demo.size = {} is outside 3..=1024", self.demo.size);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_demo_scenario_brings_its_solver_unless_one_is_asked_for() {
        let tryon = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/tryon.toml"));
        let args = ServeArgs {
            demo_scenario: Some(tryon),
            ..Default::default()
        };
        let config = args.resolve().unwrap();
        assert_eq!(config.solver, twill_sim::Method::Faithful);
        assert!(config.demo.scenario.is_some());
        let capped = ServeArgs {
            solver: Some(twill_sim::Method::Capped),
            ..args
        };
        assert_eq!(capped.resolve().unwrap().solver, twill_sim::Method::Capped);
    }

    #[test]
    fn the_solver_method_from_the_file_or_the_flag() {
        let dir = std::env::temp_dir().join(format!("twill-config-m-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("twill.toml");
        std::fs::write(&path, "solver = \"faithful\"\n").unwrap();
        let from_file = ServeArgs {
            config: Some(path.clone()),
            ..Default::default()
        };
        assert_eq!(
            from_file.resolve().unwrap().solver,
            twill_sim::Method::Faithful
        );
        assert_eq!(Config::default().solver, twill_sim::Method::Capped);
        assert!(parse_method("faithful").is_ok());
        let err = parse_method("implicit").unwrap_err();
        assert!(err.contains("capped or faithful"), "{err}");
        std::fs::write(&path, "solver = \"implicit\"\n").unwrap();
        assert!(from_file.resolve().is_err());
    }

    #[test]
    fn file_then_flags() {
        let dir = std::env::temp_dir().join(format!("twill-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("twill.toml");
        std::fs::write(
            &path,
            "tick_rate_hz = 30.0\n[limits]\nmax_clients_per_session = 3\n[demo]\nsize = 16\n",
        )
        .unwrap();
        let args = ServeArgs {
            config: Some(path.clone()),
            demo_size: Some(20),
            ..Default::default()
        };
        let c = args.resolve().unwrap();
        assert_eq!(
            (
                c.tick_rate_hz,
                c.limits.max_clients_per_session,
                c.demo.size
            ),
            (30.0, 3, 20)
        );
        assert_eq!(c.addr, Config::default().addr);
        std::fs::write(&path, "tick_rat = 30.0\n").unwrap();
        let err = format!("{:#}", args.resolve().unwrap_err());
        assert!(err.contains("tick_rat"), "{err}");
    }
}
