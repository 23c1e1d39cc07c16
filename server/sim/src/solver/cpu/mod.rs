//! The CPU solver: the reference implementation of [`Solver`], parallel over
//! rows with rayon (in whatever rayon pool the caller runs it).

mod clip;
mod contact;
mod fit;
mod host;
mod layout;
#[cfg(feature = "gpu")]
mod mirror;
mod state;

use std::collections::BTreeMap;

use glam::Vec3;

use super::coefficients::Coefficients;
use super::lattice::{Dims, Faithful, Group, GroupKind, Lattice, SeamPlan, StepCtx, TetherPlan};
use super::{Edge, Energy, Model, Particles, Pin, PinId, PinWhich, Solver, StepReport};
use crate::connectivity::{Connectivity, LinkDir, LinkId, Tethers};
use crate::cut::{Blade, Cut};
use crate::draft::Draft;
use crate::error::{CommandError, CommandResult, SpecResult};
use crate::interlace::{class_of_code, code};
use crate::params::{MAX_COORDINATE_M, SimParams};
use crate::scene::{Scene, Wind};
use crate::spec::FabricSpec;
use crate::state::{FabricState, PinState};

#[cfg(feature = "gpu")]
pub(super) use host::TickInputs;
pub(super) use host::{Rollback, TickEnd};

/// The reference solver: every pass of the lattice on the CPU, and the
/// host bookkeeping of `host.rs` around them.
#[derive(Clone, Debug)]
pub struct CpuSolver {
    model: Model,
    spec: FabricSpec,
    params: SimParams,
    lattice: Lattice,
    conn: Connectivity,
    pins: BTreeMap<PinId, PinState>,
    next_pin_id: PinId,
    tick: u64,
    time_s: f64,
    /// Positions at the start of the current tick, for rollback.
    last_good: Vec<f32>,
    /// Positions at the start of a tick every [`CHECKPOINT_TICKS`] that ended finite.
    checkpoint: Vec<f32>,
    /// Consecutive ticks that went non-finite.
    failures: u32,
    /// Links past their tear strain at the end of the last tick, with how
    /// many ticks in a row they have been.
    overloaded: BTreeMap<LinkId, u32>,
    tethers: Tethers,
    /// Pin ids in the order of the tethers' anchor indices.
    tether_pins: Vec<PinId>,
    /// Pins or connectivity changed since the tethers were computed.
    tethers_stale: bool,
    /// The tethers as the substep's pass reads them, rebuilt when the
    /// tethers, the pins or the strain limit change.
    tether_plan: TetherPlan,
    tether_plan_stale: bool,
    /// Counts rebuilds of the plan, so a backend knows when to upload it.
    tether_plan_generation: u64,
    /// Self- and fabric-on-fabric contact, when on.
    contact: Option<crate::Contact>,
    /// The other fabrics' surfaces, as their ticks began.
    neighbours: Vec<std::sync::Arc<crate::Surface>>,
    /// A garment's stitches as the seam pass reads them.
    seams: SeamPlan,
    /// When the seams began to close, s.
    sewing_from_s: f64,
}

