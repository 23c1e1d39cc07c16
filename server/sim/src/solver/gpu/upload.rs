//! What goes up before a tick: rows that commands changed, the tether plan, pins, colliders and one `Step` uniform per substep.

use std::collections::HashMap;

use glam::Vec3;

use super::layout::{
    Anchor, Collider as GpuCollider, Colliders, MAX_GROUPS, PinEntry, REPORT_HEADER, STEP_SLOT,
    Step,
};

use crate::connectivity::{LinkDir, LinkId, TETHERS_PER_POINT};
use crate::scene::{MAX_COLLIDERS, Shape};
use crate::solver::PinId;
use crate::solver::cpu::TickInputs;
use crate::solver::lattice::GroupKind;

use super::solver::GpuSolver;

impl GpuSolver {
    /// Everything the host changed since the last tick, up to the GPU.
    pub(super) fn upload_pending(&mut self) {
        let q = &self.gpu.queue;
        let lattice = &self.host.lattice();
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
            // A point outside the outline is −1 to the shaders (`absent`).
            let mut w = std::borrow::Cow::Borrowed(&lattice.inv_mass[..]);
            if !lattice.absent.is_empty() {
                let (m, species) = (lattice.dims.m, lattice.dims.species);
                let w = w.to_mut();
                for (i, _) in lattice.absent.iter().enumerate().filter(|(_, a)| **a) {
                    for sp in 0..species {
                        w[((i / m) * species + sp) * m + i % m] = -1.0;
                    }
                }
            }
            q.write_buffer(
                &self.bufs.fabric,
                (self.offsets.inv_mass * 4) as u64,
                bytemuck::cast_slice(&w),
            );
            self.inv_mass_dirty = false;
        }
        let generation = self.host.tether_plan().1;
        if self.tether_generation != Some(generation) {
            let plan = self.host.tether_plan().0;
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
    pub(super) fn mark_links(&mut self, links: &[LinkId]) {
        for link in links {
            let t = link.t as usize;
            let (a, b) = (t.saturating_sub(2), t + 3);
            self.dirty_rows = Some(match self.dirty_rows {
                Some((x, y)) => (x.min(a), y.max(b)),
                None => (a, b),
            });
        }
    }

    pub(super) fn mark_all(&mut self) {
        self.dirty_rows = Some((0, self.host.lattice().dims.n));
        self.inv_mass_dirty = true;
        self.tether_generation = None;
    }

    /// The substep's uniform block.
    pub(super) fn step_block(
        &self,
        inputs: &TickInputs,
        k: u32,
        pins: usize,
        anchors: usize,
    ) -> Step {
        let host = &self.host;
        let lattice = &host.lattice();
        let dims = lattice.dims;
        let params = &host.sim_params();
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
                GroupKind::Stretch(LinkDir::Seam) | GroupKind::Bend(LinkDir::Seam) => {
                    unreachable!("no spring group runs along a seam")
                }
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
            time_s: (host.clock().1 + (k as f64) * tau as f64) as f32,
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

    pub(super) fn wind_on(&self, inputs: &TickInputs) -> bool {
        self.host.sim_params().air_density_kg_m3 > 0.0 && inputs.wind.velocity != Vec3::ZERO
    }

    /// Anchors (one per pin, in the tethers' order) and one entry per
    /// pinned particle (the last pin holding it wins, as on the CPU).
    pub(super) fn pin_tables(&self) -> (Vec<Anchor>, Vec<PinEntry>) {
        let host = &self.host;
        let order: HashMap<PinId, u32> = host
            .tether_pins()
            .iter()
            .enumerate()
            .map(|(i, &id)| (id, i as u32))
            .collect();
        let v4 = |v: [f32; 3]| [v[0], v[1], v[2], 0.0];
        let mut anchors = vec![Anchor::default(); host.tether_pins().len()];
        let mut entries: Vec<PinEntry> = Vec::new();
        let mut slot: HashMap<(usize, usize, usize), usize> = HashMap::new();
        for (id, p) in host.pin_states() {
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

    pub(super) fn colliders_block(inputs: &TickInputs) -> Colliders {
        let mut block = Colliders {
            items: [GpuCollider::default(); MAX_COLLIDERS],
        };
        for (slot, c) in block.items.iter_mut().zip(&inputs.colliders) {
            let v4 = |v: Vec3| [v.x, v.y, v.z, 0.0];
            let (kind, radius, a, b, rotation) = match &c.shape {
                &Shape::Plane { point, normal } => (0.0, 0.0, point, normal, [0.0, 0.0, 0.0, 1.0]),
                &Shape::Sphere { center, radius } => {
                    (1.0, radius, center, Vec3::ZERO, [0.0, 0.0, 0.0, 1.0])
                }
                &Shape::Capsule { a, b, radius } => (2.0, radius, a, b, [0.0, 0.0, 0.0, 1.0]),
                Shape::Box {
                    center,
                    half_extents,
                    rotation,
                } => (3.0, 0.0, *center, *half_extents, rotation.to_array()),
                // Left out by the GPU tick (`GpuSolver::tick`).
                Shape::Mesh { .. } => continue,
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

    /// Everything a tick uploads before its submission; whether any
    /// particle is pinned.
    pub(super) fn upload_tick(&mut self, inputs: &TickInputs) -> bool {
        let (anchors, entries) = self.pin_tables();
        self.rebuild_buffers_for(anchors.len(), entries.len());
        self.upload_pending();
        let queue = &self.gpu.queue;
        if !anchors.is_empty() {
            queue.write_buffer(&self.bufs.anchors, 0, bytemuck::cast_slice(&anchors));
        }
        if !entries.is_empty() {
            queue.write_buffer(&self.bufs.pins, 0, bytemuck::cast_slice(&entries));
        }
        queue.write_buffer(
            &self.bufs.colliders,
            0,
            bytemuck::bytes_of(&Self::colliders_block(inputs)),
        );
        let mut steps = vec![0u8; inputs.substeps as usize * STEP_SLOT as usize];
        for k in 0..inputs.substeps {
            let block = self.step_block(inputs, k, entries.len(), anchors.len());
            let at = k as usize * STEP_SLOT as usize;
            steps[at..at + std::mem::size_of::<Step>()].copy_from_slice(bytemuck::bytes_of(&block));
        }
        let queue = &self.gpu.queue;
        queue.write_buffer(&self.bufs.steps, 0, &steps);
        queue.write_buffer(
            &self.bufs.report,
            0,
            bytemuck::cast_slice(&[0u32; REPORT_HEADER]),
        );
        !entries.is_empty()
    }
}
