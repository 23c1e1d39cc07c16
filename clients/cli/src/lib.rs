//! # twill-client
//!
//! A Rust client of the twill WebSocket API: connect with a token, send
//! commands and wait for their acks, and follow the session's state — the
//! fabrics, their torn links (from `Welcome` and `LinkEdits`) and their
//! particle positions (decoded from `Frame`s with [`twill_proto::codec`]).
//! The end-to-end tests and the `twill-client` command line use it.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};
use futures_util::{SinkExt, StreamExt};
use prost::Message as _;
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};
use twill_proto::codec::FrameDecoder;
use twill_proto::v1 as pb;

pub use pb::client_message::Command;
pub use pb::server_message::Body;

pub type Socket = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// What a client knows of one fabric.
#[derive(Default)]
pub struct FabricView {
    pub info: pb::FabricInfo,
    pub torn_weft: BTreeSet<u32>,
    pub torn_warp: BTreeSet<u32>,
    /// A garment's torn stitches (seam links).
    pub torn_seam: BTreeSet<u32>,
    /// Positions of the last decoded frame (weft particles, then warp).
    pub positions: Vec<[f32; 3]>,
    pub last_frame: Option<pb::Frame>,
    /// A garment's last fit map (`Subscribe.fit_map`): its tick and its five
    /// planes (warp, weft and bias strain, pressure in Pa, gap in m).
    pub fit: Option<(u64, Vec<Vec<f32>>)>,
    decoder: FrameDecoder,
}

impl FabricView {
    fn new(info: pb::FabricInfo) -> FabricView {
        let mut v = FabricView {
            info,
            ..Default::default()
        };
        if let Some(t) = v.info.torn.take() {
            v.torn_weft = t.weft.into_iter().collect();
            v.torn_warp = t.warp.into_iter().collect();
            v.torn_seam = t.seam.into_iter().collect();
        }
        v
    }

    /// Position of weave point `(s, t)`: the pair's midpoint (pair model) or
    /// the particle (single model).
    pub fn point(&self, s: u32, t: u32) -> Option<[f32; 3]> {
        let m = self.info.warp_count;
        let count = (m * self.info.weft_count) as usize;
        let i = (t * m + s) as usize;
        let a = *self.positions.get(i)?;
        match self.positions.get(count + i) {
            Some(b) => Some(std::array::from_fn(|k| 0.5 * (a[k] + b[k]))),
            None => Some(a),
        }
    }
}

/// A geometry stream of one fabric, decoded.
#[derive(Default, Clone)]
pub struct GeometryView {
    pub topology_id: u64,
    pub topology: Option<pb::Topology>,
    /// Decoded topology: triangle indices and RGBA colours.
    pub indices: Vec<u32>,
    pub colors: Vec<[u8; 4]>,
    /// The last frame's vertices (triangle vertices, then line vertices) and
    /// triangle normals.
    pub positions: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
    pub tick: u64,
    /// Frames received, and how many of them carried a topology.
    pub frames: u64,
    pub topologies: u64,
    pub grid: Option<twill_proto::codec::Grid>,
}

fn inflate(data: &[u8], limit: usize) -> Result<Vec<u8>> {
    miniz_oxide::inflate::decompress_to_vec_zlib_with_limit(data, limit)
        .map_err(|e| anyhow!("zlib: {:?}", e.status))
}

