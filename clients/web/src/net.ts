// The connection to a twill session: protobuf messages over one WebSocket,
// the session state they describe, and the frame decoding the proto
// specifies (16-bit grid, planar prediction, zigzag varints, zlib).

import { create, fromBinary, toBinary, type MessageInitShape } from "@bufbuild/protobuf";
import {
  ClientMessageSchema,
  ErrorCode,
  FrameKind,
  ServerMessageSchema,
  type Ack,
  type ClientInfo,
  type ClientMessage,
  type Error as PbError,
  type Event,
  type FabricInfo,
  type FitFrame,
  type Frame,
  type GeometryFrame,
  type ServerMessage,
  type Vec3,
  type Welcome,
} from "./gen/twill/v1/twill_pb";

export * from "./gen/twill/v1/twill_pb";

export type Command = MessageInitShape<typeof ClientMessageSchema>["command"];

/** A refused command, with the server's code, field and message. */
export class Refused extends Error {
  constructor(public readonly error: PbError) {
    super(`${ErrorCode[error.code] ?? error.code}${error.field ? " " + error.field : ""}: ${error.message}`);
  }
}

async function inflate(data: Uint8Array): Promise<Uint8Array> {
  const stream = new Blob([data as BlobPart]).stream().pipeThrough(new DecompressionStream("deflate"));
  return new Uint8Array(await new Response(stream).arrayBuffer());
}

function residuals(raw: Uint8Array, count: number): Int32Array {
  const out = new Int32Array(count);
  let k = 0;
  let u = 0;
  let shift = 0;
  for (let i = 0; i < raw.length; i++) {
    const b = raw[i];
    u += (b & 0x7f) * 2 ** shift;
    shift += 7;
    if (!(b & 0x80)) {
      if (k >= count) throw new Error("frame holds more values than it says");
      out[k++] = u % 2 === 0 ? u / 2 : -(u + 1) / 2; // zigzag back to signed
      u = 0;
      shift = 0;
    }
  }
  if (k !== count) throw new Error(`frame holds ${k} values, expected ${count}`);
  return out;
}

/** The planar guess (predictor 3) of value `i` of the plane starting at `start`. */
function planar(v: Int32Array, start: number, i: number, row: number): number {
  const j = i - start;
  const s = j % row;
  const t = (j - s) / row;
  if (s === 0 && t === 0) return 0;
  if (t === 0) return v[i - 1];
  if (s === 0) return v[i - row];
  return v[i - 1] + v[i - row] - v[i - row - 1];
}

function unpredict(r: Int32Array, plane: number, row: number, predictor: number): Int32Array {
  const v = new Int32Array(r.length);
  // Predictor 4: the planar residual of every value decoded so far.
  const e = predictor === 4 ? new Int32Array(r.length) : null;
  for (let start = 0; start < r.length; start += plane) {
    const end = Math.min(start + plane, r.length);
    for (let i = start; i < end; i++) {
      const j = i - start;
      let g = 0;
      if (predictor === 1) g = j >= 1 ? v[i - 1] : 0;
      else if (predictor === 2) g = j === 0 ? 0 : j === 1 ? v[i - 1] : 2 * v[i - 1] - v[i - 2];
      else g = planar(v, start, i, row);
      if (e !== null) {
        // The planar residuals on the two diagonals above: their mean, rounded down.
        let d = 0;
        if (j >= row) {
          const s = j % row;
          const up = i - row;
          if (s > 0 && s + 1 < row) d = (e[up - 1] + e[up + 1]) >> 1;
          else if (s > 0) d = e[up - 1];
          else if (s + 1 < row) d = e[up + 1];
        }
        e[i] = d + r[i];
      }
      v[i] = g + (e !== null ? e[i] : r[i]);
    }
  }
  return v;
}

/**
 * The `count` values a frame's `data` holds (a keyframe's q, or a delta's
 * q − q_base), decoded as the proto's `Frame` comment specifies.
 */
