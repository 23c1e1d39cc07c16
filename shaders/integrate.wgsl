// Pass 1 of a substep (CPU: `Lattice::step_forces`): one invocation per
// particle gathers every spring and cell force acting on it — each link
// computed by both of its ends, by the same arithmetic, so no atomics and
// no force buffer — and takes the Verlet step into `next`.

fn grid_sample(i: u32, j: u32) -> vec3<f32> {
    let o = sub.wind_at + (min(j, sub.grid_n - 1u) * sub.grid_m + min(i, sub.grid_m - 1u)) * 4u;
    return vec3<f32>(work[o], work[o + 1u], work[o + 2u]);
}

// A grid coordinate's cell and fraction, clamped to `len` samples.
fn grid_cell(x: f32, len: u32) -> vec2<f32> {
    let c = clamp(x, 0.0, f32(len - 1u));
    let i = floor(c);
    return vec2<f32>(i, c - i);
}

// Spring-damper force on the origin of link (s,t) of group g
// (CPU: `spring_row`).
fn spring_force(g: u32, s: u32, t: u32) -> vec3<f32> {
    let geom = sub.geom[g];
    let k4 = sub.coeff[g];
    let ts = u32(i32(s) + geom.z);
    let tt = t + u32(geom.w);
    let src_sp = u32(geom.x);
    let dst_sp = u32(geom.y);
    let o = load(0u, s, t, src_sp);
    let op = load(1u, s, t, src_sp);
    let q = load(0u, ts, tt, dst_sp);
    let qp = load(1u, ts, tt, dst_sp);
    let dx = q.x - o.x;
    let dy = q.y - o.y;
    let dz = q.z - o.z;
    let len = sqrt(dx * dx + dy * dy + dz * dz);
    let inv = select(0.0, 1.0 / len, len > 1e-12);
    let ux = dx * inv;
    let uy = dy * inv;
    let uz = dz * inv;
    let e = len - rest_of(g, s, t);
    let kk = select(k4.x, k4.z, e < 0.0);
    let dv = ((q.x - qp.x) - (o.x - op.x)) * ux + ((q.y - qp.y) - (o.y - op.y)) * uy + ((q.z - qp.z) - (o.z - op.z)) * uz;
    let f = gain_of(g, s, t) * (kk * e + k4.y * dv);
    return vec3<f32>(f * ux, f * uy, f * uz);
}

// The interlace normal of pair (s,t) (CPU: `interlace_normals`).
fn interlace_normal(g: u32, s: u32, t: u32) -> vec3<f32> {
    let m = sub.m;
    let h = mid(s, t, 0u);
    let ws = sub.weft_stretch;
    let wr = sub.warp_stretch;
    var ts: vec3<f32>;
    if s == 0u {
        ts = (mid(1u, t, 0u) - h) * gain_of(ws, 0u, t);
    } else if s == m - 1u {
        ts = (h - mid(m - 2u, t, 0u)) * gain_of(ws, m - 2u, t);
    } else {
        ts = (mid(s + 1u, t, 0u) - h) * gain_of(ws, s, t) + (h - mid(s - 1u, t, 0u)) * gain_of(ws, s - 1u, t);
    }
    var tt = vec3<f32>(0.0);
    if t + 1u < sub.n {
        tt = tt + (mid(s, t + 1u, 0u) - h) * gain_of(wr, s, t);
    }
    if t > 0u {
        tt = tt + (h - mid(s, t - 1u, 0u)) * gain_of(wr, s, t - 1u);
    }
    let w = load(0u, s, t, 0u);
    let r = load(0u, s, t, 1u);
    let dx = r.x - w.x;
    let dy = r.y - w.y;
    let dz = r.z - w.z;
    let nx = ts.y * tt.z - ts.z * tt.y;
    let ny = ts.z * tt.x - ts.x * tt.z;
    let nz = ts.x * tt.y - ts.y * tt.x;
    let n2 = nx * nx + ny * ny + nz * nz;
    let d2 = dx * dx + dy * dy + dz * dz;
    let use_n = n2 > 1e-30;
    let inv = select(signum(rest_of(g, s, t)) / max(sqrt(d2), 1e-30), 1.0 / sqrt(n2), use_n);
    return select(vec3<f32>(dx * inv, dy * inv, dz * inv), vec3<f32>(nx * inv, ny * inv, nz * inv), use_n);
}

// Interlace force on the weft particle of pair (s,t) (CPU: `interlace_row`).
fn interlace_force(g: u32, s: u32, t: u32) -> vec3<f32> {
    let k4 = sub.coeff[g];
    let k = k4.x;
    let c = k4.y;
    let slide = sub.slide;
    let nrm = interlace_normal(g, s, t);
    let w = load(0u, s, t, 0u);
    let r = load(0u, s, t, 1u);
    let qw = load(1u, s, t, 0u);
    let qr = load(1u, s, t, 1u);
    let dx = r.x - w.x;
    let dy = r.y - w.y;
    let dz = r.z - w.z;
    let vx = (r.x - qr.x) - (w.x - qw.x);
    let vy = (r.y - qr.y) - (w.y - qw.y);
    let vz = (r.z - qr.z) - (w.z - qw.z);
    let dn = dx * nrm.x + dy * nrm.y + dz * nrm.z;
    let vn = vx * nrm.x + vy * nrm.y + vz * nrm.z;
    let along = k * ((1.0 - slide) * dn - rest_of(g, s, t)) + c * (1.0 - slide) * vn;
    let gn = gain_of(g, s, t);
    return vec3<f32>(
        gn * (k * slide * dx + c * slide * vx + along * nrm.x),
        gn * (k * slide * dy + c * slide * vy + along * nrm.y),
        gn * (k * slide * dz + c * slide * vz + along * nrm.z),
    );
}

