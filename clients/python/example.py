#!/usr/bin/env python3
"""Joins the demo session, pins a corner, tears a line and prints frame
statistics; with --json, one JSON summary line at the end (the CI test reads
it).

    python3 clients/python/example.py ws://127.0.0.1:7878/v1/sessions/demo/ws?token=EDITOR_TOKEN
"""
import argparse
import asyncio
import json
import math
import time

from twill_client import Client, pb


async def main(url: str, seconds: float, as_json: bool) -> dict:
    if "name=" not in url:
        url += ("&" if "?" in url else "?") + "name=python-example"
    c = await Client.connect(url)
    w = c.welcome
    fabric = w.fabrics[0]
    fid, m, n = fabric.fabric_id, fabric.warp_count, fabric.weft_count
    if not as_json:
        print(f"joined {w.session!r} as client {w.client_id} ({pb.Role.Name(w.role)}), tick {w.tick} at {w.tick_rate_hz} Hz")
        print(f"fabric {fid} {fabric.name!r}: {m}x{n} {fabric.preset}, {len(fabric.pins)} pins")
    await c.request(subscribe=pb.Subscribe(fabric_ids=[fid], rate_hz=30))
    # Wait for positions, then pin the bottom-left corner 5 cm out of the fabric.
    while fid not in c.positions:
        await c.next()
    corner = c.point(fid, 0, n - 1)
    target = pb.Vec3(x=corner[0] - 0.02, y=corner[1] + 0.05, z=corner[2] - 0.05)
    pin_ack = await c.request(pin=pb.Pin(fabric_id=fid, s=0, t=n - 1, target=target))
    # Tear a horizontal line across the middle, swept along z.
    top = c.point(fid, m // 2, n // 2 - 1)
    below = c.point(fid, m // 2, n // 2)
    y = 0.5 * (top[1] + below[1])
    cut = pb.Cut(points=[pb.Vec3(x=-2.0, y=y, z=0.0), pb.Vec3(x=2.0, y=y, z=0.0)], direction=pb.Vec3(x=0, y=0, z=1))
    tear_ack = await c.request(tear=pb.Tear(fabric_id=fid, cut=cut))
    torn = len(tear_ack.outcome.torn.weft) + len(tear_ack.outcome.torn.warp)

    frames = keys = data_bytes = 0
    last_tick = 0
    bound = float("nan")
    start = time.monotonic()
    while time.monotonic() - start < seconds:
        msg = await c.next()
        if msg.WhichOneof("body") == "frame" and msg.frame.fabric_id == fid:
            f = msg.frame
            frames += 1
            keys += f.kind == pb.FRAME_KIND_KEY
            data_bytes += len(msg.SerializeToString())
            last_tick = f.tick
            # The decoding error of this frame's 16-bit grid: half a step per axis.
            lo, hi = f.grid_min, f.grid_max
            bound = math.dist((0, 0, 0), ((hi.x - lo.x) / 131070, (hi.y - lo.y) / 131070, (hi.z - lo.z) / 131070))
    elapsed = time.monotonic() - start
    p = c.point(fid, 0, n - 1)
    pin_error = math.dist(p, (target.x, target.y, target.z))
    summary = {
        "frames": frames,
        "keyframes": keys,
        "frames_per_s": frames / elapsed,
        "bytes_per_particle": data_bytes / max(1, frames * m * n * fabric.particles_per_point),
        "pin_ack_tick": pin_ack.tick,
        "last_tick": last_tick,
        "torn_by_cut": torn,
        "torn_known": len(c.torn[fid][0]) + len(c.torn[fid][1]),
        "pinned_corner_error_m": pin_error,
        "grid_error_bound_m": bound,
    }
    if as_json:
        print(json.dumps(summary))
    else:
        print(f"pinned corner (0,{n - 1}) at tick {pin_ack.tick}; it is {pin_error * 1e3:.2f} mm from the pin now")
        print(f"the cut tore {torn} links")
        print(f"{frames} frames in {elapsed:.1f} s ({frames / elapsed:.1f}/s), {keys} keyframes, {summary['bytes_per_particle']:.2f} bytes/particle")
    await c.close()
    return summary


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("url", help="ws://HOST:PORT/v1/sessions/SESSION/ws?token=EDITOR_TOKEN")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    asyncio.run(main(a.url, a.seconds, a.json))
