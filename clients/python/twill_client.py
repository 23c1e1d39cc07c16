"""A small Python client of the twill WebSocket API.

Messages are Google protobuf classes generated from proto/twill/v1/twill.proto
(run generate.py once); frames are decoded here as the proto documents
(16-bit grid, planar prediction and its diagonal residual guess, zigzag
varints, zlib), independently of the Rust implementation.
"""
from __future__ import annotations

import asyncio
import pathlib
import sys
import zlib
from typing import Optional

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent / "generated"))

import websockets  # noqa: E402
from twill.v1 import twill_pb2 as pb  # noqa: E402

Q_MAX = 65535.0


def _varints(raw: bytes, count: int) -> list[int]:
    out = []
    u = shift = 0
    for b in raw:
        u |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            out.append((u >> 1) ^ -(u & 1))  # zigzag back to signed
            u = shift = 0
    if len(out) != count or shift:
        raise ValueError(f"frame holds {len(out)} values, expected {count}")
    return out


def _planar(v: list[int], start: int, i: int, row: int) -> int:
    """The planar guess (predictor 3) of value i of the plane starting at start."""
    j = i - start
    s, t = j % row, j // row
    if s == 0 and t == 0:
        return 0
    if t == 0:
        return v[i - 1]
    if s == 0:
        return v[i - row]
    return v[i - 1] + v[i - row] - v[i - row - 1]


def _unpredict(res: list[int], plane: int, row: int, predictor: int) -> list[int]:
    if predictor not in (1, 2, 3, 4):
        raise ValueError(f"frame predictor {predictor} is not 1, 2, 3 or 4")
    plane, row = max(plane, 1), max(row, 1)
    v = [0] * len(res)
    # Predictor 4: the planar residual of every value decoded so far.
    e = [0] * len(res)
    for start in range(0, len(res), plane):
        for j in range(min(plane, len(res) - start)):
            i = start + j
            if predictor == 1:
                g = v[i - 1] if j >= 1 else 0
            elif predictor == 2:
                g = 0 if j == 0 else v[i - 1] if j == 1 else 2 * v[i - 1] - v[i - 2]
            else:
                g = _planar(v, start, i, row)
            r = res[i]
            if predictor == 4:
                # The planar residuals on the two diagonals above: their mean, rounded down.
                d = 0
                if j >= row:
                    s, up = j % row, i - row
                    if 0 < s < row - 1:
                        d = (e[up - 1] + e[up + 1]) >> 1
                    elif s > 0:
                        d = e[up - 1]
                    elif s + 1 < row:
                        d = e[up + 1]
                e[i] = r = d + r
            v[i] = g + r
    return v


def decode_values(data: bytes, count: int, plane: int, row: int, predictor: int) -> list[int]:
    """The count values a frame's data holds (a keyframe's q, or a delta's
    q - q_base), decoded as the proto's Frame comment specifies."""
    return _unpredict(_varints(zlib.decompress(data), count), plane, row, predictor)


class FrameDecoder:
    """Keeps the last keyframe of one fabric; decodes frames to positions."""

    def __init__(self) -> None:
        self.key_id: Optional[int] = None
        self.key_q: Optional[list[int]] = None

    def decode(self, f: "pb.Frame") -> list[tuple[float, float, float]]:
        n = f.point_count * f.particles_per_point
        values = decode_values(f.data, 3 * n, f.point_count, f.row_length, f.predictor)
        if f.kind == pb.FRAME_KIND_KEY:
            q = values
            self.key_id, self.key_q = f.key_id, q
        else:
            if self.key_id != f.key_id or self.key_q is None:
                raise LookupError(f"delta against keyframe {f.key_id}, which was not received")
            q = [a + b for a, b in zip(values, self.key_q)]
        if any(x < 0 or x > 65535 for x in q):
            raise ValueError("quantized value outside 0..65535")
        lo = (f.grid_min.x, f.grid_min.y, f.grid_min.z)
        hi = (f.grid_max.x, f.grid_max.y, f.grid_max.z)
        step = [(hi[a] - lo[a]) / Q_MAX for a in range(3)]
        return [tuple(lo[a] + q[a * n + i] * step[a] for a in range(3)) for i in range(n)]

    @staticmethod
    def error_bound(f: "pb.Frame") -> tuple[float, float, float]:
        return tuple((hi - lo) / (2 * Q_MAX) for lo, hi in ((f.grid_min.x, f.grid_max.x), (f.grid_min.y, f.grid_max.y), (f.grid_min.z, f.grid_max.z)))


class Client:
    """One WebSocket connection to a session."""

    def __init__(self, ws, welcome: "pb.Welcome") -> None:
        self.ws = ws
        self.welcome = welcome
        self.seq = 0
        self.pending: list[pb.ServerMessage] = []
        self.decoders: dict[int, FrameDecoder] = {}
        self.positions: dict[int, list] = {}
        self.fabrics = {f.fabric_id: f for f in welcome.fabrics}
        self.torn: dict[int, tuple[set, set]] = {f.fabric_id: (set(f.torn.weft), set(f.torn.warp)) for f in welcome.fabrics}

    @classmethod
    async def connect(cls, url: str) -> "Client":
        ws = await websockets.connect(url, max_size=64 * 1024 * 1024)
        msg = pb.ServerMessage.FromString(await ws.recv())
        if msg.WhichOneof("body") != "welcome":
            raise RuntimeError(f"expected welcome, got {msg.WhichOneof('body')}")
        return cls(ws, msg.welcome)

    async def send(self, **command) -> int:
        self.seq += 1
        msg = pb.ClientMessage(seq=self.seq, **command)
        await self.ws.send(msg.SerializeToString())
        return self.seq

    async def request(self, **command):
        """Sends a command and waits for its Ack (returned) or Error (raised)."""
        seq = await self.send(**command)
        while True:
            msg = await self._read()
            kind = msg.WhichOneof("body")
            if kind == "ack" and msg.ack.seq == seq:
                return msg.ack
            if kind == "error" and msg.error.seq == seq:
                raise RuntimeError(f"refused: {pb.ErrorCode.Name(msg.error.code)} {msg.error.field}: {msg.error.message}")
            self.pending.append(msg)

    async def next(self) -> "pb.ServerMessage":
        if self.pending:
            return self.pending.pop(0)
        return await self._read()

    async def _read(self) -> "pb.ServerMessage":
        msg = pb.ServerMessage.FromString(await self.ws.recv())
        kind = msg.WhichOneof("body")
        if kind == "frame":
            f = msg.frame
            dec = self.decoders.setdefault(f.fabric_id, FrameDecoder())
            try:
                self.positions[f.fabric_id] = dec.decode(f)
            except LookupError:
                pass
        elif kind == "link_edits":
            e = msg.link_edits
            weft, warp = self.torn.setdefault(e.fabric_id, (set(), set()))
            if e.reset:
                weft.clear()
                warp.clear()
            weft.update(e.torn.weft)
            warp.update(e.torn.warp)
            weft.difference_update(e.mended.weft)
            warp.difference_update(e.mended.warp)
        return msg

    def point(self, fabric_id: int, s: int, t: int):
        """The pair midpoint of weave point (s, t) in the last decoded frame."""
        f = self.fabrics[fabric_id]
        p = self.positions[fabric_id]
        i = t * f.warp_count + s
        n = f.warp_count * f.weft_count
        if f.particles_per_point == 2:
            return tuple(0.5 * (p[i][a] + p[n + i][a]) for a in range(3))
        return p[i]

    async def close(self) -> None:
        await self.ws.close()


def run(coro):
    return asyncio.run(coro)
