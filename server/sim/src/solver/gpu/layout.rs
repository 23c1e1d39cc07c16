//! The Rust side of `shaders/common.wgsl`: `#[repr(C)]` mirrors of its
//! structs and the one bind group layout every pipeline shares.

use bytemuck::{Pod, Zeroable};

/// Spring groups a model may have (the pair model's nine).
pub const MAX_GROUPS: usize = 9;

/// Mirror of WGSL `Step`: one substep's inputs.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Step {
    pub m: u32,
    pub n: u32,
    pub species: u32,
    pub group_count: u32,

    pub tau: f32,
    pub keep: f32,
    pub time_s: f32,
    pub bound: f32,

    pub weight: [f32; 4],
    pub wind: [f32; 4],

    pub gust_hz: f32,
    pub turbulence: f32,
    pub turbulence_scale: f32,
    pub drag: f32,

    pub lift: f32,
    pub slide: f32,
    pub omega: f32,
    pub fraction: f32,

    pub iterations: u32,
    pub pin_count: u32,
    pub anchor_count: u32,
    pub collider_count: u32,

    pub gap: f32,
    pub friction: f32,
    pub wind_on: u32,
    pub airy: u32,

    pub grid_m: u32,
    pub grid_n: u32,
    pub tear_weft: f32,
    pub tear_warp: f32,

    pub inv_mass_at: u32,
    pub tether_index_at: u32,
    pub tether_bound_at: u32,
    pub wind_at: u32,

    pub partials_at: u32,
    pub broken_cap: u32,
    pub weft_stretch: u32,
    pub warp_stretch: u32,

    pub shear: u32,
    pub pad: [u32; 3],

    /// Per group: from, to, ds, dt.
    pub geom: [[i32; 4]; MAX_GROUPS],
    /// Per group: k, c/τ, k·compression ratio, kind.
    pub coeff: [[f32; 4]; MAX_GROUPS],
}

/// Bytes between substep slots in the uniform buffer (a multiple of every
/// adapter's uniform offset alignment, 256 at most).
pub const STEP_SLOT: u64 = 512;
const _: () = assert!(std::mem::size_of::<Step>() as u64 <= STEP_SLOT);

/// Mirror of WGSL `Collider`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct Collider {
    /// kind, thickness, friction, radius.
    pub head: [f32; 4],
    pub a: [f32; 4],
    pub b: [f32; 4],
    pub rotation: [f32; 4],
}

/// Mirror of WGSL `Colliders` (`crate::scene::MAX_COLLIDERS` of them).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Colliders {
    pub items: [Collider; crate::scene::MAX_COLLIDERS],
}

/// Mirror of WGSL `Anchor`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct Anchor {
    pub start: [f32; 4],
    pub target: [f32; 4],
    pub offset_weft: [f32; 4],
    pub offset_warp: [f32; 4],
}

/// Mirror of WGSL `PinEntry`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct PinEntry {
    pub s: u32,
    pub t: u32,
    pub sp: u32,
    pub anchor: u32,
}

/// Words before the broken-link list in the report buffer (WGSL `REPORT_HEADER`).
pub const REPORT_HEADER: usize = 4;
/// Workgroup width of the measure pass (WGSL `MEASURE_GROUP`).
pub const MEASURE_GROUP: u32 = 256;
/// Workgroup width of the other passes.
pub const GROUP: u32 = 64;
/// Longest row the weft sweep keeps in workgroup memory (WGSL `SHARED_ROW`).
pub const SHARED_ROW: usize = 1024;

/// The shader sources: `common.wgsl` in front of each pass file.
pub const COMMON: &str = include_str!("../../../../../shaders/common.wgsl");
/// One file per pass, in the order a substep runs them.
pub const PASSES: [(&str, &str); 8] = [
    ("mids", include_str!("../../../../../shaders/mids.wgsl")),
    ("wind", include_str!("../../../../../shaders/wind.wgsl")),
    (
        "integrate",
        include_str!("../../../../../shaders/integrate.wgsl"),
    ),
    ("pins", include_str!("../../../../../shaders/pins.wgsl")),
    ("strain", include_str!("../../../../../shaders/strain.wgsl")),
    (
        "tethers",
        include_str!("../../../../../shaders/tethers.wgsl"),
    ),
    (
        "collide",
        include_str!("../../../../../shaders/collide.wgsl"),
    ),
    (
        "measure",
        include_str!("../../../../../shaders/measure.wgsl"),
    ),
];

/// The full source of pass file `name`.
pub fn source(pass: &str) -> String {
    format!("{COMMON}\n{pass}")
}

/// Bindings of group 0, as `common.wgsl` declares them.
#[cfg(feature = "gpu")]
pub fn bind_group_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    use std::num::NonZeroU64;
    use wgpu::{BindGroupLayoutEntry, BindingType, BufferBindingType, ShaderStages};
    let storage = |binding, read_only| BindGroupLayoutEntry {
        binding,
        visibility: ShaderStages::COMPUTE,
        ty: BindingType::Buffer {
            ty: BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    };
    let uniform = |binding, dynamic, size: usize| BindGroupLayoutEntry {
        binding,
        visibility: ShaderStages::COMPUTE,
        ty: BindingType::Buffer {
            ty: BufferBindingType::Uniform,
            has_dynamic_offset: dynamic,
            min_binding_size: NonZeroU64::new(size as u64),
        },
        count: None,
    };
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("twill solver"),
        entries: &[
            uniform(0, true, std::mem::size_of::<Step>()),
            storage(1, true),  // prev
            storage(2, true),  // pos
            storage(3, false), // next
            storage(4, true),  // fabric
            storage(5, false), // work
            storage(6, true),  // anchors
            storage(7, true),  // pins
            storage(8, false), // report
            uniform(9, false, std::mem::size_of::<Colliders>()),
        ],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every pass parses and validates through naga, as wgpu would check it,
    /// with no adapter; the struct sizes naga computes match the mirrors.
    #[test]
    fn shaders_validate() {
        for (name, pass) in PASSES {
            let module = naga::front::wgsl::parse_str(&source(pass))
                .unwrap_or_else(|e| panic!("{name}.wgsl: {}", e.emit_to_string(&source(pass))));
            let info = naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::empty(),
            )
            .validate(&module)
            .unwrap_or_else(|e| panic!("{name}.wgsl: {}", e.emit_to_string(&source(pass))));
            assert!(
                !module.entry_points.is_empty(),
                "{name}.wgsl has no entry point"
            );
            drop(info);
            let size_of = |wgsl: &str| {
                let (_, ty) = module
                    .types
                    .iter()
                    .find(|(_, t)| t.name.as_deref() == Some(wgsl))
                    .unwrap_or_else(|| panic!("{name}.wgsl: no struct {wgsl}"));
                ty.inner.size(module.to_ctx()) as usize
            };
            assert_eq!(size_of("Step"), std::mem::size_of::<Step>(), "{name}: Step");
            assert_eq!(
                size_of("Collider"),
                std::mem::size_of::<Collider>(),
                "{name}: Collider"
            );
            assert_eq!(
                size_of("Colliders"),
                std::mem::size_of::<Colliders>(),
                "{name}: Colliders"
            );
            assert_eq!(
                size_of("Anchor"),
                std::mem::size_of::<Anchor>(),
                "{name}: Anchor"
            );
            assert_eq!(
                size_of("PinEntry"),
                std::mem::size_of::<PinEntry>(),
                "{name}: PinEntry"
            );
        }
    }
}
