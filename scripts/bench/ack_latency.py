#!/usr/bin/env python3
"""The cost of durability: an editor sends journaled edits (SetWind) at a
fixed rate to a real `twill serve`, with `--state-dir` (every edit written
and fdatasynced before its ack) and without, alternated; prints each run's
ack latency p50/p99 and ticks/s, and the medians' ratios.

    python3 scripts/bench/ack_latency.py [--rate 100] [--seconds 10] [--rounds 3] [--json]

Needs the Python client's generated code (`python3 clients/python/generate.py`)
and the release `twill` (`cargo build --release -p twill-server`; under
`$CARGO_TARGET_DIR` if set).
"""
import argparse
import asyncio
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
from twill_client import Client, pb  # noqa: E402


BIN = os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")), "release", "twill")


def start(state_dir):
    args = [BIN, "serve", "--addr", "127.0.0.1:0",
            "--demo-size", "32", "--editor-token", "ed", "--viewer-token", "vi"]
    if state_dir:
        args += ["--state-dir", state_dir]
    p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                         env={**os.environ, "TWILL_LOG": "error"})
    first = p.stdout.readline().strip()
    return p, first.removeprefix("twill listening on http://")


def ticks(addr):
    text = urllib.request.urlopen(f"http://{addr}/metrics").read().decode()
    return next(float(l.split()[1]) for l in text.splitlines() if l.startswith("twill_ticks_total "))


async def drive(addr, rate, seconds):
    """Sends at `rate` without waiting for answers (as an editor dragging a
    pin does) and times each ack from its send."""
    c = await Client.connect(f"ws://{addr}/v1/sessions/demo/ws?token=ed&name=bench")
    sent, latencies, refused = {}, [], 0
    done = asyncio.Event()

    async def sender():
        t0 = time.perf_counter()
        i = 0
        while time.perf_counter() - t0 < seconds:
            await asyncio.sleep(max(0.0, t0 + i / rate - time.perf_counter()))
            wind = pb.Wind(velocity=pb.Vec3(x=0.0, y=0.0, z=1.0 + (i % 10) * 0.01))
            at = time.perf_counter()
            sent[await c.send(set_wind=pb.SetWind(wind=wind))] = at
            i += 1
        done.set()

    async def receiver():
        nonlocal refused
        while not (done.is_set() and len(latencies) + refused >= len(sent)):
            msg = await c.next()
            kind = msg.WhichOneof("body")
            if kind == "ack" and msg.ack.seq in sent:
                latencies.append(1e3 * (time.perf_counter() - sent[msg.ack.seq]))
            elif kind == "error":
                refused += 1

    ticks0, t0 = ticks(addr), time.perf_counter()
    await asyncio.gather(sender(), receiver())
    rate_hz = (ticks(addr) - ticks0) / (time.perf_counter() - t0)
    await c.close()
    latencies.sort()
    return {
        "acks": len(latencies),
        "refused": refused,
        "commands_per_s": len(sent) / seconds,
        "ack_ms_p50": latencies[len(latencies) // 2],
        "ack_ms_p99": latencies[min(len(latencies) - 1, int(0.99 * len(latencies)))],
        "ticks_per_s": rate_hz,
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    runs = {"state_dir": [], "none": []}
    for r in range(a.rounds):
        for kind in ("state_dir", "none"):
            with tempfile.TemporaryDirectory() as d:
                p, addr = start(d if kind == "state_dir" else None)
                try:
                    res = asyncio.run(drive(addr, a.rate, a.seconds))
                finally:
                    p.kill()
                    p.wait()
            res.update(round=r + 1, durable=kind == "state_dir", rate_hz=a.rate)
            runs[kind].append(res)
            if a.json:
                print(json.dumps(res))
            else:
                print(f"round {r + 1} {'--state-dir' if kind == 'state_dir' else 'no state  '}: "
                      f"ack p50 {res['ack_ms_p50']:.2f} ms, p99 {res['ack_ms_p99']:.2f} ms, "
                      f"{res['ticks_per_s']:.1f} ticks/s ({res['acks']} acks)")
    med = {k: {f: statistics.median(x[f] for x in v) for f in ("ack_ms_p50", "ack_ms_p99", "ticks_per_s")}
           for k, v in runs.items()}
    summary = {"summary": True, **{f"{k}_{f}": v for k, m in med.items() for f, v in m.items()},
               "ack_p99_ratio": med["state_dir"]["ack_ms_p99"] / med["none"]["ack_ms_p99"],
               "ticks_ratio": med["state_dir"]["ticks_per_s"] / med["none"]["ticks_per_s"]}
    if a.json:
        print(json.dumps(summary))
    else:
        print(f"medians: --state-dir ack p50/p99 {med['state_dir']['ack_ms_p50']:.2f}/{med['state_dir']['ack_ms_p99']:.2f} ms, "
              f"{med['state_dir']['ticks_per_s']:.1f} ticks/s; none {med['none']['ack_ms_p50']:.2f}/{med['none']['ack_ms_p99']:.2f} ms, "
              f"{med['none']['ticks_per_s']:.1f} ticks/s; p99 ratio {summary['ack_p99_ratio']:.2f}, ticks ratio {summary['ticks_ratio']:.2f}")


if __name__ == "__main__":
    main()
