// Shared types and bindings of the GPU solver (docs/model.md, "Backends"). Every pass
// file is compiled with this one in front of it, and every pipeline uses the
// one bind group layout declared here (`twill_sim::solver::gpu::layout`
// builds it and holds the `#[repr(C)]` mirrors of these structs).
//
// Buffers use the CPU solver's layouts exactly, so state moves between the
// two backends by plain copies:
// - positions: row-blocked SoA, `((t·species + sp)·3 + c)·m + s`;
// - link statics: `[t][group][rest, gain][m]`;
// - inverse mass: `[t][sp][m]`.
//
// The arithmetic follows the CPU kernels operation by operation (same
// operand order, same sums in the same order), so one substep agrees to
// rounding; the tests hold the two to that.

// One substep's inputs (a 256-byte slot per substep, bound with a dynamic
// offset).
struct Step {
    m: u32,
    n: u32,
    species: u32,
    group_count: u32,

    tau: f32,
    // 1 − damping.
    keep: f32,
    // Simulated time at the start of this substep, s.
    time_s: f32,
    // 1 + strain limit.
    bound: f32,

    // Gravity × particle mass (xyz).
    weight: vec4<f32>,
    // Mean wind velocity (xyz), gust amplitude (w).
    wind: vec4<f32>,

    gust_hz: f32,
    turbulence: f32,
    turbulence_scale: f32,
    // ½ρ·C_d and ½ρ·C_l.
    drag: f32,

    lift: f32,
    slide: f32,
    omega: f32,
    // How far pins are along their move this substep, 0..1.
    fraction: f32,

    iterations: u32,
    pin_count: u32,
    anchor_count: u32,
    collider_count: u32,

    // Clearance a weave point keeps from a collider beyond its thickness.
    gap: f32,
    friction: f32,
    // 1 where the wind grid holds samples this substep.
    wind_on: u32,
    // 1 where air acts at all (density > 0).
    airy: u32,

    grid_m: u32,
    grid_n: u32,
    // Tear strains; negative where that direction does not tear.
    tear_weft: f32,
    tear_warp: f32,

    // Offsets (in floats) into `fabric` and `work`.
    inv_mass_at: u32,
    tether_index_at: u32,
    tether_bound_at: u32,
    wind_at: u32,

    partials_at: u32,
    broken_cap: u32,
    // Indices of the weft and warp stretch groups and the first shear group.
    weft_stretch: u32,
    warp_stretch: u32,

    shear: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,

    // Per spring group: from, to, ds, dt.
    geom: array<vec4<i32>, 9>,
    // Per spring group: k, c/τ, k·compression ratio, kind (see KIND_*).
    coeff: array<vec4<f32>, 9>,
}

const KIND_STRETCH_WEFT: u32 = 0u;
const KIND_STRETCH_WARP: u32 = 1u;
const KIND_BEND_WEFT: u32 = 2u;
const KIND_BEND_WARP: u32 = 3u;
const KIND_SHEAR: u32 = 4u;
const KIND_INTERLACE: u32 = 5u;

// A rigid obstacle (`twill_sim::Collider`): kind 0 plane (a = point,
// b = normal), 1 sphere (a = centre), 2 capsule (a, b ends), 3 box
// (a = centre, b = half extents, rotation).
struct Collider {
    // kind, thickness, friction, radius.
    head: vec4<f32>,
    a: vec4<f32>,
    b: vec4<f32>,
    // Quaternion xyzw.
    rotation: vec4<f32>,
}

struct Colliders {
    items: array<Collider, 64>,
}

// A pin's motion over the tick; offsets place each species off the target
// (zero for a species the pin does not hold).
struct Anchor {
    start: vec4<f32>,
    target_pos: vec4<f32>,
    offset_weft: vec4<f32>,
    offset_warp: vec4<f32>,
}

// One pinned particle: (s, t, species, anchor).
struct PinEntry {
    s: u32,
    t: u32,
    sp: u32,
    anchor: u32,
}