export async function decodeValues(
  data: Uint8Array,
  count: number,
  plane: number,
  row: number,
  predictor: number,
): Promise<Int32Array> {
  if (![1, 2, 3, 4].includes(predictor)) throw new Error(`frame predictor ${predictor} is not 1, 2, 3 or 4`);
  return unpredict(residuals(await inflate(data), count), Math.max(plane, 1), Math.max(row, 1), predictor);
}

/** A decoded fit map: one value per weave point (t·m + s) per plane. */
export interface FitMap {
  tick: bigint;
  planes: Float32Array[];
  min: number[];
  max: number[];
}

/** Decodes a FitFrame as the proto's comment specifies (16-bit over each plane's range). */
export async function decodeFit(f: FitFrame): Promise<FitMap> {
  const n = f.pointCount;
  const k = f.min.length;
  if (f.max.length !== k) throw new Error(`fit frame has ${k} minima and ${f.max.length} maxima`);
  const q = await decodeValues(f.data, k * n, n, f.rowLength, f.predictor);
  const planes = f.min.map((a, j) => {
    const b = f.max[j];
    const plane = new Float32Array(n);
    for (let i = 0; i < n; i++) plane[i] = a + ((b - a) * q[j * n + i]) / 65535;
    return plane;
  });
  return { tick: f.tick, planes, min: [...f.min], max: [...f.max] };
}

/** Decodes the frames of one fabric; keeps its last keyframe. */
export class FrameDecoder {
  private keyId = -1n;
  private keyQ: Int32Array | null = null;

  /** Positions as x, y, z triples: weft particles, then warp particles. */
  async decode(f: Frame): Promise<Float32Array | null> {
    const n = f.pointCount * f.particlesPerPoint;
    const values = await decodeValues(f.data, 3 * n, f.pointCount, f.rowLength, f.predictor);
    let q = values;
    if (f.kind === FrameKind.KEY) {
      this.keyId = f.keyId;
      this.keyQ = values;
    } else {
      if (this.keyQ === null || this.keyId !== f.keyId) return null; // its keyframe was lost
      q = new Int32Array(values.length);
      for (let i = 0; i < q.length; i++) q[i] = values[i] + this.keyQ[i];
    }
    return dequantize(q, n, f.gridMin, f.gridMax);
  }
}

/** x, y, z triples from quantized planes (x of every point, then y, then z) on the grid box. */
function dequantize(q: Int32Array, n: number, min: Vec3 | undefined, max: Vec3 | undefined): Float32Array {
  const lo = [min?.x ?? 0, min?.y ?? 0, min?.z ?? 0];
  const hi = [max?.x ?? 0, max?.y ?? 0, max?.z ?? 0];
  const out = new Float32Array(3 * n);
  for (let a = 0; a < 3; a++) {
    const step = (hi[a] - lo[a]) / 65535;
    for (let i = 0; i < n; i++) out[3 * i + a] = lo[a] + q[a * n + i] * step;
  }
  return out;
}

/** A server-tessellated fabric (a GEOMETRY subscription), decoded. */
export class GeometryState {
  topologyId = 0n;
  indices = new Uint32Array(0);
  colors: Uint8Array = new Uint8Array(0);
  stripOffsets: number[] = [];
  triangleVertices = 0;
  lineVertices = 0;
  positions: Float32Array = new Float32Array(0);
  normals: Float32Array = new Float32Array(0);
  /** Bumped when the topology changes. */
  topology = 0;

  async apply(g: GeometryFrame): Promise<boolean> {
    if (g.topology) {
      const t = g.topology;
      const idx = await inflate(t.indices);
      this.indices = new Uint32Array(idx.buffer, idx.byteOffset, idx.byteLength / 4).slice();
      this.colors = await inflate(t.colors);
      this.stripOffsets = t.stripOffsets;
      this.triangleVertices = t.triangleVertices;
      this.lineVertices = t.lineVertices;
      this.topologyId = g.topologyId;
      this.topology++;
    }
    if (g.topologyId !== this.topologyId) return false; // its topology was lost
    const n = g.vertexCount;
    const q = unpredict(residuals(await inflate(g.positions), 3 * n), n, 1, 1);
    this.positions = dequantize(q, n, g.gridMin, g.gridMax);
    const nb = new Int8Array((await inflate(g.normals)).buffer);
    this.normals = Float32Array.from(nb, (v) => v / 127);
    return true;
  }
}