/// The spring groups of a model, in the order the passes visit them.
pub(crate) fn groups(model: Model, k: &Coefficients) -> Vec<Group> {
    use GroupKind::*;
    // The name only documents the table.
    let g = |_name: &str, from, to, ds, dt, kind, coeff| Group {
        from,
        to,
        ds,
        dt,
        kind,
        coeff,
        solved: k.faithful,
    };
    match model {
        Model::Pair => vec![
            g(
                "weft stretch",
                0,
                0,
                1,
                0,
                Stretch(LinkDir::Weft),
                k.weft_stretch,
            ),
            g("weft bend", 0, 0, 2, 0, Bend(LinkDir::Weft), k.weft_bend),
            g("weft shear", 0, 0, 1, 1, Shear, k.weft_shear),
            g("weft shear", 0, 0, -1, 1, Shear, k.weft_shear),
            g(
                "warp stretch",
                1,
                1,
                0,
                1,
                Stretch(LinkDir::Warp),
                k.warp_stretch,
            ),
            g("warp bend", 1, 1, 0, 2, Bend(LinkDir::Warp), k.warp_bend),
            g("warp shear", 1, 1, 1, 1, Shear, k.warp_shear),
            g("warp shear", 1, 1, -1, 1, Shear, k.warp_shear),
            g("interlace", 0, 1, 0, 0, Interlace, k.interlace),
        ],
        Model::Single => vec![
            g(
                "weft stretch",
                0,
                0,
                1,
                0,
                Stretch(LinkDir::Weft),
                k.weft_stretch,
            ),
            g("weft bend", 0, 0, 2, 0, Bend(LinkDir::Weft), k.weft_bend),
            g("shear", 0, 0, 1, 1, Shear, k.single_shear()),
            g("shear", 0, 0, -1, 1, Shear, k.single_shear()),
            g(
                "warp stretch",
                0,
                0,
                0,
                1,
                Stretch(LinkDir::Warp),
                k.warp_stretch,
            ),
            g("warp bend", 0, 0, 0, 2, Bend(LinkDir::Warp), k.warp_bend),
        ],
    }
}

/// The faithful projection's constants, where the parameters ask for it.
fn faithful(coeff: &Coefficients, params: &SimParams) -> Option<Faithful> {
    coeff.faithful.then_some(Faithful {
        hinge_k: coeff.hinge_k,
        cell_k: coeff.cell_k,
        iterations: params.iterations,
    })
}

impl CpuSolver {
    pub fn new(spec: FabricSpec, model: Model, params: SimParams) -> SpecResult<CpuSolver> {
        let present = spec.validate_present()?;
        params.validate()?;
        let coeff = Coefficients::new(&spec, &params);
        let dims = Dims {
            m: spec.warp_count,
            n: spec.weft_count,
            species: model.species(),
        };
        // A weave point's mass over its particles: the pair's two share it,
        // the single model's one carries it all.
        let particle_mass = spec.point_mass_kg() / dims.species as f32;
        let mut lattice = Lattice::new(dims, groups(model, &coeff), particle_mass);
        lattice.slide = spec.material.interlace.slide_ratio;
        lattice.rest_spacing = [spec.warp_spacing_m, spec.weft_spacing_m];
        lattice.faithful = faithful(&coeff, &params);
        lattice.absent = present
            .map(|present| present.iter().map(|p| !p).collect())
            .unwrap_or_default();
        let mut solver = CpuSolver {
            model,
            conn: layout::connected(&spec),
            spec,
            params,
            lattice,
            pins: BTreeMap::new(),
            next_pin_id: 1,
            tick: 0,
            time_s: 0.0,
            last_good: Vec::new(),
            checkpoint: Vec::new(),
            failures: 0,
            overloaded: BTreeMap::new(),
            tethers: Tethers::default(),
            tether_pins: Vec::new(),
            tethers_stale: true,
            tether_plan: TetherPlan::default(),
            tether_plan_stale: true,
            tether_plan_generation: 0,
            contact: None,
            neighbours: Vec::new(),
            seams: SeamPlan::default(),
            sewing_from_s: 0.0,
        };
        solver.clip_links();
        solver.lay_out();
        solver.rebuild_links();
        solver.rebuild_inv_mass();
        Ok(solver)
    }

    fn dims(&self) -> Dims {
        self.lattice.dims
    }

    fn rebuild_inv_mass(&mut self) {
        self.tethers_stale = true;
        let dims = self.dims();
        self.lattice.inv_mass.fill(1.0 / self.lattice.particle_mass);
        for (i, _) in self.lattice.absent.iter().enumerate().filter(|(_, a)| **a) {
            let (s, t) = (i % dims.m, i / dims.m);
            for sp in 0..dims.species {
                self.lattice.inv_mass[dims.scalar(s, t, sp)] = 0.0;
            }
        }
        for pin in self.pins.values() {
            for &(sp, _) in &pin.offsets {
                self.lattice.inv_mass[dims.scalar(pin.pin.s, pin.pin.t, sp)] = 0.0;
            }
        }
        self.lattice.statics_changed();
    }

