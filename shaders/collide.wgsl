// Weave points out of colliders, with friction (CPU: `Lattice::collide`).
// A pair moves as one: its midpoint keeps the gap and both particles get
// the midpoint's correction.

// glam's `Quat * Vec3`.
fn rotate(q: vec4<f32>, v: vec3<f32>) -> vec3<f32> {
    let w = q.w;
    let b = q.xyz;
    let b2 = dot(b, b);
    return v * (w * w - b2) + b * (dot(v, b) * 2.0) + cross(b, v) * (w * 2.0);
}

// Signed distance to the surface (x) and outward unit normal (yzw)
// (CPU: `Collider::distance`).
fn sdf(c: Collider, p: vec3<f32>) -> vec4<f32> {
    let kind = u32(c.head.x);
    let radius = c.head.w;
    if kind == 0u {
        let n = c.b.xyz * (1.0 / length(c.b.xyz));
        return vec4<f32>(dot(p - c.a.xyz, n), n);
    }
    if kind == 1u {
        let d = p - c.a.xyz;
        let len = length(d);
        return vec4<f32>(len - radius, select(vec3<f32>(0.0, 1.0, 0.0), d / len, len > 1e-12));
    }
    if kind == 2u {
        let ab = c.b.xyz - c.a.xyz;
        let h = clamp(dot(p - c.a.xyz, ab) / max(dot(ab, ab), 1e-12), 0.0, 1.0);
        let d = p - (c.a.xyz + ab * h);
        let len = length(d);
        return vec4<f32>(len - radius, select(vec3<f32>(0.0, 1.0, 0.0), d / len, len > 1e-12));
    }
    let inverse = vec4<f32>(-c.rotation.xyz, c.rotation.w);
    let local = rotate(inverse, p - c.a.xyz);
    let q = abs(local) - c.b.xyz;
    let qmax = max(q.x, max(q.y, q.z));
    let sgn = vec3<f32>(signum(local.x), signum(local.y), signum(local.z));
    if qmax > 0.0 {
        let outside = max(q, vec3<f32>(0.0));
        let len = length(outside);
        let n_local = outside * sgn / max(len, 1e-12);
        return vec4<f32>(len, rotate(c.rotation, n_local));
    }
    var axis: vec3<f32>;
    if q.x > q.y && q.x > q.z {
        axis = vec3<f32>(sgn.x, 0.0, 0.0);
    } else if q.y > q.z {
        axis = vec3<f32>(0.0, sgn.y, 0.0);
    } else {
        axis = vec3<f32>(0.0, 0.0, sgn.z);
    }
    return vec4<f32>(qmax, rotate(c.rotation, axis));
}

@compute @workgroup_size(64, 1, 1)
fn collide(@builtin(global_invocation_id) id: vec3<u32>) {
    let s = id.x;
    let t = id.y;
    if s >= sub.m || t >= sub.n || absent(s, t) {
        return;
    }
    var centre = vec3<f32>(0.0);
    var before = vec3<f32>(0.0);
    for (var sp = 0u; sp < sub.species; sp++) {
        centre = centre + load(2u, s, t, sp);
        before = before + load(0u, s, t, sp);
    }
    centre = centre / f32(sub.species);
    before = before / f32(sub.species);
    let start = centre;
    for (var i = 0u; i < sub.collider_count; i++) {
        let c = colliders.items[i];
        let dn = sdf(c, centre);
        let normal = dn.yzw;
        let clearance = c.head.y + sub.gap;
        if dn.x < clearance {
            let depth = clearance - dn.x;
            centre = centre + normal * depth;
            // Coulomb friction on the tangential part of this substep's motion.
            let mu = sqrt(sub.friction * c.head.z);
            let motion = centre - before;
            let tangential = motion - normal * dot(motion, normal);
            let tl = length(tangential);
            if tl > 0.0 {
                centre = centre - tangential * min(mu * depth / tl, 1.0);
            }
        }
    }
    let shift = centre - start;
    if any(shift != vec3<f32>(0.0)) {
        for (var sp = 0u; sp < sub.species; sp++) {
            store_next(s, t, sp, load(2u, s, t, sp) + shift);
        }
    }
}
