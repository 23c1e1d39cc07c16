//! The fabric's host-side bookkeeping that both backends run: pins and
//! their tethers, the connectivity and the gains around tears, overloaded
//! links, checkpoints, and the tick's shared start ([`CpuSolver::tick_inputs`])
//! and end ([`CpuSolver::register_overloads`], [`CpuSolver::finish_tick`]).
//!
//! A `CpuSolver` runs all of it around its own substeps. A `GpuSolver`
//! keeps a `CpuSolver` as its host mirror that never steps: it runs the
//! same start and end around the GPU's substeps, and reads what it uploads
//! through the accessors in `mirror.rs`, its whole seam with the CPU
//! solver.

use super::*;
use crate::body::{PoseMotion, PosedTick};
use crate::connectivity::LinkId;
use crate::scene::{Collider, Scene, Shape, Wind};
use crate::solver::StepReport;

/// Ticks in a row a link must stay past its tear strain to break: 3 ticks
/// (50 ms at 60 Hz) outlast the strain limiter's lag under a sudden gust,
/// and are still instant to a user dragging a pin.
pub const TEAR_TICKS: u32 = 3;

/// Ticks between rollback checkpoints (one second at 60 Hz).
pub(super) const CHECKPOINT_TICKS: u64 = 60;

impl CpuSolver {
    /// Rest lengths from the ideal layout of the current draft, and gains.
    pub(super) fn rebuild_links(&mut self) {
        let dims = self.dims();
        for g in 0..self.lattice.groups.len() {
            let group = self.lattice.groups[g];
            let (s0, s1) = group.s_range(dims.m);
            for t in 0..dims.n.saturating_sub(group.dt) {
                for s in s0..s1 {
                    let rest = if group.kind == GroupKind::Interlace {
                        let warp_up = self.spec.draft.get(s as i64, t as i64);
                        if warp_up {
                            self.spec.yarn_diameter_m
                        } else {
                            -self.spec.yarn_diameter_m
                        }
                    } else {
                        let a =
                            super::layout::local_point(&self.spec, self.model, s, t, group.from);
                        let b = super::layout::local_point(
                            &self.spec,
                            self.model,
                            (s as isize + group.ds) as usize,
                            t + group.dt,
                            group.to,
                        );
                        (b - a).length()
                    };
                    self.lattice.set_rest(g, s, t, rest);
                }
            }
        }
        self.refresh_gains(0, dims.m, 0, dims.n);
    }

    /// Recompute gains for link origins in `s0..s1` × `t0..t1` (clamped).
    pub(super) fn refresh_gains(&mut self, s0: usize, s1: usize, t0: usize, t1: usize) {
        let dims = self.dims();
        let multipliers = self.spec.material.interlace.multipliers;
        for g in 0..self.lattice.groups.len() {
            let group = self.lattice.groups[g];
            let (gs0, gs1) = group.s_range(dims.m);
            for t in t0..t1.min(dims.n.saturating_sub(group.dt)) {
                for s in s0.max(gs0)..s1.min(gs1) {
                    let gain = if group.kind == GroupKind::Interlace {
                        multipliers.of(class_of_code(code(&self.spec.draft, s as i64, t as i64)))
                    } else {
                        f32::from(u8::from(group.connected(&self.conn, s, t)))
                    };
                    self.lattice.set_gain(g, s, t, gain);
                }
            }
        }
    }

    pub(super) fn refresh_gains_around(&mut self, link: LinkId) {
        self.tethers_stale = true;
        if link.dir == crate::connectivity::LinkDir::Seam {
            return;
        }
        let (s, t) = (link.s as usize, link.t as usize);
        self.refresh_gains(s.saturating_sub(2), s + 3, t.saturating_sub(2), t + 3);
    }

    /// Set every link (all checked first); returns those that changed.
    pub(super) fn set_links(
        &mut self,
        links: &[LinkId],
        connected: bool,
    ) -> CommandResult<Vec<LinkId>> {
        links.iter().try_for_each(|&l| self.conn.check(l))?;
        let mut changed = Vec::new();
        for &link in links {
            if self.conn.set(link, connected) {
                self.refresh_gains_around(link);
                changed.push(link);
            }
        }
        Ok(changed)
    }

    pub(super) fn refresh_tethers(&mut self) {
        if !self.tethers_stale {
            return;
        }
        self.tether_pins = self.pins.keys().copied().collect();
        let points: Vec<(usize, usize)> = self.pins.values().map(|p| (p.pin.s, p.pin.t)).collect();
        self.tethers = Tethers::compute(
            &self.conn,
            (self.spec.warp_spacing_m, self.spec.weft_spacing_m),
            &points,
        );
        self.tethers_stale = false;
        self.tether_plan_stale = true;
    }