    fn point_in_range(&self, s: usize, t: usize) -> CommandResult<()> {
        let dims = self.dims();
        if s >= dims.m || t >= dims.n {
            return Err(CommandError::PointOutOfRange {
                s: s as i64,
                t: t as i64,
                m: dims.m,
                n: dims.n,
            });
        }
        Ok(())
    }

    fn check_target(target: Vec3) -> CommandResult<()> {
        if !target.is_finite() {
            return Err(CommandError::NotFinite {
                field: "pin.target",
            });
        }
        if target.abs().max_element() > MAX_COORDINATE_M {
            return Err(CommandError::OutOfRange {
                field: "pin.target",
                message: format!("farther than {MAX_COORDINATE_M} m from the origin"),
            });
        }
        Ok(())
    }

    fn pinned_species(&self, which: PinWhich) -> Vec<usize> {
        match (self.model, which) {
            (Model::Single, _) => vec![0],
            (Model::Pair, PinWhich::Pair) => vec![0, 1],
            (Model::Pair, PinWhich::Weft) => vec![0],
            (Model::Pair, PinWhich::Warp) => vec![1],
        }
    }

    /// Position of particle `sp` of `(s,t)`, world frame.
    fn particle(&self, s: usize, t: usize, sp: usize) -> Vec3 {
        self.lattice.position(&self.lattice.pos, s, t, sp)
    }

    fn apply_tethers(&mut self, fraction: f32) {
        let mut anchors: Vec<[Vec3; 2]> = self
            .tether_pins
            .iter()
            .map(|id| {
                let p = &self.pins[id];
                let target = Vec3::from(p.start).lerp(Vec3::from(p.target), fraction);
                // Each species is tethered to its own pinned particle, so the
                // crimp offset needs no slack.
                let mut at = [target; 2];
                for &(sp, offset) in &p.offsets {
                    at[sp] = target + Vec3::from(offset);
                }
                at
            })
            .collect();
        anchors.push([Vec3::ZERO; 2]); // the sentinel: its bound is infinite
        self.lattice.tether(&anchors, &self.tether_plan);
    }

    fn apply_pins(&mut self, fraction: f32) {
        let dims = self.dims();
        for pin in self.pins.values() {
            let start = Vec3::from(pin.start);
            let target = start.lerp(Vec3::from(pin.target), fraction);
            for &(sp, offset) in &pin.offsets {
                Lattice::set_position(
                    &mut self.lattice.next,
                    dims,
                    pin.pin.s,
                    pin.pin.t,
                    sp,
                    target + Vec3::from(offset),
                );
            }
        }
    }

    fn stretch_positions(&self, link: LinkId) -> (Vec3, Vec3) {
        let sp = match (self.model, link.dir) {
            (Model::Pair, LinkDir::Warp) => 1,
            _ => 0,
        };
        let ((s0, t0), (s1, t1)) = self.conn.ends(link);
        (self.particle(s0, t0, sp), self.particle(s1, t1, sp))
    }

    /// The area-weighted mean normal of the fabric's intact cells.
    fn mean_normal(&self) -> Vec3 {
        let dims = self.dims();
        let p = self.particles();
        let mut sum = Vec3::ZERO;
        for t in 0..dims.n - 1 {
            for s in 0..dims.m - 1 {
                if self.conn.cell_intact(s, t) {
                    sum += (p.point(s + 1, t + 1) - p.point(s, t))
                        .cross(p.point(s, t + 1) - p.point(s + 1, t));
                }
            }
        }
        sum.try_normalize()
            .unwrap_or(self.spec.placement.rotation * Vec3::Z)
    }

