use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use glam::Vec3;

use super::context::GpuContext;
use super::layout::{
    Anchor, Collider as GpuCollider, Colliders, GROUP, MAX_GROUPS, MEASURE_GROUP, PinEntry,
    REPORT_HEADER, SHARED_ROW, STEP_SLOT, Step,
};

use crate::connectivity::{Connectivity, LinkDir, LinkId, TETHERS_PER_POINT};
use crate::cut::Cut;
use crate::draft::Draft;
use crate::error::{CommandResult, SpecError, SpecResult};
use crate::params::{MAX_SUBSTEPS, SimParams};
use crate::scene::{MAX_COLLIDERS, Scene, Shape};
use crate::solver::cpu::{Rollback, TickEnd, TickInputs};
use crate::solver::lattice::{GroupKind, WIND_GRID};
use crate::solver::{CpuSolver, Edge, Energy, Model, Particles, Pin, PinId, Solver, StepReport};
use crate::spec::FabricSpec;
use crate::state::FabricState;

/// Broken links read back with every report; more (a big tear in one tick)
/// take a second read.
const INLINE_BROKEN: usize = 4096;

/// GPU buffers of one fabric.
struct Buffers {
    /// Rotating Verlet roles: prev = `bufs[rot]`, pos = `rot + 1`, next = `rot + 2`.
    positions: [wgpu::Buffer; 3],
    last_good: wgpu::Buffer,
    checkpoint: wgpu::Buffer,
    fabric: wgpu::Buffer,
    work: wgpu::Buffer,
    anchors: wgpu::Buffer,
    anchor_capacity: usize,
    pins: wgpu::Buffer,
    pin_capacity: usize,
    report: wgpu::Buffer,
    steps: wgpu::Buffer,
    colliders: wgpu::Buffer,
    /// Header, inline broken links, kinetic partials, timestamps.
    readback: wgpu::Buffer,
    staging: [wgpu::Buffer; 2],
    timestamps: Option<(wgpu::QuerySet, wgpu::Buffer)>,
    /// One per rotation.
    bind_groups: Vec<wgpu::BindGroup>,
}

/// Float offsets of the parts of the `fabric` and `work` buffers.
#[derive(Clone, Copy, Debug)]
struct Offsets {
    inv_mass: usize,
    tether_index: usize,
    tether_bound: usize,
    fabric_len: usize,
    wind: usize,
    partials: usize,
    partial_count: usize,
    work_len: usize,
    grid: (usize, usize),
    broken_cap: usize,
}

pub struct GpuSolver {
    host: CpuSolver,
    gpu: Arc<GpuContext>,
    offsets: Offsets,
    bufs: Buffers,
    rot: usize,
    /// The mirror's positions are the current state.
    host_fresh: bool,
    /// The mirror's positions must go up before the next tick.
    upload_positions: bool,
    /// Rows of link statics to upload, `t0..t1`.
    dirty_rows: Option<(usize, usize)>,
    inv_mass_dirty: bool,
    /// The mirror's tether plan generation on the GPU (`None`: not yet).
    tether_generation: Option<u64>,
    has_checkpoint: bool,
    /// Positions in the staging buffer `staged.1` are those after tick `staged.0`.
    staged: Option<(u64, usize)>,
    /// Someone read positions since the last tick: copy them out with the next.
    streaming: AtomicBool,
    /// The positions last read this tick: the server asks for them more
    /// than once a tick (frames, the Rerun stream). Cleared whenever the
    /// positions change.
    read_cache: Mutex<Option<Particles>>,
    next_staging: usize,
    /// GPU time of the last tick's compute pass, ms (timestamp queries).
    gpu_ms: Option<f64>,
}

fn bytes_of_floats(len: usize) -> u64 {
    (len.max(1) * 4) as u64
}