impl GeometryView {
    fn apply(&mut self, g: &pb::GeometryFrame) -> Result<()> {
        if let Some(t) = &g.topology {
            let idx = inflate(&t.indices, 4 * t.index_count as usize + 16)?;
            self.indices = idx
                .chunks_exact(4)
                .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            let n = (t.triangle_vertices + t.line_vertices) as usize;
            let col = inflate(&t.colors, 4 * n + 16)?;
            self.colors = col
                .chunks_exact(4)
                .map(|c| [c[0], c[1], c[2], c[3]])
                .collect();
            self.topology = Some(t.clone());
            self.topology_id = g.topology_id;
            self.topologies += 1;
        }
        if g.topology_id != self.topology_id || self.topology.is_none() {
            bail!("geometry frame of topology {} without it", g.topology_id);
        }
        let n = g.vertex_count as usize;
        let v3 = |v: &Option<pb::Vec3>| v.as_ref().map_or([0.0; 3], |v| [v.x, v.y, v.z]);
        let grid = twill_proto::codec::Grid {
            min: v3(&g.grid_min),
            max: v3(&g.grid_max),
        };
        let q = twill_proto::codec::decode_q(&g.positions, n, n, 1, 1, None)?;
        self.positions = grid.dequantize(&q);
        let tri = self
            .topology
            .as_ref()
            .map_or(0, |t| t.triangle_vertices as usize);
        let nb = inflate(&g.normals, 3 * tri + 16)?;
        self.normals = nb
            .chunks_exact(3)
            .map(|c| {
                [
                    c[0] as i8 as f32 / 127.0,
                    c[1] as i8 as f32 / 127.0,
                    c[2] as i8 as f32 / 127.0,
                ]
            })
            .collect();
        self.grid = Some(grid);
        self.tick = g.tick;
        self.frames += 1;
        Ok(())
    }
}

/// A connected client.
pub struct Client {
    socket: Socket,
    seq: u32,
    buffered: VecDeque<pb::ServerMessage>,
    pub welcome: pb::Welcome,
    pub fabrics: BTreeMap<u32, FabricView>,
    /// Frames that could not be decoded (a delta whose keyframe was lost).
    pub undecodable_frames: u64,
    /// Geometry streams by fabric.
    pub geometry: BTreeMap<u32, GeometryView>,
}

/// The WebSocket URL of a session on a server at `http://addr`.
pub fn session_url(addr: &str, session: &str, token: &str, name: &str) -> String {
    format!(
        "ws://{addr}{}?token={token}&name={name}",
        twill_proto::ws_path(session)
    )
}

impl Client {
    /// Connects and reads the `Welcome`.
    pub async fn connect(url: &str) -> Result<Client> {
        let (socket, _) = tokio_tungstenite::connect_async(url)
            .await
            .with_context(|| format!("connecting to {url}"))?;
        let mut c = Client {
            socket,
            seq: 0,
            buffered: VecDeque::new(),
            welcome: pb::Welcome::default(),
            fabrics: BTreeMap::new(),
            undecodable_frames: 0,
            geometry: BTreeMap::new(),
        };
        match c.read().await?.body {
            Some(Body::Welcome(w)) => {
                for f in &w.fabrics {
                    c.fabrics.insert(f.fabric_id, FabricView::new(f.clone()));
                }
                c.welcome = w;
            }
            other => bail!("expected Welcome first, got {other:?}"),
        }
        Ok(c)
    }

    pub fn id(&self) -> u32 {
        self.welcome.client_id
    }

    /// Sends a command; returns its seq.
    pub async fn send(&mut self, command: Command) -> Result<u32> {
        self.seq += 1;
        let msg = pb::ClientMessage {
            seq: self.seq,
            command: Some(command),
        };
        self.send_raw(msg.encode_to_vec()).await?;
        Ok(self.seq)
    }

    /// Sends arbitrary bytes as one binary message.
    pub async fn send_raw(&mut self, bytes: Vec<u8>) -> Result<()> {
        self.socket
            .send(Message::Binary(bytes.into()))
            .await
            .context("sending")
    }

    pub async fn send_text(&mut self, text: &str) -> Result<()> {
        self.socket
            .send(Message::Text(text.into()))
            .await
            .context("sending")
    }

    /// Sends a command and waits for its answer: `Ok(ack)` or `Err(error)`.
    /// Messages that arrive meanwhile are kept for [`Client::next`].
    pub async fn request(
        &mut self,
        command: Command,
    ) -> Result<std::result::Result<pb::Ack, pb::Error>> {
        let seq = self.send(command).await?;
        self.answer(seq).await
    }

