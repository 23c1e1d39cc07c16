use super::buffers::{Buffers, Offsets, bytes_of_floats};
use super::context::GpuContext;
use super::layout::{MEASURE_GROUP, REPORT_HEADER};
use super::readback::particles_of;
use glam::Vec3;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use crate::connectivity::{Connectivity, LinkId, TETHERS_PER_POINT};
use crate::cut::Cut;
use crate::draft::Draft;
use crate::error::{CommandError, CommandResult, SpecError, SpecResult};
use crate::params::SimParams;
use crate::scene::Scene;
use crate::solver::cpu::{Rollback, TickEnd};
use crate::solver::lattice::WIND_GRID;
use crate::solver::{CpuSolver, Edge, Energy, Model, Particles, Pin, PinId, Solver, StepReport};
use crate::spec::FabricSpec;
use crate::state::FabricState;

pub struct GpuSolver {
    pub(super) host: CpuSolver,
    pub(super) gpu: Arc<GpuContext>,
    pub(super) offsets: Offsets,
    pub(super) bufs: Buffers,
    pub(super) rot: usize,
    /// The mirror's positions are the current state.
    pub(super) host_fresh: bool,
    /// The mirror's positions must go up before the next tick.
    pub(super) upload_positions: bool,
    /// Rows of link statics to upload, `t0..t1`.
    pub(super) dirty_rows: Option<(usize, usize)>,
    pub(super) inv_mass_dirty: bool,
    /// The mirror's tether plan generation on the GPU (`None`: not yet).
    pub(super) tether_generation: Option<u64>,
    pub(super) has_checkpoint: bool,
    /// Positions in the staging buffer `staged.1` are those after tick `staged.0`.
    pub(super) staged: Option<(u64, usize)>,
    /// Someone read positions since the last tick: copy them out with the next.
    pub(super) streaming: AtomicBool,
    /// The positions last read this tick: the server asks for them more
    /// than once a tick (frames, the Rerun stream). Cleared whenever the
    /// positions change.
    pub(super) read_cache: Mutex<Option<Particles>>,
    pub(super) next_staging: usize,
    /// GPU time of the last tick's compute pass, ms (timestamp queries).
    pub(super) gpu_ms: Option<f64>,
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
        refuse_faithful(&params).map_err(|e| SpecError::field("params.method", e))?;
        if spec.garment.is_some() {
            return Err(SpecError::field(
                "garment",
                "garments run on the CPU backend: the WGSL solver has no seam pass yet",
            ));
        }
        let host = CpuSolver::new(spec, model, params)?;
        let dims = host.lattice().dims;
        let (m, n, species) = (dims.m, dims.n, dims.species);
        let points = m * n;
        let statics = host.lattice().link_static.len();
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

    pub(super) fn forget_reads(&mut self) {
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

    pub(super) fn role(&self, k: usize) -> &wgpu::Buffer {
        &self.bufs.positions[(self.rot + k) % 3]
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
        refuse_faithful(&params).map_err(|message| CommandError::OutOfRange {
            field: "params.method",
            message,
        })?;
        self.host.set_params(params)
    }

    /// One tick, in order:
    /// - the host's shared start (tethers, the scene's usable parts);
    /// - uploads: changed rows, pins, colliders, one `Step` per substep;
    /// - one submission: the rollback copy, every substep's passes, the
    ///   report's copies (and the final positions, if someone streams them);
    /// - the report read back: strains, overloaded links, kinetic energy;
    /// - the host's shared end: tears, the clock, checkpoint or rollback.
    fn tick(&mut self, scene: &Scene) -> StepReport {
        self.forget_reads();
        let mut inputs = self.host.tick_inputs(scene);
        // Not on the GPU yet: body meshes (their distance grids) and collider
        // motion within a tick. A mesh collider is left out (the server
        // refuses one on a GPU session); a moving collider jumps at the
        // tick's start, as every collider did before motion.
        inputs.motions.clear();
        inputs
            .colliders
            .retain(|c| !matches!(c.shape, crate::scene::Shape::Mesh { .. }));
        let has_pins = self.upload_tick(&inputs);
        let submitted = self.submit_tick(&inputs, has_pins);
        let read = self.read_report(&submitted);
        let tau = inputs.tau as f64;
        let half_mass_over_tau2 = 0.5 * self.host.lattice().particle_mass as f64 / (tau * tau);
        let kinetic: f64 =
            read.partials.iter().map(|&p| p as f64).sum::<f64>() * half_mass_over_tau2;
        let mut report = StepReport {
            substeps: inputs.substeps,
            kinetic_energy_j: kinetic,
            max_strain: read.max_strain,
            ..StepReport::default()
        };
        let finite = read.finite && kinetic.is_finite();
        self.host
            .register_overloads(Self::decode_broken(&read.broken_words), &mut report);
        let torn = report.torn.clone();
        self.mark_links(&torn);
        let end = self
            .host
            .finish_tick(&mut report, finite, self.has_checkpoint);
        self.end_tick(end);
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

    fn absent_points(&self) -> &[bool] {
        self.host.absent_points()
    }

    fn set_draft(&mut self, draft: Draft) -> CommandResult<()> {
        self.host.set_draft(draft)?;
        self.dirty_rows = Some((0, self.host.lattice().dims.n));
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
            && tick == self.host.clock().0
        {
            self.staged_particles(staging)
        } else if self.host_fresh {
            self.host.particles()
        } else {
            let dims = self.host.lattice().dims;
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
        let len = host.lattice().dims.len();
        host.set_positions(self.read(self.role(1), len), self.read(self.role(0), len));
        host.energy()
    }

    fn save(&self) -> FabricState {
        let mut state = self.host.save();
        if !self.host_fresh {
            let len = self.host.lattice().dims.len();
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

impl GpuSolver {
    /// After the host's end of a tick: a checkpoint copied on the GPU, or
    /// the particles put back where the host says.
    fn end_tick(&mut self, end: TickEnd) {
        let gpu = Arc::clone(&self.gpu);
        let (device, queue) = (&gpu.device, &gpu.queue);
        let bytes = (self.host.lattice().dims.len() * 4) as u64;
        match end {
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
                        self.host.lay_out_again();
                        self.host_fresh = true;
                        self.upload_positions = true;
                    }
                }
            }
        }
    }
}

/// The WGSL passes are the capped solver's; the faithful one runs on the
/// CPU backend only, until its projection has shaders of its own.
fn refuse_faithful(params: &SimParams) -> Result<(), String> {
    match params.method {
        crate::params::Method::Capped => Ok(()),
        m => Err(format!(
            "the {} solver runs on the CPU backend only (the GPU backend has the capped one)",
            m.name()
        )),
    }
}