impl GpuSolver {
    /// A fabric at its rest layout on `gpu`. Fails where its buffers exceed
    /// what the adapter can bind.
    pub fn new(
        gpu: Arc<GpuContext>,
        spec: FabricSpec,
        model: Model,
        params: SimParams,
    ) -> SpecResult<GpuSolver> {
        let host = CpuSolver::new(spec, model, params)?;
        let dims = host.lattice.dims;
        let (m, n, species) = (dims.m, dims.n, dims.species);
        let points = m * n;
        let statics = host.lattice.link_static.len();
        let grid = (
            (m - 1).div_ceil(WIND_GRID) + 1,
            (n - 1).div_ceil(WIND_GRID) + 1,
        );
        let partial_count = m.div_ceil(MEASURE_GROUP as usize) * n;
        let inv_mass = statics;
        let tether_index = inv_mass + points * species;
        let tether_bound = tether_index + TETHERS_PER_POINT * points;
        let fabric_len = tether_bound + species * TETHERS_PER_POINT * points;
        let wind = n * 6 * m;
        let partials = wind + grid.0 * grid.1 * 4;
        let work_len = partials + partial_count;
        let broken_cap = (m - 1) * n + m * (n - 1);
        let offsets = Offsets {
            inv_mass,
            tether_index,
            tether_bound,
            fabric_len,
            wind,
            partials,
            partial_count,
            work_len,
            grid,
            broken_cap,
        };
        let limit = gpu.limits.max_storage_buffer_binding_size;
        for (what, floats) in [
            ("link statics and tethers", fabric_len),
            ("positions", dims.len()),
            ("work", work_len),
            ("report", REPORT_HEADER + broken_cap),
        ] {
            let need = bytes_of_floats(floats);
            if need > limit || need > gpu.limits.max_buffer_size {
                return Err(SpecError::field(
                    "spec",
                    format!(
                        "{m}×{n} needs a {:.0} MB {what} buffer; the {} adapter binds at most {:.0} MB",
                        need as f64 / 1e6,
                        gpu.adapter_name(),
                        limit as f64 / 1e6
                    ),
                ));
            }
        }
        let bufs = Buffers::new(&gpu, dims.len(), offsets, 1, 1);
        let mut solver = GpuSolver {
            host,
            gpu,
            offsets,
            bufs,
            rot: 0,
            host_fresh: true,
            upload_positions: true,
            dirty_rows: Some((0, n)),
            inv_mass_dirty: true,
            tether_generation: None,
            has_checkpoint: false,
            staged: None,
            streaming: AtomicBool::new(false),
            read_cache: Mutex::new(None),
            next_staging: 0,
            gpu_ms: None,
        };
        solver.upload_pending();
        Ok(solver)
    }

    fn forget_reads(&mut self) {
        *self.read_cache.get_mut().unwrap_or_else(|e| e.into_inner()) = None;
    }

    /// The adapter this fabric runs on.
    pub fn adapter_name(&self) -> String {
        self.gpu.adapter_name()
    }

    /// GPU time of the last tick's substeps, ms, where the adapter has
    /// timestamp queries.
    pub fn last_gpu_ms(&self) -> Option<f64> {
        self.gpu_ms
    }

    fn role(&self, k: usize) -> &wgpu::Buffer {
        &self.bufs.positions[(self.rot + k) % 3]
    }

    /// Everything the host changed since the last tick, up to the GPU.
    fn upload_pending(&mut self) {
        let q = &self.gpu.queue;
        let lattice = &self.host.lattice;
        if self.upload_positions {
            q.write_buffer(self.role(1), 0, bytemuck::cast_slice(&lattice.pos));
            q.write_buffer(self.role(0), 0, bytemuck::cast_slice(&lattice.prev));
            self.upload_positions = false;
            self.staged = None;
        }
        if let Some((t0, t1)) = self.dirty_rows.take() {
            let row = lattice.link_static.len() / lattice.dims.n;
            let t1 = t1.min(lattice.dims.n);
            if t0 < t1 {
                q.write_buffer(
                    &self.bufs.fabric,
                    (t0 * row * 4) as u64,
                    bytemuck::cast_slice(&lattice.link_static[t0 * row..t1 * row]),
                );
            }
        }
        if self.inv_mass_dirty {
            q.write_buffer(
                &self.bufs.fabric,
                (self.offsets.inv_mass * 4) as u64,
                bytemuck::cast_slice(&lattice.inv_mass),
            );
            self.inv_mass_dirty = false;
        }
        let generation = self.host.tether_plan_generation;
        if self.tether_generation != Some(generation) {
            let plan = &self.host.tether_plan;
            let points = lattice.dims.m * lattice.dims.n;
            let species = lattice.dims.species;
            let (index, bound): (Vec<u32>, Vec<f32>) =
                if plan.index.len() == TETHERS_PER_POINT * points {
                    // The shader reads a negative bound as "no tether" (WGSL
                    // compilers may assume floats are finite).
                    (
                        plan.index.clone(),
                        plan.bound
                            .iter()
                            .map(|&b| if b.is_finite() { b } else { -1.0 })
                            .collect(),
                    )
                } else {
                    (
                        vec![u32::MAX; TETHERS_PER_POINT * points],
                        vec![-1.0; species * TETHERS_PER_POINT * points],
                    )
                };
            q.write_buffer(
                &self.bufs.fabric,
                (self.offsets.tether_index * 4) as u64,
                bytemuck::cast_slice(&index),
            );
            q.write_buffer(
                &self.bufs.fabric,
                (self.offsets.tether_bound * 4) as u64,
                bytemuck::cast_slice(&bound),
            );
            self.tether_generation = Some(generation);
        }
    }