    /// Waits for the ack or error of `seq`.
    pub async fn answer(&mut self, seq: u32) -> Result<std::result::Result<pb::Ack, pb::Error>> {
        let answers = |m: &pb::ServerMessage| {
            matches!(&m.body, Some(Body::Ack(a)) if a.seq == seq)
                || matches!(&m.body, Some(Body::Error(e)) if e.seq == seq)
        };
        if let Some(i) = self.buffered.iter().position(answers) {
            match self.buffered.remove(i).and_then(|m| m.body) {
                Some(Body::Ack(a)) => return Ok(Ok(a)),
                Some(Body::Error(e)) => return Ok(Err(e)),
                _ => unreachable!("matched an answer"),
            }
        }
        loop {
            let msg = self.read().await?;
            match &msg.body {
                Some(Body::Ack(a)) if a.seq == seq => return Ok(Ok(a.clone())),
                Some(Body::Error(e)) if e.seq == seq => return Ok(Err(e.clone())),
                _ => self.buffered.push_back(msg),
            }
        }
    }

    /// Like [`Client::request`], failing unless acked.
    pub async fn ok(&mut self, command: Command) -> Result<pb::Ack> {
        match self.request(command).await? {
            Ok(a) => Ok(a),
            Err(e) => Err(anyhow!(
                "refused: {:?} {} {}",
                pb::ErrorCode::try_from(e.code),
                e.field,
                e.message
            )),
        }
    }

    /// The next message (buffered first).
    pub async fn next(&mut self) -> Result<pb::ServerMessage> {
        match self.buffered.pop_front() {
            Some(m) => Ok(m),
            None => self.read().await,
        }
    }

    /// The next message within `timeout`, or `None`.
    pub async fn next_within(&mut self, timeout: Duration) -> Result<Option<pb::ServerMessage>> {
        match tokio::time::timeout(timeout, self.next()).await {
            Ok(m) => m.map(Some),
            Err(_) => Ok(None),
        }
    }

    /// Reads until a frame of `fabric` that decodes, and returns its tick.
    pub async fn next_frame(&mut self, fabric: u32) -> Result<u64> {
        loop {
            if let Some(Body::Frame(f)) = self.next().await?.body
                && f.fabric_id == fabric
                && self
                    .fabrics
                    .get(&fabric)
                    .is_some_and(|v| v.last_frame.as_ref().is_some_and(|l| l.tick == f.tick))
            {
                return Ok(f.tick);
            }
        }
    }

    /// Reads frames of `fabric` until one of tick ≥ `tick`.
    pub async fn frame_at(&mut self, fabric: u32, tick: u64) -> Result<u64> {
        loop {
            let t = self.next_frame(fabric).await?;
            if t >= tick {
                return Ok(t);
            }
        }
    }

    /// Reads one message from the socket and folds it into the state.
    async fn read(&mut self) -> Result<pb::ServerMessage> {
        loop {
            let msg = self
                .socket
                .next()
                .await
                .ok_or_else(|| anyhow!("connection closed"))?
                .context("reading")?;
            let bytes = match msg {
                Message::Binary(b) => b,
                Message::Close(c) => bail!("closed by server: {c:?}"),
                _ => continue,
            };
            let msg =
                pb::ServerMessage::decode(bytes.as_ref()).context("decoding a ServerMessage")?;
            self.fold(&msg);
            return Ok(msg);
        }
    }

    /// Reads until the server closes; returns the close frame's code and reason.
    pub async fn closed(&mut self) -> Result<(u16, String)> {
        loop {
            match self.socket.next().await {
                None => bail!("connection dropped without a close frame"),
                Some(Err(e)) => bail!("connection error: {e}"),
                Some(Ok(Message::Close(Some(c)))) => {
                    return Ok((c.code.into(), c.reason.to_string()));
                }
                Some(Ok(Message::Close(None))) => return Ok((1005, String::new())),
                Some(Ok(_)) => {}
            }
        }
    }