// Report words: [0] max weft strain bits, [1] max warp strain bits,
// [2] non-finite flag, [3] count of links past their tear strain, then the
// links, packed `dir << 24 | s << 12 | t`.
const REPORT_HEADER: u32 = 4u;

@group(0) @binding(0) var<uniform> sub: Step;
@group(0) @binding(1) var<storage, read> prev: array<f32>;
@group(0) @binding(2) var<storage, read> pos: array<f32>;
@group(0) @binding(3) var<storage, read_write> next: array<f32>;
// Link statics | inverse mass | tether anchors (u32 bits) | tether bounds.
@group(0) @binding(4) var<storage, read> fabric: array<f32>;
// Pair midpoints and motion | wind grid | kinetic energy partial sums.
@group(0) @binding(5) var<storage, read_write> work: array<f32>;
@group(0) @binding(6) var<storage, read> anchors: array<Anchor>;
@group(0) @binding(7) var<storage, read> pins: array<PinEntry>;
@group(0) @binding(8) var<storage, read_write> report: array<atomic<u32>>;
@group(0) @binding(9) var<uniform> colliders: Colliders;

// Tethers per weave point (`connectivity::TETHERS_PER_POINT`).
const TETHERS: u32 = 2u;
// Weave points between wind grid samples (`lattice::WIND_GRID`).
const WIND_GRID: u32 = 8u;

fn at(t: u32, sp: u32, c: u32) -> u32 {
    return ((t * sub.species + sp) * 3u + c) * sub.m;
}

fn load(buf_kind: u32, s: u32, t: u32, sp: u32) -> vec3<f32> {
    let i = at(t, sp, 0u) + s;
    let m = sub.m;
    if buf_kind == 0u {
        return vec3<f32>(pos[i], pos[i + m], pos[i + 2u * m]);
    } else if buf_kind == 1u {
        return vec3<f32>(prev[i], prev[i + m], prev[i + 2u * m]);
    }
    return vec3<f32>(next[i], next[i + m], next[i + 2u * m]);
}

fn store_next(s: u32, t: u32, sp: u32, p: vec3<f32>) {
    let i = at(t, sp, 0u) + s;
    next[i] = p.x;
    next[i + sub.m] = p.y;
    next[i + 2u * sub.m] = p.z;
}

fn static_at(g: u32, s: u32, t: u32) -> u32 {
    return t * (sub.group_count * 2u * sub.m) + g * 2u * sub.m + s;
}

fn rest_of(g: u32, s: u32, t: u32) -> f32 {
    return fabric[static_at(g, s, t)];
}

fn gain_of(g: u32, s: u32, t: u32) -> f32 {
    return fabric[static_at(g, s, t) + sub.m];
}

// A weave point outside a panel's outline has −1 here (the CPU: 0 and
// `Lattice::absent`): it weighs nothing, and `absent` says so.
fn inv_mass(s: u32, t: u32, sp: u32) -> f32 {
    return max(fabric[sub.inv_mass_at + (t * sub.species + sp) * sub.m + s], 0.0);
}

fn absent(s: u32, t: u32) -> bool {
    return fabric[sub.inv_mass_at + t * sub.species * sub.m + s] < 0.0;
}

// Midpoint (what = 0) or displacement (what = 3) of weave point (s,t).
fn mid(s: u32, t: u32, what: u32) -> vec3<f32> {
    let i = t * 6u * sub.m + what * sub.m + s;
    return vec3<f32>(work[i], work[i + sub.m], work[i + 2u * sub.m]);
}

// WGSL has no isnan/isinf, and compilers may assume finite floats: test the
// exponent bits instead.
fn non_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) == 0x7f800000u;
}

fn is_nan(x: f32) -> bool {
    return non_finite(x) && (bitcast<u32>(x) & 0x007fffffu) != 0u;
}

// glam's `lerp`: a·(1 − s) + b·s.
fn lerp3(a: vec3<f32>, b: vec3<f32>, s: f32) -> vec3<f32> {
    return a * (1.0 - s) + b * s;
}

// Rust's `signum` (1 for +0).
fn signum(x: f32) -> f32 {
    return select(1.0, -1.0, x < 0.0);
}