    /// Rows whose link statics a change to `links` touches.
    fn mark_links(&mut self, links: &[LinkId]) {
        for link in links {
            let t = link.t as usize;
            let (a, b) = (t.saturating_sub(2), t + 3);
            self.dirty_rows = Some(match self.dirty_rows {
                Some((x, y)) => (x.min(a), y.max(b)),
                None => (a, b),
            });
        }
    }

    fn mark_all(&mut self) {
        self.dirty_rows = Some((0, self.host.lattice.dims.n));
        self.inv_mass_dirty = true;
        self.tether_generation = None;
    }

    /// Read a whole buffer (blocking).
    fn read(&self, source: &wgpu::Buffer, floats: usize) -> Vec<f32> {
        let size = (floats * 4) as u64;
        let staging = self.gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(source, 0, &staging, 0, size);
        self.gpu.queue.submit([encoder.finish()]);
        map_blocking(&self.gpu.device, &staging, 0..size, |bytes| {
            bytemuck::cast_slice::<u8, f32>(bytes).to_vec()
        })
    }

    /// Bring the mirror's positions up to date with the GPU.
    fn sync_host(&mut self) {
        if self.host_fresh {
            return;
        }
        let len = self.host.lattice.dims.len();
        let pos = self.read(self.role(1), len);
        let prev = self.read(self.role(0), len);
        self.host.lattice.pos = pos;
        self.host.lattice.prev = prev;
        self.host_fresh = true;
    }

    /// The substep's uniform block.
    fn step_block(&self, inputs: &TickInputs, k: u32, pins: usize, anchors: usize) -> Step {
        let host = &self.host;
        let lattice = &host.lattice;
        let dims = lattice.dims;
        let params = &host.params;
        let tau = inputs.tau;
        let inv_tau = 1.0 / tau;
        let mut geom = [[0i32; 4]; MAX_GROUPS];
        let mut coeff = [[0f32; 4]; MAX_GROUPS];
        let find = |kind: GroupKind| {
            lattice
                .groups
                .iter()
                .position(|g| g.kind == kind)
                .unwrap_or(0) as u32
        };
        for (i, g) in lattice.groups.iter().enumerate() {
            let kind = match g.kind {
                GroupKind::Stretch(LinkDir::Weft) => 0.0,
                GroupKind::Stretch(LinkDir::Warp) => 1.0,
                GroupKind::Bend(LinkDir::Weft) => 2.0,
                GroupKind::Bend(LinkDir::Warp) => 3.0,
                GroupKind::Shear => 4.0,
                GroupKind::Interlace => 5.0,
            };
            geom[i] = [g.from as i32, g.to as i32, g.ds as i32, g.dt as i32];
            coeff[i] = [
                g.coeff.k,
                g.coeff.c * inv_tau,
                g.coeff.k * g.coeff.compression_ratio,
                kind,
            ];
        }
        let wind = inputs.wind;
        let half_rho = 0.5 * params.air_density_kg_m3;
        let weight = params.gravity * lattice.particle_mass;
        let tear = |s: f32| if s.is_finite() { s } else { -1.0 };
        Step {
            m: dims.m as u32,
            n: dims.n as u32,
            species: dims.species as u32,
            group_count: lattice.groups.len() as u32,
            tau,
            keep: 1.0 - params.damping,
            time_s: (host.time_s + (k as f64) * tau as f64) as f32,
            bound: 1.0 + params.strain_limit,
            weight: [weight.x, weight.y, weight.z, 0.0],
            wind: [
                wind.velocity.x,
                wind.velocity.y,
                wind.velocity.z,
                wind.gust_amplitude,
            ],
            gust_hz: wind.gust_frequency_hz,
            turbulence: wind.turbulence,
            turbulence_scale: wind.turbulence_scale_m,
            drag: half_rho * params.drag_coefficient,
            lift: half_rho * params.lift_coefficient,
            slide: lattice.slide,
            omega: params.strain_relaxation,
            fraction: (k + 1) as f32 / inputs.substeps as f32,
            iterations: params.strain_iterations,
            pin_count: pins as u32,
            anchor_count: anchors as u32,
            collider_count: inputs.colliders.len().min(MAX_COLLIDERS) as u32,
            gap: inputs.clearance,
            friction: inputs.friction,
            wind_on: u32::from(self.wind_on(inputs)),
            airy: u32::from(params.air_density_kg_m3 > 0.0),
            grid_m: self.offsets.grid.0 as u32,
            grid_n: self.offsets.grid.1 as u32,
            tear_weft: tear(inputs.tear[0]),
            tear_warp: tear(inputs.tear[1]),
            inv_mass_at: self.offsets.inv_mass as u32,
            tether_index_at: self.offsets.tether_index as u32,
            tether_bound_at: self.offsets.tether_bound as u32,
            wind_at: self.offsets.wind as u32,
            partials_at: self.offsets.partials as u32,
            broken_cap: self.offsets.broken_cap as u32,
            weft_stretch: find(GroupKind::Stretch(LinkDir::Weft)),
            warp_stretch: find(GroupKind::Stretch(LinkDir::Warp)),
            shear: find(GroupKind::Shear),
            pad: [0; 3],
            geom,
            coeff,
        }
    }

