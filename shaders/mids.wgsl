// Pass 0 of a substep (CPU: `Lattice::compute_mids`): pair midpoints and
// their motion over the last substep, per weave point, for the interlace
// normals and the wind.

// Pass 0: midpoints and their motion over the last substep, per weave point.
@compute @workgroup_size(64, 1, 1)
fn mids(@builtin(global_invocation_id) id: vec3<u32>) {
    let s = id.x;
    let t = id.y;
    let m = sub.m;
    if s >= m || t >= sub.n {
        return;
    }
    for (var c = 0u; c < 3u; c++) {
        let i0 = at(t, 0u, c) + s;
        var p: f32;
        var d: f32;
        if sub.species == 2u {
            let i1 = at(t, 1u, c) + s;
            p = 0.5 * (pos[i0] + pos[i1]);
            d = 0.5 * ((pos[i0] - prev[i0]) + (pos[i1] - prev[i1]));
        } else {
            p = pos[i0];
            d = pos[i0] - prev[i0];
        }
        work[t * 6u * m + c * m + s] = p;
        work[t * 6u * m + (3u + c) * m + s] = d;
    }
}
