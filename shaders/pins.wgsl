// After the Verlet step, first of the constraints (all in place on
// `next`, in the CPU's order: pins, strain limiting, tethers).

// Pins: each pinned particle goes to its pin's target for this substep, at
// its offset (CPU: `CpuSolver::apply_pins`). The host leaves one entry per
// particle (the last pin wins, as on the CPU).
@compute @workgroup_size(64, 1, 1)
fn apply_pins(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= sub.pin_count {
        return;
    }
    let e = pins[id.x];
    let a = anchors[e.anchor];
    let offset = select(a.offset_weft.xyz, a.offset_warp.xyz, e.sp == 1u);
    store_next(e.s, e.t, e.sp, lerp3(a.start.xyz, a.target_pos.xyz, sub.fraction) + offset);
}