    fn wind_on(&self, inputs: &TickInputs) -> bool {
        self.host.params.air_density_kg_m3 > 0.0 && inputs.wind.velocity != Vec3::ZERO
    }

    /// Anchors (one per pin, in the tethers' order) and one entry per
    /// pinned particle (the last pin holding it wins, as on the CPU).
    fn pin_tables(&self) -> (Vec<Anchor>, Vec<PinEntry>) {
        let host = &self.host;
        let order: HashMap<PinId, u32> = host
            .tether_pins
            .iter()
            .enumerate()
            .map(|(i, &id)| (id, i as u32))
            .collect();
        let v4 = |v: [f32; 3]| [v[0], v[1], v[2], 0.0];
        let mut anchors = vec![Anchor::default(); host.tether_pins.len()];
        let mut entries: Vec<PinEntry> = Vec::new();
        let mut slot: HashMap<(usize, usize, usize), usize> = HashMap::new();
        for (id, p) in &host.pins {
            let a = order[id];
            let anchor = &mut anchors[a as usize];
            anchor.start = v4(p.start);
            anchor.target = v4(p.target);
            for &(sp, offset) in &p.offsets {
                if sp == 0 {
                    anchor.offset_weft = v4(offset)
                } else {
                    anchor.offset_warp = v4(offset)
                }
                let entry = PinEntry {
                    s: p.pin.s as u32,
                    t: p.pin.t as u32,
                    sp: sp as u32,
                    anchor: a,
                };
                match slot.get(&(p.pin.s, p.pin.t, sp)) {
                    Some(&i) => entries[i] = entry,
                    None => {
                        slot.insert((p.pin.s, p.pin.t, sp), entries.len());
                        entries.push(entry);
                    }
                }
            }
        }
        (anchors, entries)
    }

    fn colliders_block(inputs: &TickInputs) -> Colliders {
        let mut block = Colliders {
            items: [GpuCollider::default(); MAX_COLLIDERS],
        };
        for (slot, c) in block.items.iter_mut().zip(&inputs.colliders) {
            let v4 = |v: Vec3| [v.x, v.y, v.z, 0.0];
            let (kind, radius, a, b, rotation) = match c.shape {
                Shape::Plane { point, normal } => (0.0, 0.0, point, normal, [0.0, 0.0, 0.0, 1.0]),
                Shape::Sphere { center, radius } => {
                    (1.0, radius, center, Vec3::ZERO, [0.0, 0.0, 0.0, 1.0])
                }
                Shape::Capsule { a, b, radius } => (2.0, radius, a, b, [0.0, 0.0, 0.0, 1.0]),
                Shape::Box {
                    center,
                    half_extents,
                    rotation,
                } => (3.0, 0.0, center, half_extents, rotation.to_array()),
            };
            *slot = GpuCollider {
                head: [kind, c.thickness_m, c.friction, radius],
                a: v4(a),
                b: v4(b),
                rotation,
            };
        }
        block
    }

