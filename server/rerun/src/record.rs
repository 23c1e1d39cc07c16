//! What the session hands the stream each tick: owned copies, so the stream's
//! thread never touches the solver.

use glam::Vec3;
use twill_sim::{Collider, Connectivity, Draft, Particles, Solver, Wind};

/// One tick of a session.
#[derive(Clone, Debug)]
pub struct TickRecord {
    pub tick: u64,
    /// Simulated time, s.
    pub time_s: f64,
    pub wind: Wind,
    pub colliders: Vec<ColliderRecord>,
    pub fabrics: Vec<FabricRecord>,
    /// Wall time the tick spent stepping its fabrics, ms.
    pub tick_ms: f32,
    /// Substeps per tick (for `stats/substep_ms`).
    pub substeps: u32,
}

/// A collider with its session id, and its body's vertices where it is
/// posed (`PoseBody`).
#[derive(Clone, Debug, PartialEq)]
pub struct ColliderRecord {
    pub id: u32,
    pub collider: Collider,
    pub pose: Option<std::sync::Arc<[Vec3]>>,
}

/// One fabric at the end of a tick.
#[derive(Clone, Debug)]
pub struct FabricRecord {
    pub id: u32,
    pub name: String,
    pub particles: Particles,
    pub connectivity: Connectivity,
    /// Weave points outside the fabric's outline (`Solver::absent_points`):
    /// their severed links are not tears.
    pub absent: Vec<bool>,
    /// A garment's seams: how many stitches each has, in the order the
    /// connectivity numbers them (none for a plain fabric).
    pub seams: Vec<usize>,
    pub draft: Draft,
    /// Rest distance between neighbouring warp yarns / weft yarns, m.
    pub spacing_m: (f32, f32),
    pub yarn_diameter_m: f32,
    /// Pinned weave points, where they are now.
    pub pins: Vec<Vec3>,
    /// Changes whenever the links or the draft change (the session's
    /// topology counter): the mesh's indices and colours are logged again.
    pub topology: u64,
    pub kinetic_energy_j: f32,
    /// Largest strain of an intact weft / warp stretch link.
    pub max_strain: [f32; 2],
}

impl FabricRecord {
    /// A copy of what `solver` holds now. `topology` is the caller's
    /// counter of link and draft changes; the statistics are the last tick's.
    pub fn of(
        id: u32,
        name: &str,
        solver: &dyn Solver,
        topology: u64,
        kinetic_energy_j: f32,
        max_strain: [f32; 2],
    ) -> FabricRecord {
        let particles = solver.particles();
        let spec = solver.spec();
        let pins = solver
            .pins()
            .into_iter()
            .map(|(_, p)| particles.point(p.s, p.t))
            .collect();
        FabricRecord {
            id,
            name: name.to_owned(),
            connectivity: solver.connectivity().clone(),
            absent: solver.absent_points().to_vec(),
            seams: (spec.garment.iter())
                .flat_map(|g| g.seams.iter().map(|s| s.stitches.len()))
                .collect(),
            draft: spec.draft.clone(),
            spacing_m: (spec.warp_spacing_m, spec.weft_spacing_m),
            yarn_diameter_m: spec.yarn_diameter_m,
            pins,
            topology,
            kinetic_energy_j,
            max_strain,
            particles,
        }
    }
}