/** What the viewer knows of one fabric. */
export class FabricState {
  tornWeft = new Set<number>();
  tornWarp = new Set<number>();
  /** A garment's torn stitches, by number. */
  tornSeam = new Set<number>();
  positions: Float32Array | null = null;
  frame: Frame | null = null;
  decoder = new FrameDecoder();
  /** Bumped whenever the torn set or the draft changes (topology). */
  topology = 0;
  /** A garment's last fit map, where this page subscribed to them. */
  fit: FitMap | null = null;

  constructor(public info: FabricInfo) {
    this.setTorn(info);
  }

  setTorn(info: FabricInfo) {
    this.tornWeft = new Set(info.torn?.weft ?? []);
    this.tornWarp = new Set(info.torn?.warp ?? []);
    this.tornSeam = new Set(info.torn?.seam ?? []);
    this.topology++;
  }
}

export interface Handlers {
  frame?: (fabric: FabricState) => void;
  fit?: (fabric: FabricState) => void;
  geometry?: (fabricId: number, g: GeometryState) => void;
  event?: (e: Event) => void;
  fabrics?: () => void;
  clients?: () => void;
  closed?: (why: string) => void;
}

export interface Stats {
  frames: number;
  bytes: number;
  /** Messages this page has sent on the socket (every command, subscriptions and camera too). */
  sent: number;
  lastTick: bigint;
  latencyMs: number;
}

/** One WebSocket to a session. */
export class Session {
  welcome!: Welcome;
  fabrics = new Map<number, FabricState>();
  geometry = new Map<number, GeometryState>();
  clients = new Map<number, ClientInfo>();
  stats: Stats = { frames: 0, bytes: 0, sent: 0, lastTick: 0n, latencyMs: NaN };
  private seq = 0;
  private waiting = new Map<number, { resolve: (a: Ack) => void; reject: (e: Refused) => void; sent: number }>();
  private decoding = Promise.resolve();

  private constructor(
    private ws: WebSocket,
    public handlers: Handlers,
  ) {}

  static connect(url: string, handlers: Handlers = {}): Promise<Session> {
    return new Promise((resolve, reject) => {
      const ws = new WebSocket(url);
      ws.binaryType = "arraybuffer";
      const s = new Session(ws, handlers);
      let welcomed = false;
      ws.onmessage = (ev) => {
        const bytes = new Uint8Array(ev.data as ArrayBuffer);
        s.stats.bytes += bytes.length;
        const msg = fromBinary(ServerMessageSchema, bytes);
        if (!welcomed) {
          if (msg.body.case !== "welcome") return reject(new Error(`expected welcome, got ${msg.body.case}`));
          welcomed = true;
          s.onWelcome(msg.body.value);
          resolve(s);
          return;
        }
        s.onMessage(msg);
      };
      ws.onerror = () => {
        if (!welcomed) reject(new Error(`could not connect to ${url}`));
      };
      ws.onclose = (ev) => {
        if (!welcomed) reject(new Error(`refused (${ev.code}) ${ev.reason}`));
        s.handlers.closed?.(ev.reason || `connection closed (${ev.code})`);
      };
    });
  }

  private onWelcome(w: Welcome) {
    this.welcome = w;
    for (const f of w.fabrics) this.fabrics.set(f.fabricId, new FabricState(f));
    for (const c of w.clients) this.clients.set(c.clientId, c);
  }

  private applyOutcome(o: Ack["outcome"]) {
    const info = o?.fabric;
    if (!info) return;
    const known = this.fabrics.get(info.fabricId);
    if (known) {
      const torn = known.info.torn;
      known.info = info;
      if (!info.torn) known.info.torn = torn;
      known.topology++;
    } else this.fabrics.set(info.fabricId, new FabricState(info));
    this.handlers.fabrics?.();
  }