fn link_force(g: u32, s: u32, t: u32) -> vec3<f32> {
    if u32(sub.coeff[g].w) == KIND_INTERLACE {
        return interlace_force(g, s, t);
    }
    return spring_force(g, s, t);
}

// Aerodynamic force on cell (cs,ct)–(cs+1,ct+1) (CPU: `aero_row`).
fn cell_force(cs: u32, ct: u32) -> vec3<f32> {
    var air = vec3<f32>(0.0);
    if sub.wind_on == 1u {
        let gj = grid_cell((f32(ct) + 0.5) / f32(WIND_GRID), sub.grid_n);
        let gi = grid_cell((f32(cs) + 0.5) / f32(WIND_GRID), sub.grid_m);
        let i = u32(gi.x);
        let j = u32(gj.x);
        let top = lerp3(grid_sample(i, j), grid_sample(i + 1u, j), gi.y);
        let bottom = lerp3(grid_sample(i, j + 1u), grid_sample(i + 1u, j + 1u), gi.y);
        air = lerp3(top, bottom, gj.y);
    }
    let u0 = mid(cs, ct, 0u);
    let u1 = mid(cs + 1u, ct, 0u);
    let l0 = mid(cs, ct + 1u, 0u);
    let l1 = mid(cs + 1u, ct + 1u, 0u);
    let uv0 = mid(cs, ct, 3u);
    let uv1 = mid(cs + 1u, ct, 3u);
    let lv0 = mid(cs, ct + 1u, 3u);
    let lv1 = mid(cs + 1u, ct + 1u, 3u);
    let g = gain_of(sub.shear, cs, ct);
    let d1 = l1 - u0;
    let d2 = l0 - u1;
    let avx = 0.5 * (d1.y * d2.z - d1.z * d2.y);
    let avy = 0.5 * (d1.z * d2.x - d1.x * d2.z);
    let avz = 0.5 * (d1.x * d2.y - d1.y * d2.x);
    let area = sqrt(avx * avx + avy * avy + avz * avz);
    let inv_area = select(0.0, 1.0 / area, area > 0.0);
    let nx = avx * inv_area;
    let ny = avy * inv_area;
    let nz = avz * inv_area;
    let quarter = 0.25 * (1.0 / sub.tau);
    let vx = air.x - (uv0.x + uv1.x + lv0.x + lv1.x) * quarter;
    let vy = air.y - (uv0.y + uv1.y + lv0.y + lv1.y) * quarter;
    let vz = air.z - (uv0.z + uv1.z + lv0.z + lv1.z) * quarter;
    let un = vx * nx + vy * ny + vz * nz;
    let speed2 = vx * vx + vy * vy + vz * vz;
    let inv_speed = select(0.0, 1.0 / sqrt(speed2), speed2 > 1e-12);
    let cosine = un * inv_speed;
    let fd = sub.drag * area * un * abs(un);
    let fl = sub.lift * area * speed2 * cosine;
    let k = g * (fd + fl);
    let ku = g * fl * cosine * inv_speed;
    return vec3<f32>(k * nx - ku * vx, k * ny - ku * vy, k * nz - ku * vz);
}

// Pass 1: gather and integrate, one invocation per particle (s, t, species).
@compute @workgroup_size(64, 1, 1)
fn integrate(@builtin(global_invocation_id) id: vec3<u32>) {
    let s = id.x;
    let t = id.y;
    let sp = id.z;
    let m = sub.m;
    let n = sub.n;
    if s >= m || t >= n || sp >= sub.species {
        return;
    }
    var a = sub.weight.xyz;
    for (var g = 0u; g < sub.group_count; g++) {
        let geom = sub.geom[g];
        let ds = geom.z;
        let dt = u32(geom.w);
        // Origins of links that exist: s0 ≤ s < s1.
        let s0 = select(0, -ds, ds < 0);
        let s1 = select(i32(m) - ds, i32(m), ds < 0);
        if u32(geom.x) == sp && t + dt < n && i32(s) >= s0 && i32(s) < s1 {
            a = a + link_force(g, s, t);
        }
        // Links ending here start at (s − ds, t − dt).
        let os = i32(s) - ds;
        if u32(geom.y) == sp && t >= dt && os >= s0 && os < s1 {
            a = a - link_force(g, u32(os), t - dt);
        }
    }
    if sub.airy == 1u {
        let share = 1.0 / (4.0 * f32(sub.species));
        // Cells of rows t − 1 and t touch row t; cell (cs, ct) touches
        // particles cs and cs + 1.
        for (var k = 0u; k < 2u; k++) {
            if (k == 0u && t == 0u) || (k == 1u && t + 1u >= n) {
                continue;
            }
            let ct = t + k - 1u;
            if s < m - 1u {
                a = a + cell_force(s, ct) * share;
            }
            if s >= 1u {
                a = a + cell_force(s - 1u, ct) * share;
            }
        }
    }
    let w = inv_mass(s, t, sp);
    let tau2 = sub.tau * sub.tau;
    let p = load(0u, s, t, sp);
    let q = load(1u, s, t, sp);
    store_next(s, t, sp, p + sub.keep * (p - q) + tau2 * w * a);
}
