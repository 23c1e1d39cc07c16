// Strain limiting (CPU: `Lattice::limit_strain`), in place on `next`:
// Gauss–Seidel sweeps along each row (weft) and down each column (warp).
// Entry points by variant: all iterations at once (pair model) or one
// forward / backward (single model, weft and warp interleaved); weft rows
// in workgroup memory or, longer than SHARED_ROW, in global memory.

// Provot's projection of one link of length `len` against `max`, per unit
// of inverse mass (CPU: `limit_scale`).
fn limit_scale(len: f32, max_len: f32, wsum: f32, gain: f32) -> f32 {
    let engaged = len > max_len && wsum > 0.0 && gain > 0.0;
    let scale = sub.omega * (len - max_len) / max(len * wsum, 1.17549435e-38);
    return select(0.0, scale, engaged);
}

// The largest row a workgroup sweeps in workgroup memory.
const SHARED_ROW: u32 = 1024u;
var<workgroup> row_x: array<f32, SHARED_ROW>;
var<workgroup> row_y: array<f32, SHARED_ROW>;
var<workgroup> row_z: array<f32, SHARED_ROW>;

fn weft_species() -> u32 {
    return u32(sub.geom[sub.weft_stretch].x);
}

// Weft strain limiting is Gauss–Seidel along each row (CPU:
// `Lattice::project_weft`): a sweep is a chain, link after link, so one
// invocation walks the row while the rows run in parallel. Iterations
// `first..first + count`, odd ones backward.
fn sweep_shared(t: u32, lid: u32, first: u32, count: u32) {
    let m = sub.m;
    let sp = weft_species();
    let base = at(t, sp, 0u);
    for (var s = lid; s < m; s += 64u) {
        row_x[s] = next[base + s];
        row_y[s] = next[base + m + s];
        row_z[s] = next[base + 2u * m + s];
    }
    workgroupBarrier();
    if lid == 0u {
        let g = sub.weft_stretch;
        for (var it = first; it < first + count; it++) {
            let backward = it % 2u == 1u;
            for (var k = 0u; k + 1u < m; k++) {
                let s = select(k, m - 2u - k, backward);
                let dx = row_x[s + 1u] - row_x[s];
                let dy = row_y[s + 1u] - row_y[s];
                let dz = row_z[s + 1u] - row_z[s];
                let l = sqrt(dx * dx + dy * dy + dz * dz);
                let w0 = inv_mass(s, t, sp);
                let w1 = inv_mass(s + 1u, t, sp);
                let scale = limit_scale(l, sub.bound * rest_of(g, s, t), w0 + w1, gain_of(g, s, t));
                let a = w0 * scale;
                let b = w1 * scale;
                row_x[s] += dx * a;
                row_y[s] += dy * a;
                row_z[s] += dz * a;
                row_x[s + 1u] -= dx * b;
                row_y[s + 1u] -= dy * b;
                row_z[s + 1u] -= dz * b;
            }
        }
    }
    workgroupBarrier();
    for (var s = lid; s < m; s += 64u) {
        next[base + s] = row_x[s];
        next[base + m + s] = row_y[s];
        next[base + 2u * m + s] = row_z[s];
    }
}

// The same sweep in global memory, for rows longer than SHARED_ROW.
fn sweep_global(t: u32, lid: u32, first: u32, count: u32) {
    if lid != 0u {
        return;
    }
    let m = sub.m;
    let sp = weft_species();
    let base = at(t, sp, 0u);
    let g = sub.weft_stretch;
    for (var it = first; it < first + count; it++) {
        let backward = it % 2u == 1u;
        for (var k = 0u; k + 1u < m; k++) {
            let s = select(k, m - 2u - k, backward);
            let i = base + s;
            let dx = next[i + 1u] - next[i];
            let dy = next[i + m + 1u] - next[i + m];
            let dz = next[i + 2u * m + 1u] - next[i + 2u * m];
            let l = sqrt(dx * dx + dy * dy + dz * dz);
            let w0 = inv_mass(s, t, sp);
            let w1 = inv_mass(s + 1u, t, sp);
            let scale = limit_scale(l, sub.bound * rest_of(g, s, t), w0 + w1, gain_of(g, s, t));
            let a = w0 * scale;
            let b = w1 * scale;
            next[i] += dx * a;
            next[i + m] += dy * a;
            next[i + 2u * m] += dz * a;
            next[i + 1u] -= dx * b;
            next[i + m + 1u] -= dy * b;
            next[i + 2u * m + 1u] -= dz * b;
        }
    }
}

// Pair model: every weft iteration at once (weft links move only weft
// particles). Single model: one iteration at a time, interleaved with warp.
@compute @workgroup_size(64, 1, 1)
fn weft_all(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    sweep_shared(wg.x, lid, 0u, sub.iterations);
}

@compute @workgroup_size(64, 1, 1)
fn weft_all_global(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    sweep_global(wg.x, lid, 0u, sub.iterations);
}

@compute @workgroup_size(64, 1, 1)
fn weft_forward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    sweep_shared(wg.x, lid, 0u, 1u);
}

@compute @workgroup_size(64, 1, 1)
fn weft_forward_global(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    sweep_global(wg.x, lid, 0u, 1u);
}

@compute @workgroup_size(64, 1, 1)
fn weft_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    sweep_shared(wg.x, lid, 1u, 1u);
}

@compute @workgroup_size(64, 1, 1)
fn weft_backward_global(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    sweep_global(wg.x, lid, 1u, 1u);
}

// Warp links (CPU: `Lattice::project_warp`): Gauss–Seidel down each column,
// one invocation per column walking it link after link, columns in
// parallel; iterations `first..first + count`, odd ones upward.
fn warp_links(s: u32, t: u32) {
    let m = sub.m;
    if s >= m || t + 1u >= sub.n {
        return;
    }
    let g = sub.warp_stretch;
    let sp = u32(sub.geom[g].x);
    let u = load(2u, s, t, sp);
    let l = load(2u, s, t + 1u, sp);
    let dx = l.x - u.x;
    let dy = l.y - u.y;
    let dz = l.z - u.z;
    let len = sqrt(dx * dx + dy * dy + dz * dz);
    let wu = inv_mass(s, t, sp);
    let wl = inv_mass(s, t + 1u, sp);
    let scale = limit_scale(len, sub.bound * rest_of(g, s, t), wu + wl, gain_of(g, s, t));
    let a = wu * scale;
    let b = wl * scale;
    store_next(s, t, sp, vec3<f32>(u.x + dx * a, u.y + dy * a, u.z + dz * a));
    store_next(s, t + 1u, sp, vec3<f32>(l.x - dx * b, l.y - dy * b, l.z - dz * b));
}

fn sweep_columns(s: u32, first: u32, count: u32) {
    if s >= sub.m || sub.n < 2u {
        return;
    }
    let n = sub.n;
    for (var it = first; it < first + count; it++) {
        let backward = it % 2u == 1u;
        for (var k = 0u; k + 1u < n; k++) {
            warp_links(s, select(k, n - 2u - k, backward));
        }
    }
}

@compute @workgroup_size(64, 1, 1)
fn warp_all(@builtin(global_invocation_id) id: vec3<u32>) {
    sweep_columns(id.x, 0u, sub.iterations);
}

@compute @workgroup_size(64, 1, 1)
fn warp_forward(@builtin(global_invocation_id) id: vec3<u32>) {
    sweep_columns(id.x, 0u, 1u);
}

@compute @workgroup_size(64, 1, 1)
fn warp_backward(@builtin(global_invocation_id) id: vec3<u32>) {
    sweep_columns(id.x, 1u, 1u);
}
