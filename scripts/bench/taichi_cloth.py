"""Taichi's classic mass-spring cloth on the CPU: the reference the solver
benchmark runs alongside (scripts/bench-taichi).

The kernel is the cloth of Taichi's documentation ("Conduct Physical
Simulation"), unchanged but for what timing needs: 12 springs per particle
(structural, shear and bending, every offset with |i| + |j| <= 2), spring
and dashpot forces gathered per particle, gravity, drag, a ball collider,
symplectic Euler; f32 fields, Taichi's default. It runs n × n particles on
`--threads` CPU threads and prints steps per second, after a warm-up that
takes the JIT compile out of the figure, as one JSON line.
"""

import argparse
import json
import time

import taichi as ti


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256, help="particles per side")
    ap.add_argument("--threads", type=int, default=2, help="CPU threads")
    ap.add_argument("--seconds", type=float, default=2.0, help="timed seconds")
    args = ap.parse_args()
    ti.init(arch=ti.cpu, cpu_max_num_threads=args.threads, log_level=ti.WARN)

    n = args.size
    quad_size = 1.0 / n
    dt = 4e-2 / n
    gravity = ti.Vector([0, -9.8, 0])
    spring_y = 3e4
    dashpot_damping = 1e4
    drag_damping = 1
    ball_radius = 0.3
    ball_center = ti.Vector.field(3, dtype=float, shape=(1,))
    ball_center[0] = [0, 0, 0]
    x = ti.Vector.field(3, dtype=float, shape=(n, n))
    v = ti.Vector.field(3, dtype=float, shape=(n, n))
    spring_offsets = [
        ti.Vector([i, j])
        for i in range(-2, 3)
        for j in range(-2, 3)
        if (i, j) != (0, 0) and abs(i) + abs(j) <= 2
    ]
    assert len(spring_offsets) == 12

    @ti.kernel
    def initialize_mass_points():
        random_offset = ti.Vector([ti.random() - 0.5, ti.random() - 0.5]) * 0.1
        for i, j in x:
            x[i, j] = [
                i * quad_size - 0.5 + random_offset[0],
                0.6,
                j * quad_size - 0.5 + random_offset[1],
            ]
            v[i, j] = [0, 0, 0]

    @ti.kernel
    def substep():
        for i in ti.grouped(x):
            v[i] += gravity * dt
        for i in ti.grouped(x):
            force = ti.Vector([0.0, 0.0, 0.0])
            for spring_offset in ti.static(spring_offsets):
                j = i + spring_offset
                if 0 <= j[0] < n and 0 <= j[1] < n:
                    x_ij = x[i] - x[j]
                    v_ij = v[i] - v[j]
                    d = x_ij.normalized()
                    current_dist = x_ij.norm()
                    original_dist = quad_size * float(i - j).norm()
                    force += -spring_y * d * (current_dist / original_dist - 1)
                    force += -v_ij.dot(d) * d * dashpot_damping * quad_size
            v[i] += force * dt
        for i in ti.grouped(x):
            v[i] *= ti.exp(-drag_damping * dt)
            offset_to_center = x[i] - ball_center[0]
            if offset_to_center.norm() <= ball_radius:
                normal = offset_to_center.normalized()
                v[i] -= min(v[i].dot(normal), 0) * normal
            x[i] += dt * v[i]

    initialize_mass_points()
    for _ in range(50):
        substep()
    ti.sync()
    steps = 0
    start = time.perf_counter()
    while steps < 20 or time.perf_counter() - start < args.seconds:
        for _ in range(10):
            substep()
        ti.sync()
        steps += 10
    elapsed = time.perf_counter() - start
    print(
        json.dumps(
            {
                "model": "taichi-mass-spring",
                "size": n,
                "threads": args.threads,
                "steps_per_s": steps / elapsed,
                "particle_updates_per_s": steps * n * n / elapsed,
            }
        )
    )


if __name__ == "__main__":
    main()
