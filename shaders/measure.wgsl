// End of a tick (CPU: `Lattice::measure`): the strain of every intact
// stretch link, the largest per direction, the links past their tear
// strain as a compact list, and the kinetic energy as partial sums per
// workgroup (the host adds them in f64). Non-finite state raises a flag.

const MEASURE_GROUP: u32 = 256u;
var<workgroup> partial: array<f32, MEASURE_GROUP>;

fn measure_link(g: u32, dir: u32, s: u32, t: u32, tear: f32) {
    let geom = sub.geom[g];
    let ds = geom.z;
    let dt = u32(geom.w);
    let s0 = select(0, -ds, ds < 0);
    let s1 = select(i32(sub.m) - ds, i32(sub.m), ds < 0);
    if t + dt >= sub.n || i32(s) < s0 || i32(s) >= s1 {
        return;
    }
    if gain_of(g, s, t) <= 0.0 {
        return;
    }
    let a = load(2u, s, t, u32(geom.x));
    let b = load(2u, u32(i32(s) + ds), t + dt, u32(geom.y));
    let strain = length(b - a) / rest_of(g, s, t) - 1.0;
    if is_nan(strain) {
        return;
    }
    if strain > 0.0 {
        atomicMax(&report[dir], bitcast<u32>(strain));
    }
    if tear >= 0.0 && strain > tear {
        let slot = atomicAdd(&report[3], 1u);
        if slot < sub.broken_cap {
            atomicStore(&report[REPORT_HEADER + slot], (dir << 24u) | (s << 12u) | t);
        }
    }
}

@compute @workgroup_size(256, 1, 1)
fn measure(
    @builtin(global_invocation_id) id: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    let s = id.x;
    let t = id.y;
    var sum = 0.0;
    if s < sub.m && t < sub.n {
        measure_link(sub.weft_stretch, 0u, s, t, sub.tear_weft);
        measure_link(sub.warp_stretch, 1u, s, t, sub.tear_warp);
        var bad = false;
        for (var sp = 0u; sp < sub.species; sp++) {
            let a = load(2u, s, t, sp);
            let b = load(0u, s, t, sp);
            let v = a - b;
            sum += v.x * v.x + v.y * v.y + v.z * v.z;
            bad = bad || non_finite(a.x) || non_finite(a.y) || non_finite(a.z);
        }
        if bad {
            atomicOr(&report[2], 1u);
        }
    }
    partial[lid] = sum;
    workgroupBarrier();
    for (var stride = MEASURE_GROUP / 2u; stride > 0u; stride /= 2u) {
        if lid < stride {
            partial[lid] += partial[lid + stride];
        }
        workgroupBarrier();
    }
    if lid == 0u {
        work[sub.partials_at + wg.y * groups.x + wg.x] = partial[0];
    }
}