    fn fold(&mut self, msg: &pb::ServerMessage) {
        let outcome_fabric = |fabrics: &mut BTreeMap<u32, FabricView>, o: &Option<pb::Outcome>| {
            if let Some(info) = o.as_ref().and_then(|o| o.fabric.clone()) {
                match fabrics.get_mut(&info.fabric_id) {
                    Some(v) => {
                        let torn = v.info.torn.take();
                        v.info = pb::FabricInfo { torn, ..info };
                    }
                    None => {
                        fabrics.insert(info.fabric_id, FabricView::new(info));
                    }
                }
            }
        };
        match &msg.body {
            Some(Body::Ack(a)) => outcome_fabric(&mut self.fabrics, &a.outcome),
            Some(Body::Event(e)) => {
                if let Some(pb::event::What::Command(c)) = &e.what
                    && let Some(Command::RemoveFabric(r)) = &c.command
                {
                    self.fabrics.remove(&r.fabric_id);
                }
                outcome_fabric(&mut self.fabrics, &e.outcome)
            }
            Some(Body::LinkEdits(l)) => {
                if let Some(v) = self.fabrics.get_mut(&l.fabric_id) {
                    if l.reset {
                        v.torn_weft.clear();
                        v.torn_warp.clear();
                        v.torn_seam.clear();
                    }
                    if let Some(t) = &l.torn {
                        v.torn_weft.extend(&t.weft);
                        v.torn_warp.extend(&t.warp);
                        v.torn_seam.extend(&t.seam);
                    }
                    if let Some(m) = &l.mended {
                        for (set, ids) in [
                            (&mut v.torn_weft, &m.weft),
                            (&mut v.torn_warp, &m.warp),
                            (&mut v.torn_seam, &m.seam),
                        ] {
                            ids.iter().for_each(|i| {
                                set.remove(i);
                            });
                        }
                    }
                }
            }
            Some(Body::Geometry(g))
                if self
                    .geometry
                    .entry(g.fabric_id)
                    .or_default()
                    .apply(g)
                    .is_err() =>
            {
                self.undecodable_frames += 1;
            }
            Some(Body::Frame(f)) => {
                if let Some(v) = self.fabrics.get_mut(&f.fabric_id) {
                    match v.decoder.decode(f) {
                        Ok(p) => {
                            v.positions = p;
                            v.last_frame = Some(pb::Frame {
                                data: Vec::new(),
                                ..f.clone()
                            });
                        }
                        Err(_) => self.undecodable_frames += 1,
                    }
                }
            }
            Some(Body::FitFrame(f)) => {
                if let Some(v) = self.fabrics.get_mut(&f.fabric_id) {
                    let decoded = twill_proto::codec::decode_planes(
                        &f.data,
                        &f.min,
                        &f.max,
                        f.point_count as usize,
                        f.row_length as usize,
                        f.predictor,
                    );
                    match decoded {
                        Ok(planes) => v.fit = Some((f.tick, planes)),
                        Err(_) => self.undecodable_frames += 1,
                    }
                }
            }
            _ => {}
        }
    }

    pub async fn close(mut self) -> Result<()> {
        self.socket.close(None).await.context("closing")
    }
}

/// Shorthands for commands.
pub mod cmd {
    use super::{Command, pb};

    pub fn v3(x: f32, y: f32, z: f32) -> Option<pb::Vec3> {
        Some(pb::Vec3 { x, y, z })
    }

    /// An `m × m` fabric hanging with its top edge pinned, its top-left
    /// corner at `origin`; other fields by struct update.
    pub fn hanging(m: u32, origin: [f32; 3]) -> pb::CreateFabric {
        pb::CreateFabric {
            warp_count: m,
            weft_count: m,
            placement: Some(pb::Placement {
                kind: pb::PlacementKind::Hanging as i32,
                origin: v3(origin[0], origin[1], origin[2]),
                rotation: None,
            }),
            pin_edge: pb::Edge::Top as i32,
            ..Default::default()
        }
    }

    pub fn subscribe_all(rate_hz: f32) -> Command {
        Command::Subscribe(pb::Subscribe {
            fabric_ids: vec![],
            rate_hz,
            ..Default::default()
        })
    }

    pub fn pin(fabric_id: u32, s: u32, t: u32, target: Option<pb::Vec3>) -> Command {
        Command::Pin(pb::Pin {
            fabric_id,
            s,
            t,
            target,
            ..Default::default()
        })
    }

    pub fn cut(fabric_id: u32, points: &[[f32; 3]]) -> Command {
        Command::Tear(pb::Tear {
            fabric_id,
            how: Some(pb::tear::How::Cut(pb::Cut {
                points: points
                    .iter()
                    .map(|p| pb::Vec3 {
                        x: p[0],
                        y: p[1],
                        z: p[2],
                    })
                    .collect(),
                direction: None,
            })),
        })
    }
}
