// Tethers: each free particle back within its bound of each of its anchors
// (CPU: `Lattice::tether`). A negative bound means no tether.
@compute @workgroup_size(64, 1, 1)
fn tethers(@builtin(global_invocation_id) id: vec3<u32>) {
    let s = id.x;
    let t = id.y;
    let sp = id.z;
    let m = sub.m;
    if s >= m || t >= sub.n || sp >= sub.species {
        return;
    }
    let points = m * sub.n;
    let i = t * m + s;
    var x = load(2u, s, t, sp);
    for (var slot = 0u; slot < TETHERS; slot++) {
        let anchor = bitcast<u32>(fabric[sub.tether_index_at + slot * points + i]);
        let b = fabric[sub.tether_bound_at + (sp * TETHERS + slot) * points + i];
        if anchor >= sub.anchor_count || b < 0.0 {
            continue;
        }
        let a = anchors[anchor];
        let offset = select(a.offset_weft.xyz, a.offset_warp.xyz, sp == 1u);
        let c = lerp3(a.start.xyz, a.target_pos.xyz, sub.fraction) + offset;
        let dx = x.x - c.x;
        let dy = x.y - c.y;
        let dz = x.z - c.z;
        let len2 = dx * dx + dy * dy + dz * dz;
        let k = b / max(sqrt(len2), 1.17549435e-38);
        if len2 > b * b {
            x = vec3<f32>(c.x + dx * k, c.y + dy * k, c.z + dz * k);
        }
    }
    store_next(s, t, sp, x);
}