    /// Encode one tick's substeps into `pass`.
    fn encode_substeps(&self, pass: &mut wgpu::ComputePass<'_>, inputs: &TickInputs, pinned: bool) {
        let p = &self.gpu.pipelines;
        let dims = self.host.lattice.dims;
        let (m, n, species) = (dims.m as u32, dims.n as u32, dims.species as u32);
        let gx = m.div_ceil(GROUP);
        let params = &self.host.params;
        let limiting = params.strain_limit.is_finite();
        let shared = dims.m <= SHARED_ROW;
        let weft = if shared {
            &p.weft_shared
        } else {
            &p.weft_global
        };
        let tethers = limiting && !self.host.tether_pins.is_empty();
        for k in 0..inputs.substeps {
            let rot = (self.rot + k as usize) % 3;
            pass.set_bind_group(
                0,
                &self.bufs.bind_groups[rot],
                &[(k as u64 * STEP_SLOT) as u32],
            );
            pass.set_pipeline(&p.mids);
            pass.dispatch_workgroups(gx, n, 1);
            if self.wind_on(inputs) {
                pass.set_pipeline(&p.wind_grid);
                pass.dispatch_workgroups(
                    (self.offsets.grid.0 as u32).div_ceil(GROUP),
                    self.offsets.grid.1 as u32,
                    1,
                );
            }
            pass.set_pipeline(&p.integrate);
            pass.dispatch_workgroups(gx, n, species);
            if pinned {
                pass.set_pipeline(&p.apply_pins);
                pass.dispatch_workgroups((self.bufs.pin_capacity as u32).div_ceil(GROUP), 1, 1);
            }
            if limiting {
                if self.host.model == Model::Pair {
                    // Weft links move only weft particles and warp links only
                    // warp ones: all weft iterations, then all warp ones, as
                    // on the CPU.
                    pass.set_pipeline(&weft[0]);
                    pass.dispatch_workgroups(n, 1, 1);
                    pass.set_pipeline(&p.warp[0]);
                    pass.dispatch_workgroups(gx, 1, 1);
                } else {
                    for iteration in 0..params.strain_iterations {
                        let variant = 1 + (iteration % 2) as usize;
                        pass.set_pipeline(&weft[variant]);
                        pass.dispatch_workgroups(n, 1, 1);
                        pass.set_pipeline(&p.warp[variant]);
                        pass.dispatch_workgroups(gx, 1, 1);
                    }
                }
                if tethers {
                    pass.set_pipeline(&p.tethers);
                    pass.dispatch_workgroups(gx, n, species);
                }
            }
            if !inputs.colliders.is_empty() {
                pass.set_pipeline(&p.collide);
                pass.dispatch_workgroups(gx, n, 1);
            }
            if k + 1 == inputs.substeps {
                pass.set_pipeline(&p.measure);
                pass.dispatch_workgroups(m.div_ceil(MEASURE_GROUP), n, 1);
            }
        }
    }

    /// Broken links words `[dir << 24 | s << 12 | t]` in the CPU's order
    /// (row, weft before warp, `s`).
    fn decode_broken(words: &[u32]) -> Vec<LinkId> {
        let mut links: Vec<LinkId> = words
            .iter()
            .map(|&w| LinkId {
                dir: if w >> 24 == 0 {
                    LinkDir::Weft
                } else {
                    LinkDir::Warp
                },
                s: (w >> 12) & 0xfff,
                t: w & 0xfff,
            })
            .collect();
        links.sort_by_key(|l| (l.t, l.dir as u8, l.s));
        links
    }

    fn rebuild_buffers_for(&mut self, anchors: usize, pins: usize) {
        if anchors > self.bufs.anchor_capacity || pins > self.bufs.pin_capacity {
            let anchor_capacity = anchors.max(self.bufs.anchor_capacity).next_power_of_two();
            let pin_capacity = pins.max(self.bufs.pin_capacity).next_power_of_two();
            self.bufs
                .resize_pins(&self.gpu, anchor_capacity, pin_capacity);
        }
    }

    fn staged_particles(&self, staging: usize) -> Particles {
        let dims = self.host.lattice.dims;
        let size = (dims.len() * 4) as u64;
        let buf = map_blocking(
            &self.gpu.device,
            &self.bufs.staging[staging],
            0..size,
            |bytes| bytemuck::cast_slice::<u8, f32>(bytes).to_vec(),
        );
        particles_of(&buf, dims.m, dims.n, dims.species)
    }
}