    /// The per-tick half of the tether pass (see `Lattice::tether_plan`).
    pub(super) fn plan_tethers(&mut self) {
        if !self.tether_plan_stale {
            return;
        }
        self.tether_plan_stale = false;
        self.tether_plan_generation += 1;
        // Slack only for species a pin does not hold (their offset is up to h).
        let slack = if self
            .pins
            .values()
            .all(|p| p.offsets.len() == self.dims().species)
        {
            0.0
        } else {
            self.spec.yarn_diameter_m
        };
        self.tether_plan = self.lattice.tether_plan(
            &self.tethers,
            self.tether_pins.len(),
            1.0 + self.params.strain_limit,
            slack,
        );
    }

    /// The parts of a tick both backends share, before the substeps: the
    /// scene's usable parts and the tick's constants; tethers and their plan
    /// brought up to date.
    pub(in crate::solver) fn tick_inputs(&mut self, scene: &Scene) -> TickInputs {
        // The server validates commands; a scene that is still bad here is
        // not worth failing a tick over: its bad parts are left out.
        let wind = if scene.wind.validate().is_ok() {
            scene.wind
        } else {
            Wind::default()
        };
        let mut poses = Vec::new();
        let (colliders, motions): (Vec<_>, Vec<_>) = scene
            .colliders
            .iter()
            .enumerate()
            .filter(|(_, c)| c.validate().is_ok())
            // The GPU's collider block holds this many; the CPU takes the
            // same ones, so both backends see one scene.
            .take(crate::scene::MAX_COLLIDERS)
            .map(|(i, c)| {
                let motion = scene.motions.get(i).copied().flatten();
                poses.push(usable_pose(c, scene.poses.get(i).cloned().flatten()));
                (c.clone(), motion.filter(|m| m.validate().is_ok()))
            })
            .unzip();
        let tear = [
            self.spec.material.weft.tear_strain,
            self.spec.material.warp.tear_strain,
        ];
        let tearing = tear.iter().any(|s| s.is_finite());
        // Tethers follow pins and tears once a tick: recomputing geodesics
        // is the one super-linear step, and a piece torn mid-tick is let go
        // at the next tick.
        self.refresh_tethers();
        self.plan_tethers();
        TickInputs {
            wind,
            colliders,
            motions,
            poses,
            posed: Vec::new(),
            substeps: self.params.substeps,
            tau: self.params.substep_s(),
            tear: if tearing { tear } else { [f32::INFINITY; 2] },
            // A pair's midpoint sits a yarn diameter off the surface (its lower
            // particle half a diameter); a single particle, half a diameter.
            clearance: if self.model == Model::Pair {
                self.spec.yarn_diameter_m
            } else {
                0.5 * self.spec.yarn_diameter_m
            },
            friction: self.spec.material.friction,
        }
    }

    /// Links found past their tear strain at the end of a tick, in row
    /// order (row, then weft before warp, then `s`): each tears once it has
    /// stayed past for [`TEAR_TICKS`] ticks in a row (a real pull holds,
    /// while the strain limiter's lag under a gust lasts a tick).
    pub(in crate::solver) fn register_overloads(
        &mut self,
        broken: Vec<LinkId>,
        report: &mut StepReport,
    ) {
        let mut overloaded = BTreeMap::new();
        for link in broken {
            let ticks = self.overloaded.get(&link).copied().unwrap_or(0) + 1;
            if ticks >= TEAR_TICKS {
                if self.conn.set(link, false) {
                    self.refresh_gains_around(link);
                    report.torn.push(link);
                }
            } else {
                overloaded.insert(link, ticks);
            }
        }
        self.overloaded = overloaded;
    }

    /// The bookkeeping after the substeps: pins arrive, the clocks advance,
    /// and a tick that went non-finite is undone (its tears mended); the
    /// caller moves the particles as the answer says.
    pub(in crate::solver) fn finish_tick(
        &mut self,
        report: &mut StepReport,
        finite: bool,
        has_checkpoint: bool,
    ) -> TickEnd {
        for pin in self.pins.values_mut() {
            pin.start = pin.target;
        }
        self.tick += 1;
        self.time_s += self.params.tick_s() as f64;
        report.tick = self.tick;
        report.time_s = self.time_s;
        let finite = finite
            && report.kinetic_energy_j.is_finite()
            && report.max_strain.iter().all(|s| s.is_finite());
        if finite {
            self.failures = 0;
            return TickEnd::Fine {
                checkpoint: self.tick.is_multiple_of(CHECKPOINT_TICKS),
            };
        }
        // Roll back, at rest, and undo this tick's tears. A state that was
        // finite but already wild fails again, so repeated failures step
        // back further: the start of this tick, then the last checkpoint,
        // then the rest layout (pins and tears kept).
        self.failures += 1;
        for link in std::mem::take(&mut report.torn) {
            self.conn.set(link, true);
            self.refresh_gains_around(link);
        }
        report.restored = true;
        report.kinetic_energy_j = 0.0;
        report.max_strain = [0.0; 2];
        TickEnd::Restore(match self.failures {
            1 => Rollback::TickStart,
            2 if has_checkpoint => Rollback::Checkpoint,
            _ => Rollback::Layout,
        })
    }
}