    fn ctx(&self, scene_wind: Wind) -> StepCtx {
        StepCtx {
            tau: self.params.substep_s(),
            damping: self.params.damping,
            // A garment is weightless while it is sewn (from the tick its
            // seams close on, it falls onto the body whole).
            gravity: if self.closing(self.time_s) > 0.0 {
                Vec3::ZERO
            } else {
                self.params.gravity
            },
            strain_limit: self.params.strain_limit,
            time_s: self.time_s as f32,
            wind: scene_wind,
            air_density: self.params.air_density_kg_m3,
            drag: self.params.drag_coefficient,
            lift: self.params.lift_coefficient,
            slide: self.spec.material.interlace.slide_ratio,
        }
    }
}

impl Solver for CpuSolver {
    fn model(&self) -> Model {
        self.model
    }

    fn backend(&self) -> &'static str {
        "cpu"
    }

    fn spec(&self) -> &FabricSpec {
        &self.spec
    }

    fn params(&self) -> &SimParams {
        &self.params
    }

    fn set_params(&mut self, params: SimParams) -> CommandResult<()> {
        params.validate()?;
        self.params = params;
        self.tether_plan_stale = true;
        let coeff = Coefficients::new(&self.spec, &params);
        for (g, fresh) in self
            .lattice
            .groups
            .iter_mut()
            .zip(groups(self.model, &coeff))
        {
            g.coeff = fresh.coeff;
            g.solved = fresh.solved;
        }
        self.lattice.faithful = faithful(&coeff, &params);
        Ok(())
    }

    fn tick(&mut self, scene: &Scene) -> StepReport {
        let mut inputs = self.tick_inputs(scene);
        if inputs.poses.iter().any(Option::is_some) {
            inputs.find_posed(&self.lattice.points_of(&self.lattice.pos));
        }
        let substeps = inputs.substeps;
        let contact = self.plan_contact();
        self.last_good.clone_from(&self.lattice.pos);
        let mut report = StepReport {
            substeps,
            ..StepReport::default()
        };
        let mut finite = true;
        let mut broken = Vec::new();
        for k in 0..substeps {
            let mut ctx = self.ctx(inputs.wind);
            ctx.time_s = (self.time_s + (k as f64) * inputs.tau as f64) as f32;
            self.lattice.step_forces(&ctx);

            let fraction = (k + 1) as f32 / substeps as f32;
            self.apply_pins(fraction);
            self.project(ctx.time_s as f64, ctx.tau, ctx.gravity);
            if self.params.strain_limit.is_finite() {
                self.lattice.limit_strain(
                    ctx.strain_limit,
                    self.params.strain_relaxation,
                    self.params.strain_iterations,
                );
                // Tethers last: the local projections may push a point past
                // its tether, and a tether is the one bound that holds under a
                // sudden load (a gust on a hanging curtain).
                self.apply_tethers(fraction);
            }
            let placed = inputs.placed(fraction);
            self.lattice
                .collide(&placed, inputs.clearance, inputs.friction);
            if let Some(plan) = &contact {
                self.lattice.resolve_contact(plan, substeps);
            }
            // Strain is checked for tearing once a tick, on the state the tick
            // ends in: a link breaks when the strain limiter could not hold it
            // within its tear strain by the end of the tick.
            if k + 1 == substeps {
                let rows = self.lattice.measure(inputs.tau, inputs.tear, true);
                for row in rows {
                    broken.extend(row.broken.into_iter().map(|(dir, s, t)| LinkId {
                        dir,
                        s: s as u32,
                        t: t as u32,
                    }));
                    report.kinetic_energy_j += row.kinetic;
                    report.max_strain[0] = report.max_strain[0].max(row.max_strain[0]);
                    report.max_strain[1] = report.max_strain[1].max(row.max_strain[1]);
                    finite &= row.finite;
                }
            }
            self.lattice.advance();
        }
        broken.extend(self.seams_past_tear());
        self.register_overloads(broken, &mut report);
        match self.finish_tick(&mut report, finite, !self.checkpoint.is_empty()) {
            TickEnd::Fine { checkpoint } => {
                if checkpoint {
                    self.checkpoint.clone_from(&self.last_good);
                }
            }
            TickEnd::Restore(to) => {
                match to {
                    Rollback::TickStart => self.lattice.pos.clone_from(&self.last_good),
                    Rollback::Checkpoint => self.lattice.pos.clone_from(&self.checkpoint),
                    Rollback::Layout => self.lay_out(),
                }
                self.lattice.prev.clone_from(&self.lattice.pos);
            }
        }
        report
    }

    fn set_contact(&mut self, contact: Option<crate::Contact>) -> CommandResult<()> {
        if let Some(c) = &contact {
            c.validate()?;
        }
        self.contact = contact;
        Ok(())
    }

    fn contact(&self) -> Option<crate::Contact> {
        self.contact
    }

    fn contact_surface(&self, fabric: u32) -> Option<crate::Surface> {
        self.surface(fabric)
    }

    fn set_neighbours(&mut self, others: Vec<std::sync::Arc<crate::Surface>>) {
        self.neighbours = others;
    }

    fn tick_count(&self) -> u64 {
        self.tick
    }

    fn pin(&mut self, pin: Pin) -> CommandResult<PinId> {
        self.point_in_range(pin.s, pin.t)?;
        self.present(pin.s, pin.t)?;
        if let Some(target) = pin.target {
            Self::check_target(target)?;
        }
        let species = self.pinned_species(pin.which);
        let here = species
            .iter()
            .map(|&sp| self.particle(pin.s, pin.t, sp))
            .sum::<Vec3>()
            / species.len() as f32;
        let offsets = species
            .iter()
            .map(|&sp| (sp, (self.particle(pin.s, pin.t, sp) - here).to_array()))
            .collect();
        let id = self.next_pin_id;
        self.next_pin_id += 1;
        let target = pin.target.unwrap_or(here);
        self.pins.insert(
            id,
            PinState {
                pin,
                target: target.to_array(),
                start: here.to_array(),
                offsets,
            },
        );
        self.rebuild_inv_mass();
        Ok(id)
    }

    fn pin_edge(&mut self, edge: Edge) -> CommandResult<Vec<PinId>> {
        let dims = self.dims();
        let points: Vec<(usize, usize)> = match edge {
            Edge::First => (0..dims.m).map(|s| (s, 0)).collect(),
            Edge::Last => (0..dims.m).map(|s| (s, dims.n - 1)).collect(),
            Edge::Start => (0..dims.n).map(|t| (0, t)).collect(),
            Edge::End => (0..dims.n).map(|t| (dims.m - 1, t)).collect(),
        };
        // A panel's edge row may run outside its outline: its points there
        // do not exist, and are not pinned.
        let present: Vec<_> = (points.into_iter())
            .filter(|&(s, t)| !self.absent(s, t))
            .collect();
        present
            .into_iter()
            .map(|(s, t)| self.pin(Pin::at(s, t)))
            .collect()
    }

    fn move_pin(&mut self, id: PinId, target: Vec3) -> CommandResult<()> {
        Self::check_target(target)?;
        let pin = self.pins.get_mut(&id).ok_or(CommandError::UnknownPin(id))?;
        pin.target = target.to_array();
        Ok(())
    }

    fn unpin(&mut self, id: PinId) -> CommandResult<()> {
        self.pins.remove(&id).ok_or(CommandError::UnknownPin(id))?;
        self.rebuild_inv_mass();
        Ok(())
    }

    fn pins(&self) -> Vec<(PinId, Pin)> {
        self.pins
            .iter()
            .map(|(&id, p)| {
                (
                    id,
                    Pin {
                        target: Some(Vec3::from(p.target)),
                        ..p.pin
                    },
                )
            })
            .collect()
    }

    fn cut(&mut self, cut: &Cut) -> CommandResult<Vec<LinkId>> {
        cut.validate()?;
        let over = |e: crate::cut::OverBudget| CommandError::CutTooCostly {
            max_work: e.max_work,
        };
        let mut blade = Blade::new(
            &cut.points,
            cut.direction.unwrap_or_else(|| self.mean_normal()),
            cut.max_work.unwrap_or(crate::cut::MAX_CUT_WORK),
        )
        .map_err(over)?;
        let dims = self.dims();
        let mut severed = Vec::new();
        for dir in [LinkDir::Weft, LinkDir::Warp] {
            for t in 0..dims.n {
                for s in 0..dims.m {
                    let link = LinkId {
                        dir,
                        s: s as u32,
                        t: t as u32,
                    };
                    if self.conn.get(link) {
                        let (p, q) = self.stretch_positions(link);
                        if blade.severs(p, q).map_err(over)? {
                            severed.push(link);
                        }
                    }
                }
            }
        }
        let stitches = self.stitches_cut_with(&severed);
        severed.extend(stitches);
        for &link in &severed {
            self.conn.set(link, false);
            self.refresh_gains_around(link);
        }
        Ok(severed)
    }

    fn tear_links(&mut self, links: &[LinkId]) -> CommandResult<Vec<LinkId>> {
        self.set_links(links, false)
    }

    fn mend_links(&mut self, links: &[LinkId]) -> CommandResult<Vec<LinkId>> {
        self.mendable(links)?;
        self.set_links(links, true)
    }

    fn connectivity(&self) -> &Connectivity {
        &self.conn
    }

    fn fit_map(&self, scene: &Scene) -> Option<crate::FitMap> {
        Some(self.fit(scene))
    }

    fn absent_points(&self) -> &[bool] {
        &self.lattice.absent
    }

    fn set_draft(&mut self, draft: Draft) -> CommandResult<()> {
        // A draft is valid by construction, and nothing else of the spec
        // changes (the spec's checks read no draft).
        self.spec.draft = draft;
        self.rebuild_links();
        Ok(())
    }

    fn reset(&mut self) {
        self.conn = layout::connected(&self.spec);
        self.clip_links();
        self.overloaded.clear();
        self.pins.clear();
        self.lay_out();
        self.rebuild_links();
        self.rebuild_inv_mass();
    }

    fn particles(&self) -> Particles {
        let dims = self.dims();
        let collect = |sp| {
            let mut v = Vec::with_capacity(dims.m * dims.n);
            for t in 0..dims.n {
                for s in 0..dims.m {
                    v.push(self.particle(s, t, sp));
                }
            }
            v
        };
        Particles {
            m: dims.m,
            n: dims.n,
            weft: collect(0),
            warp: if dims.species == 2 {
                collect(1)
            } else {
                Vec::new()
            },
        }
    }

    fn energy(&self) -> Energy {
        let tau = self.params.substep_s() as f64;
        let mass = self.lattice.particle_mass as f64;
        let g = self.params.gravity;
        let kinetic: f64 = self
            .lattice
            .pos
            .iter()
            .zip(&self.lattice.prev)
            .map(|(a, b)| ((a - b) as f64).powi(2))
            .sum::<f64>()
            * 0.5
            * mass
            / (tau * tau);
        let p = self.particles();
        let gravitational = -p
            .weft
            .iter()
            .chain(&p.warp)
            .map(|x| x.dot(g) as f64)
            .sum::<f64>()
            * mass;
        Energy {
            kinetic,
            elastic: self.lattice.elastic_energy(),
            gravitational,
        }
    }

    fn save(&self) -> FabricState {
        self.save_state()
    }

    fn load(&mut self, state: &FabricState) -> CommandResult<()> {
        self.load_state(state)
    }
}