/// Positions in the row-blocked layout, as [`Particles`].
fn particles_of(buf: &[f32], m: usize, n: usize, species: usize) -> Particles {
    let collect = |sp: usize| {
        let mut v = Vec::with_capacity(m * n);
        for t in 0..n {
            let at = |c: usize| ((t * species + sp) * 3 + c) * m;
            let (x, y, z) = (&buf[at(0)..][..m], &buf[at(1)..][..m], &buf[at(2)..][..m]);
            v.extend((0..m).map(|s| Vec3::new(x[s], y[s], z[s])));
        }
        v
    };
    Particles {
        m,
        n,
        weft: collect(0),
        warp: if species == 2 { collect(1) } else { Vec::new() },
    }
}

/// Map `range` of `buffer` for reading, wait, and pass its bytes to `read`.
fn map_blocking<T>(
    device: &wgpu::Device,
    buffer: &wgpu::Buffer,
    range: std::ops::Range<u64>,
    read: impl FnOnce(&[u8]) -> T,
) -> T {
    let (tx, rx) = std::sync::mpsc::channel();
    buffer.map_async(wgpu::MapMode::Read, range.clone(), move |r| {
        let _ = tx.send(r);
    });
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .expect("the GPU device was lost");
    rx.recv()
        .expect("map callback")
        .expect("a readback buffer maps");
    let out = {
        let view = buffer.get_mapped_range(range).expect("mapped range");
        read(&view)
    };
    buffer.unmap();
    out
}