/// What a tick reads that holds for all its substeps.
pub(in crate::solver) struct TickInputs {
    pub wind: Wind,
    pub colliders: Vec<crate::scene::Collider>,
    /// How each of `colliders` moves during the tick.
    pub motions: Vec<Option<crate::scene::Motion>>,
    /// How each of `colliders`' bodies is posed during the tick.
    pub poses: Vec<Option<PoseMotion>>,
    /// Each posed body's tick as this fabric meets it (the CPU backend's;
    /// empty where none is posed).
    pub posed: Vec<Option<PosedTick>>,
    pub substeps: u32,
    pub tau: f32,
    /// Tear strains, infinite where that direction does not tear.
    pub tear: [f32; 2],
    pub clearance: f32,
    pub friction: f32,
}

impl TickInputs {
    /// The colliders where they stand at `fraction` of the tick (the end
    /// of a substep).
    pub fn placed(&self, fraction: f32) -> Vec<crate::scene::Placed<'_>> {
        let step = 1.0 / self.substeps.max(1) as f32;
        self.colliders
            .iter()
            .zip(&self.motions)
            .enumerate()
            .map(|(i, (c, &m))| {
                let posed = self.posed.get(i).and_then(Option::as_ref);
                crate::scene::Placed::posed(c, m, posed, fraction, step)
            })
            .collect()
    }

    /// Each posed body's nearest triangles for `points` (weave points at
    /// the tick's start, world frame), found once for the tick.
    pub fn find_posed(&mut self, points: &[Vec3]) {
        let posed = (self.colliders.iter().zip(&self.poses).zip(&self.motions))
            .map(|((c, pose), motion)| {
                let (
                    Some(pose),
                    Shape::Mesh {
                        body,
                        translation,
                        rotation,
                    },
                ) = (pose, &c.shape)
                else {
                    return None;
                };
                let back = rotation.inverse();
                let local: Vec<Vec3> = (points.iter())
                    .map(|p| back * (*p - *translation))
                    .collect();
                // A pose that jumps (a client posing slower than the tick)
                // sweeps its surface past points far from both its poses:
                // the search reaches as far as any vertex moved.
                let jump = (pose.from.iter().zip(pose.to.iter()))
                    .map(|(a, b)| a.distance_squared(*b))
                    .fold(0.0f32, f32::max)
                    .sqrt();
                // The search stands at the end placement; moved rigidly too,
                // the body meets each point, in its own frame, along a path
                // from where the tick's start placement puts it (the
                // farthest from its end for a tick's turn, under π).
                let moved = motion.map_or(0.0, |m| {
                    let start = crate::scene::Placed::new(c, Some(m), 0.0, 1.0);
                    (points.iter().zip(&local))
                        .map(|(p, l)| (back * (start.carried(*p) - *translation)).distance(*l))
                        .fold(0.0f32, f32::max)
                });
                let reach =
                    c.thickness_m + self.clearance + crate::body::pose::SEARCH_M + jump + moved;
                Some(PosedTick::new(body.clone(), pose.clone(), &local, reach))
            })
            .collect();
        self.posed = posed;
    }
}

/// `pose` where it fits `collider` (a body with that many vertices, all
/// finite); a pose that does not is left out (the body met as built).
fn usable_pose(collider: &Collider, pose: Option<PoseMotion>) -> Option<PoseMotion> {
    let Shape::Mesh { body, .. } = &collider.shape else {
        return None;
    };
    let pose = pose?;
    let fits = [&pose.from, &pose.to]
        .iter()
        .all(|p| crate::body::check_pose(body, p).is_ok());
    fits.then_some(pose)
}

/// How a tick ended.
pub(in crate::solver) enum TickEnd {
    /// Finite; with `checkpoint`, the tick's starting state becomes the checkpoint.
    Fine { checkpoint: bool },
    /// Non-finite: put the particles back here, at rest.
    Restore(Rollback),
}

pub(in crate::solver) enum Rollback {
    TickStart,
    Checkpoint,
    Layout,
}
