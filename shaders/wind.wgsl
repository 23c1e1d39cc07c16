// Pass 0b (CPU: the wind grid in `Lattice::compute_mids`): the air velocity
// every WIND_GRID weave points, from `Wind::at`. Only dispatched while the
// wind blows; `integrate.wgsl` interpolates it per cell.

const TAU_F: f32 = 6.28318530717958647692;

// `Wind::at`.
fn wind_at(p: vec3<f32>, time_s: f32) -> vec3<f32> {
    let velocity = sub.wind.xyz;
    let speed = length(velocity);
    var v = velocity;
    let gust = sub.wind.w;
    if gust > 0.0 {
        let phase = TAU_F * sub.gust_hz * time_s;
        v = v * (1.0 + gust * 0.5 * (sin(phase) + sin(1.618 * phase + 1.3)));
    }
    if sub.turbulence > 0.0 && sub.turbulence_scale > 0.0 {
        let q = p / sub.turbulence_scale;
        let w = TAU_F * time_s * speed / max(sub.turbulence_scale, 1e-3);
        let n = vec3<f32>(
            sin(q.y * 1.7 + q.z * 0.9 + w * 0.31) + sin(q.x * 2.3 - w * 0.17) * 0.5,
            sin(q.z * 1.3 + q.x * 1.1 + w * 0.23) + sin(q.y * 2.9 + w * 0.13) * 0.5,
            sin(q.x * 1.9 + q.y * 0.7 + w * 0.29) + sin(q.z * 2.1 - w * 0.11) * 0.5,
        );
        v = v + n * (sub.turbulence * speed / 1.5);
    }
    return v;
}

// Pass 0b: the air velocity every WIND_GRID weave points.
@compute @workgroup_size(64, 1, 1)
fn wind_grid(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    let j = id.y;
    if i >= sub.grid_m || j >= sub.grid_n {
        return;
    }
    let s = min(i * WIND_GRID, sub.m - 1u);
    let t = min(j * WIND_GRID, sub.n - 1u);
    let v = wind_at(mid(s, t, 0u), sub.time_s);
    let o = sub.wind_at + (j * sub.grid_m + i) * 4u;
    work[o] = v.x;
    work[o + 1u] = v.y;
    work[o + 2u] = v.z;
}