/// The anchor and pin-entry buffers, for this many of each.
fn pin_buffers(device: &wgpu::Device, anchors: usize, pins: usize) -> (wgpu::Buffer, wgpu::Buffer) {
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
    fn new(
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
    fn resize_pins(&mut self, gpu: &GpuContext, anchor_capacity: usize, pin_capacity: usize) {
        (self.anchors, self.pins) = pin_buffers(&gpu.device, anchor_capacity, pin_capacity);
        self.anchor_capacity = anchor_capacity;
        self.pin_capacity = pin_capacity;
        self.bind(gpu);
    }

    fn bind(&mut self, gpu: &GpuContext) {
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

impl Solver for GpuSolver {
    fn model(&self) -> Model {
        self.host.model()
    }

    fn backend(&self) -> &'static str {
        "gpu"
    }

    fn spec(&self) -> &FabricSpec {
        self.host.spec()
    }

    fn params(&self) -> &SimParams {
        self.host.params()
    }

    fn set_params(&mut self, params: SimParams) -> CommandResult<()> {
        self.host.set_params(params)
    }

    fn tick(&mut self, scene: &Scene) -> StepReport {
        self.forget_reads();
        let inputs = self.host.tick_inputs(scene);
        let (anchors, entries) = self.pin_tables();
        self.rebuild_buffers_for(anchors.len(), entries.len());
        self.upload_pending();
        let gpu = Arc::clone(&self.gpu);
        let (device, queue) = (&gpu.device, &gpu.queue);
        if !anchors.is_empty() {
            queue.write_buffer(&self.bufs.anchors, 0, bytemuck::cast_slice(&anchors));
        }
        if !entries.is_empty() {
            queue.write_buffer(&self.bufs.pins, 0, bytemuck::cast_slice(&entries));
        }
        queue.write_buffer(
            &self.bufs.colliders,
            0,
            bytemuck::bytes_of(&Self::colliders_block(&inputs)),
        );
        let mut steps = vec![0u8; inputs.substeps as usize * STEP_SLOT as usize];
        for k in 0..inputs.substeps {
            let block = self.step_block(&inputs, k, entries.len(), anchors.len());
            let at = k as usize * STEP_SLOT as usize;
            steps[at..at + std::mem::size_of::<Step>()].copy_from_slice(bytemuck::bytes_of(&block));
        }
        queue.write_buffer(&self.bufs.steps, 0, &steps);
        queue.write_buffer(
            &self.bufs.report,
            0,
            bytemuck::cast_slice(&[0u32; REPORT_HEADER]),
        );

        let dims = self.host.lattice.dims;
        let bytes = (dims.len() * 4) as u64;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("tick"),
        });
        encoder.copy_buffer_to_buffer(self.role(1), 0, &self.bufs.last_good, 0, bytes);
        {
            let timestamp_writes =
                self.bufs
                    .timestamps
                    .as_ref()
                    .map(|(set, _)| wgpu::ComputePassTimestampWrites {
                        query_set: set,
                        beginning_of_pass_write_index: Some(0),
                        end_of_pass_write_index: Some(1),
                    });
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("substeps"),
                timestamp_writes,
            });
            self.encode_substeps(&mut pass, &inputs, !entries.is_empty());
        }
        let o = self.offsets;
        let inline = INLINE_BROKEN.min(o.broken_cap);
        let header_bytes = ((REPORT_HEADER + inline) * 4) as u64;
        encoder.copy_buffer_to_buffer(&self.bufs.report, 0, &self.bufs.readback, 0, header_bytes);
        encoder.copy_buffer_to_buffer(
            &self.bufs.work,
            (o.partials * 4) as u64,
            &self.bufs.readback,
            header_bytes,
            (o.partial_count * 4) as u64,
        );
        let ts_at = header_bytes + (o.partial_count * 4) as u64;
        if let Some((set, resolve)) = &self.bufs.timestamps {
            encoder.resolve_query_set(set, 0..2, resolve, 0);
            encoder.copy_buffer_to_buffer(resolve, 0, &self.bufs.readback, ts_at, 16);
        }
        let final_rot = (self.rot + inputs.substeps as usize) % 3;
        let staging = self.next_staging;
        let streaming = self.streaming.swap(false, Ordering::Relaxed);
        if streaming {
            // After the last substep the final state is in the buffer that was
            // that substep's `next`: role 1 of the rotation after it.
            encoder.copy_buffer_to_buffer(
                &self.bufs.positions[(final_rot + 1) % 3],
                0,
                &self.bufs.staging[staging],
                0,
                bytes,
            );
        }
        queue.submit([encoder.finish()]);
        self.rot = final_rot;
        self.host_fresh = false;
        self.staged = None;

        let period = queue.get_timestamp_period() as f64;
        let has_ts = self.bufs.timestamps.is_some();
        let (words, partials, ticks) = map_blocking(
            device,
            &self.bufs.readback,
            0..ts_at + if has_ts { 16 } else { 0 },
            |b| {
                let words: Vec<u32> =
                    bytemuck::cast_slice::<u8, u32>(&b[..header_bytes as usize]).to_vec();
                let partials: Vec<f32> =
                    bytemuck::cast_slice::<u8, f32>(&b[header_bytes as usize..ts_at as usize])
                        .to_vec();
                let ticks: Option<[u64; 2]> = has_ts
                    .then(|| bytemuck::pod_read_unaligned(&b[ts_at as usize..ts_at as usize + 16]));
                (words, partials, ticks)
            },
        );
        self.gpu_ms = ticks
            .filter(|[a, b]| b > a)
            .map(|[a, b]| (b - a) as f64 * period / 1e6);
        let count = words[3] as usize;
        let mut broken_words: Vec<u32> =
            words[REPORT_HEADER..REPORT_HEADER + count.min(inline)].to_vec();
        if count > inline {
            let rest = self.read(&self.bufs.report, REPORT_HEADER + count.min(o.broken_cap));
            broken_words = bytemuck::cast_slice::<f32, u32>(&rest[REPORT_HEADER..]).to_vec();
        }
        if streaming {
            self.staged = Some((self.host.tick + 1, staging));
            self.next_staging = 1 - staging;
        }

        let tau = inputs.tau as f64;
        let half_mass_over_tau2 = 0.5 * self.host.lattice.particle_mass as f64 / (tau * tau);
        let kinetic: f64 = partials.iter().map(|&p| p as f64).sum::<f64>() * half_mass_over_tau2;
        let mut report = StepReport {
            substeps: inputs.substeps,
            kinetic_energy_j: kinetic,
            max_strain: [f32::from_bits(words[0]), f32::from_bits(words[1])],
            ..StepReport::default()
        };
        let finite = words[2] == 0 && kinetic.is_finite();
        self.host
            .register_overloads(Self::decode_broken(&broken_words), &mut report);
        let torn = report.torn.clone();
        self.mark_links(&torn);
        match self
            .host
            .finish_tick(&mut report, finite, self.has_checkpoint)
        {
            TickEnd::Fine { checkpoint } => {
                if checkpoint {
                    let mut encoder = device.create_command_encoder(&Default::default());
                    encoder.copy_buffer_to_buffer(
                        &self.bufs.last_good,
                        0,
                        &self.bufs.checkpoint,
                        0,
                        bytes,
                    );
                    queue.submit([encoder.finish()]);
                    self.has_checkpoint = true;
                }
            }
            TickEnd::Restore(to) => {
                self.staged = None;
                match to {
                    Rollback::TickStart | Rollback::Checkpoint => {
                        let from = if matches!(to, Rollback::TickStart) {
                            &self.bufs.last_good
                        } else {
                            &self.bufs.checkpoint
                        };
                        let mut encoder = device.create_command_encoder(&Default::default());
                        encoder.copy_buffer_to_buffer(from, 0, self.role(1), 0, bytes);
                        encoder.copy_buffer_to_buffer(from, 0, self.role(0), 0, bytes);
                        queue.submit([encoder.finish()]);
                    }
                    Rollback::Layout => {
                        self.host.lay_out();
                        self.host_fresh = true;
                        self.upload_positions = true;
                    }
                }
            }
        }
        report
    }

    fn tick_count(&self) -> u64 {
        self.host.tick_count()
    }

    fn pin(&mut self, pin: Pin) -> CommandResult<PinId> {
        self.sync_host();
        let id = self.host.pin(pin)?;
        self.inv_mass_dirty = true;
        Ok(id)
    }

    fn pin_edge(&mut self, edge: Edge) -> CommandResult<Vec<PinId>> {
        self.sync_host();
        let ids = self.host.pin_edge(edge)?;
        self.inv_mass_dirty = true;
        Ok(ids)
    }

    fn move_pin(&mut self, id: PinId, target: Vec3) -> CommandResult<()> {
        self.host.move_pin(id, target)
    }

    fn unpin(&mut self, id: PinId) -> CommandResult<()> {
        self.host.unpin(id)?;
        self.inv_mass_dirty = true;
        Ok(())
    }

    fn pins(&self) -> Vec<(PinId, Pin)> {
        self.host.pins()
    }

    fn cut(&mut self, cut: &Cut) -> CommandResult<Vec<LinkId>> {
        self.sync_host();
        let severed = self.host.cut(cut)?;
        self.mark_links(&severed);
        Ok(severed)
    }

    fn tear_links(&mut self, links: &[LinkId]) -> CommandResult<Vec<LinkId>> {
        let changed = self.host.tear_links(links)?;
        self.mark_links(&changed);
        Ok(changed)
    }

    fn mend_links(&mut self, links: &[LinkId]) -> CommandResult<Vec<LinkId>> {
        let changed = self.host.mend_links(links)?;
        self.mark_links(&changed);
        Ok(changed)
    }

    fn connectivity(&self) -> &Connectivity {
        self.host.connectivity()
    }

    fn set_draft(&mut self, draft: Draft) -> CommandResult<()> {
        self.host.set_draft(draft)?;
        self.dirty_rows = Some((0, self.host.lattice.dims.n));
        Ok(())
    }

    fn reset(&mut self) {
        self.forget_reads();
        self.host.reset();
        self.staged = None;
        self.host_fresh = true;
        self.upload_positions = true;
        self.has_checkpoint = false;
        self.mark_all();
    }

    fn particles(&self) -> Particles {
        // A reader now is likely a reader every tick (a stream): copy the
        // positions out with the next tick.
        self.streaming.store(true, Ordering::Relaxed);
        let mut cache = self.read_cache.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(p) = &*cache {
            return p.clone();
        }
        let p = if let Some((tick, staging)) = self.staged
            && tick == self.host.tick
        {
            self.staged_particles(staging)
        } else if self.host_fresh {
            self.host.particles()
        } else {
            let dims = self.host.lattice.dims;
            particles_of(
                &self.read(self.role(1), dims.len()),
                dims.m,
                dims.n,
                dims.species,
            )
        };
        *cache = Some(p.clone());
        p
    }

    fn energy(&self) -> Energy {
        if self.host_fresh {
            return self.host.energy();
        }
        let mut host = self.host.clone();
        let len = host.lattice.dims.len();
        host.lattice.pos = self.read(self.role(1), len);
        host.lattice.prev = self.read(self.role(0), len);
        host.energy()
    }

    fn save(&self) -> FabricState {
        let mut state = self.host.save();
        if !self.host_fresh {
            let len = self.host.lattice.dims.len();
            state.positions = self.read(self.role(1), len);
            state.previous = self.read(self.role(0), len);
        }
        state
    }

    fn load(&mut self, state: &FabricState) -> CommandResult<()> {
        self.host.load(state)?;
        self.forget_reads();
        self.staged = None;
        self.host_fresh = true;
        self.upload_positions = true;
        self.has_checkpoint = false;
        self.mark_all();
        Ok(())
    }
}