  private onMessage(msg: ServerMessage) {
    const b = msg.body;
    switch (b.case) {
      case "ack": {
        const w = this.waiting.get(b.value.seq);
        this.applyOutcome(b.value.outcome);
        if (w) {
          this.waiting.delete(b.value.seq);
          this.stats.latencyMs = performance.now() - w.sent;
          w.resolve(b.value);
        }
        break;
      }
      case "error": {
        const w = this.waiting.get(b.value.seq);
        if (w) {
          this.waiting.delete(b.value.seq);
          this.stats.latencyMs = performance.now() - w.sent;
          w.reject(new Refused(b.value));
        }
        break;
      }
      case "event": {
        const e = b.value;
        this.applyOutcome(e.outcome);
        if (e.what.case === "joined") this.clients.set(e.what.value.clientId, e.what.value);
        if (e.what.case === "left") this.clients.delete(e.what.value.clientId);
        if (e.what.case === "joined" || e.what.case === "left") this.handlers.clients?.();
        if (e.what.case === "command" && e.what.value.command.case === "removeFabric") {
          this.fabrics.delete(e.what.value.command.value.fabricId);
          this.handlers.fabrics?.();
        }
        this.handlers.event?.(e);
        break;
      }
      case "linkEdits": {
        const e = b.value;
        const f = this.fabrics.get(e.fabricId);
        if (!f) break;
        if (e.reset) {
          f.tornWeft.clear();
          f.tornWarp.clear();
        }
        for (const i of e.torn?.weft ?? []) f.tornWeft.add(i);
        for (const i of e.torn?.warp ?? []) f.tornWarp.add(i);
        for (const i of e.torn?.seam ?? []) f.tornSeam.add(i);
        for (const i of e.mended?.weft ?? []) f.tornWeft.delete(i);
        for (const i of e.mended?.warp ?? []) f.tornWarp.delete(i);
        for (const i of e.mended?.seam ?? []) f.tornSeam.delete(i);
        f.topology++;
        break;
      }
      case "frame": {
        const frame = b.value;
        const f = this.fabrics.get(frame.fabricId);
        if (!f) break;
        this.stats.frames++;
        this.stats.lastTick = frame.tick;
        // Decode in arrival order (inflate is asynchronous).
        this.decoding = this.decoding.then(async () => {
          const p = await f.decoder.decode(frame);
          if (p) {
            f.positions = p;
            f.frame = frame;
            this.handlers.frame?.(f);
          }
        });
        break;
      }
      case "fitFrame": {
        const ff = b.value;
        const f = this.fabrics.get(ff.fabricId);
        if (!f) break;
        this.decoding = this.decoding.then(async () => {
          f.fit = await decodeFit(ff);
          this.handlers.fit?.(f);
        });
        break;
      }
      case "geometry": {
        const g = b.value;
        this.stats.frames++;
        this.stats.lastTick = g.tick;
        let st = this.geometry.get(g.fabricId);
        if (!st) {
          st = new GeometryState();
          this.geometry.set(g.fabricId, st);
        }
        const state = st;
        this.decoding = this.decoding.then(async () => {
          if (await state.apply(g)) this.handlers.geometry?.(g.fabricId, state);
        });
        break;
      }
      case "closing":
        this.handlers.closed?.(b.value.reason);
        break;
    }
  }

  /** Sends a command; resolves with its Ack, rejects with Refused. */
  request(command: Command): Promise<Ack> {
    const seq = ++this.seq;
    const msg: ClientMessage = create(ClientMessageSchema, { seq, command });
    return new Promise((resolve, reject) => {
      this.waiting.set(seq, { resolve, reject, sent: performance.now() });
      this.ws.send(toBinary(ClientMessageSchema, msg));
      this.stats.sent++;
    });
  }

  get canEdit(): boolean {
    return this.welcome.role === 2; // Role.EDITOR
  }
}
