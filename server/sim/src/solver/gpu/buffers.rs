//! A fabric's GPU buffers: their layout (`Offsets`), creation, the bind group, and resizing when pins outgrow them.

use super::context::GpuContext;
use super::layout::{Anchor, Colliders, PinEntry, REPORT_HEADER, STEP_SLOT, Step};

use crate::params::MAX_SUBSTEPS;

use super::solver::GpuSolver;

/// Broken links read back with every report; more (a big tear in one tick)
/// take a second read.
pub(super) const INLINE_BROKEN: usize = 4096;

/// GPU buffers of one fabric.
pub(super) struct Buffers {
    /// Rotating Verlet roles: prev = `bufs[rot]`, pos = `rot + 1`, next = `rot + 2`.
    pub(super) positions: [wgpu::Buffer; 3],
    pub(super) last_good: wgpu::Buffer,
    pub(super) checkpoint: wgpu::Buffer,
    pub(super) fabric: wgpu::Buffer,
    pub(super) work: wgpu::Buffer,
    pub(super) anchors: wgpu::Buffer,
    pub(super) anchor_capacity: usize,
    pub(super) pins: wgpu::Buffer,
    pub(super) pin_capacity: usize,
    pub(super) report: wgpu::Buffer,
    pub(super) steps: wgpu::Buffer,
    pub(super) colliders: wgpu::Buffer,
    /// Header, inline broken links, kinetic partials, timestamps.
    pub(super) readback: wgpu::Buffer,
    pub(super) staging: [wgpu::Buffer; 2],
    pub(super) timestamps: Option<(wgpu::QuerySet, wgpu::Buffer)>,
    /// One per rotation.
    pub(super) bind_groups: Vec<wgpu::BindGroup>,
}

/// Float offsets of the parts of the `fabric` and `work` buffers.
#[derive(Clone, Copy, Debug)]
pub(super) struct Offsets {
    pub(super) inv_mass: usize,
    pub(super) tether_index: usize,
    pub(super) tether_bound: usize,
    pub(super) fabric_len: usize,
    pub(super) wind: usize,
    pub(super) partials: usize,
    pub(super) partial_count: usize,
    pub(super) work_len: usize,
    pub(super) grid: (usize, usize),
    pub(super) broken_cap: usize,
}

pub(super) fn bytes_of_floats(len: usize) -> u64 {
    (len.max(1) * 4) as u64
}

impl GpuSolver {
    pub(super) fn rebuild_buffers_for(&mut self, anchors: usize, pins: usize) {
        if anchors > self.bufs.anchor_capacity || pins > self.bufs.pin_capacity {
            let anchor_capacity = anchors.max(self.bufs.anchor_capacity).next_power_of_two();
            let pin_capacity = pins.max(self.bufs.pin_capacity).next_power_of_two();
            self.bufs
                .resize_pins(&self.gpu, anchor_capacity, pin_capacity);
        }
    }
}

/// The anchor and pin-entry buffers, for this many of each.
pub(super) fn pin_buffers(
    device: &wgpu::Device,
    anchors: usize,
    pins: usize,
) -> (wgpu::Buffer, wgpu::Buffer) {
    let make = |label: &str, size: usize| {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: size as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    };
    (
        make("anchors", anchors * std::mem::size_of::<Anchor>()),
        make("pins", pins * std::mem::size_of::<PinEntry>()),
    )
}

impl Buffers {
    pub(super) fn new(
        gpu: &GpuContext,
        len: usize,
        o: Offsets,
        anchor_capacity: usize,
        pin_capacity: usize,
    ) -> Buffers {
        use wgpu::BufferUsages as U;
        let d = &gpu.device;
        let make = |label: &str, size: u64, usage: U| {
            d.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage,
                mapped_at_creation: false,
            })
        };
        let state = U::STORAGE | U::COPY_DST | U::COPY_SRC;
        let bytes = bytes_of_floats(len);
        let readback_len = REPORT_HEADER + INLINE_BROKEN.min(o.broken_cap) + o.partial_count + 4;
        let (anchors, pins) = pin_buffers(d, anchor_capacity, pin_capacity);
        let mut bufs = Buffers {
            positions: ["positions 0", "positions 1", "positions 2"].map(|l| make(l, bytes, state)),
            last_good: make("last good", bytes, state),
            checkpoint: make("checkpoint", bytes, state),
            fabric: make(
                "fabric",
                bytes_of_floats(o.fabric_len),
                U::STORAGE | U::COPY_DST,
            ),
            work: make(
                "work",
                bytes_of_floats(o.work_len),
                U::STORAGE | U::COPY_SRC,
            ),
            anchors,
            anchor_capacity,
            pins,
            pin_capacity,
            report: make(
                "report",
                bytes_of_floats(REPORT_HEADER + o.broken_cap),
                U::STORAGE | U::COPY_DST | U::COPY_SRC,
            ),
            steps: make(
                "steps",
                MAX_SUBSTEPS as u64 * STEP_SLOT,
                U::UNIFORM | U::COPY_DST,
            ),
            colliders: make(
                "colliders",
                std::mem::size_of::<Colliders>() as u64,
                U::UNIFORM | U::COPY_DST,
            ),
            readback: make(
                "readback",
                bytes_of_floats(readback_len),
                U::MAP_READ | U::COPY_DST,
            ),
            staging: ["staging 0", "staging 1"].map(|l| make(l, bytes, U::MAP_READ | U::COPY_DST)),
            timestamps: gpu.timestamps.then(|| {
                let set = d.create_query_set(&wgpu::QuerySetDescriptor {
                    label: Some("tick"),
                    ty: wgpu::QueryType::Timestamp,
                    count: 2,
                });
                (set, make("timestamps", 16, U::QUERY_RESOLVE | U::COPY_SRC))
            }),
            bind_groups: Vec::new(),
        };
        bufs.bind(gpu);
        bufs
    }

    /// Room for more pins: new anchor and pin-entry buffers, rebound.
    pub(super) fn resize_pins(
        &mut self,
        gpu: &GpuContext,
        anchor_capacity: usize,
        pin_capacity: usize,
    ) {
        (self.anchors, self.pins) = pin_buffers(&gpu.device, anchor_capacity, pin_capacity);
        self.anchor_capacity = anchor_capacity;
        self.pin_capacity = pin_capacity;
        self.bind(gpu);
    }

    pub(super) fn bind(&mut self, gpu: &GpuContext) {
        fn whole(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
            wgpu::BindGroupEntry {
                binding,
                resource: buffer.as_entire_binding(),
            }
        }
        self.bind_groups = (0..3)
            .map(|rot| {
                let role = |k: usize| &self.positions[(rot + k) % 3];
                gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("twill solver"),
                    layout: &gpu.layout,
                    entries: &[
                        wgpu::BindGroupEntry {
                            binding: 0,
                            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                                buffer: &self.steps,
                                offset: 0,
                                size: std::num::NonZeroU64::new(std::mem::size_of::<Step>() as u64),
                            }),
                        },
                        whole(1, role(0)),
                        whole(2, role(1)),
                        whole(3, role(2)),
                        whole(4, &self.fabric),
                        whole(5, &self.work),
                        whole(6, &self.anchors),
                        whole(7, &self.pins),
                        whole(8, &self.report),
                        whole(9, &self.colliders),
                    ],
                })
            })
            .collect();
    }
}
