"""The solver benchmark against its reference, run alongside: rounds of
`twill bench` (pair model) and Taichi's classic mass-spring cloth
(taichi_cloth.py) at the same size and thread count, the two alternated,
each in its own process, with the ratio of their steps per second.

The 256² target of the solver (480 substeps/s on two cores) was set on a
machine where the reference ran at about 480 steps/s, so on a shared
machine whose speed drifts, a pair/reference ratio of 1 or more is the
target met. The ratio compares steps: a pair fabric of n² weave points
has 2n² particles, the reference n².
"""

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
# The reference's speed at 256² where the 256² target was set (steps/s,
# 2 cores).
REFERENCE_AT_TARGET = 480.0


def run_json(cmd: list[str]) -> dict:
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    lines = [line for line in out.splitlines() if line.startswith("{")]
    if not lines:
        sys.exit(f"no JSON from {' '.join(cmd)}:\n{out}")
    return json.loads(lines[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--twill", required=True, help="the twill binary")
    ap.add_argument("--sizes", default="256", help="comma-separated sizes")
    ap.add_argument("--threads", default="2", help="comma-separated thread counts")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--seconds", type=float, default=2.0, help="per run")
    ap.add_argument("--json", action="store_true", help="JSON lines only")
    args = ap.parse_args()

    for size in [int(s) for s in args.sizes.split(",")]:
        for threads in [int(t) for t in args.threads.split(",")]:
            pair_cmd = [
                args.twill, "bench", "--models", "pair", "--sizes", str(size),
                "--threads", str(threads), "--seconds", str(args.seconds), "--json",
            ]
            ref_cmd = [
                sys.executable, str(HERE / "taichi_cloth.py"), "--size", str(size),
                "--threads", str(threads), "--seconds", str(args.seconds),
            ]
            ratios, pairs, refs = [], [], []
            for round_ in range(args.rounds):
                # Alternate which goes first, so a drift in the machine's
                # speed does not always favour the same one.
                if round_ % 2 == 0:
                    pair, ref = run_json(pair_cmd), run_json(ref_cmd)
                else:
                    ref, pair = run_json(ref_cmd), run_json(pair_cmd)
                ratio = pair["substeps_per_s"] / ref["steps_per_s"]
                ratios.append(ratio)
                pairs.append(pair["substeps_per_s"])
                refs.append(ref["steps_per_s"])
                row = {
                    "size": size,
                    "threads": threads,
                    "round": round_,
                    "pair_substeps_per_s": pair["substeps_per_s"],
                    "taichi_steps_per_s": ref["steps_per_s"],
                    "pair_taichi_ratio": ratio,
                    "pair_particle_updates_per_s": pair["particle_updates_per_s"],
                    "taichi_particle_updates_per_s": ref["particle_updates_per_s"],
                }
                if args.json:
                    print(json.dumps(row), flush=True)
                else:
                    print(
                        f"{size}² {threads} thr, round {round_}: pair {pair['substeps_per_s']:.0f}"
                        f" substeps/s, taichi {ref['steps_per_s']:.0f} steps/s, ratio {ratio:.2f}",
                        flush=True,
                    )
            summary = {
                "size": size,
                "threads": threads,
                "rounds": args.rounds,
                "pair_taichi_ratio_median": statistics.median(ratios),
                "pair_taichi_ratio_min": min(ratios),
                "pair_taichi_ratio_max": max(ratios),
                "pair_substeps_per_s_median": statistics.median(pairs),
                "taichi_steps_per_s_median": statistics.median(refs),
            }
            if size == 256:
                # What the median ratio makes of the pair fabric on a machine
                # where the reference runs as fast as where the target was set.
                summary["pair_substeps_per_s_at_reference_480"] = (
                    statistics.median(ratios) * REFERENCE_AT_TARGET
                )
            if args.json:
                print(json.dumps(summary), flush=True)
            else:
                print(
                    f"{size}² {threads} thr: median ratio {summary['pair_taichi_ratio_median']:.2f}"
                    f" (min {summary['pair_taichi_ratio_min']:.2f}, max"
                    f" {summary['pair_taichi_ratio_max']:.2f}); medians: pair"
                    f" {summary['pair_substeps_per_s_median']:.0f} substeps/s, taichi"
                    f" {summary['taichi_steps_per_s_median']:.0f} steps/s",
                    flush=True,
                )


if __name__ == "__main__":
    main()
