//! The `Solver` interface and what it reports. Backends: [`CpuSolver`] here
//! (the reference); the GPU one implements the same trait.

pub(crate) mod coefficients;
pub(crate) mod cpu;
pub mod gpu;
pub(crate) mod lattice;

use glam::Vec3;
use serde::{Deserialize, Serialize};

pub use cpu::CpuSolver;
#[cfg(feature = "gpu")]
pub use gpu::{AdapterPolicy, GpuContext, GpuError, GpuSolver};

use crate::connectivity::{Connectivity, LinkId};
use crate::cut::Cut;
use crate::draft::Draft;
use crate::error::CommandResult;
use crate::params::SimParams;
use crate::scene::Scene;
use crate::spec::FabricSpec;
use crate::state::FabricState;

/// Which particle model a solver runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Model {
    /// The particle pair system: a weft and a warp particle per weave point.
    Pair,
    /// The baseline: one particle per weave point (Provot).
    Single,
}

impl Model {
    pub fn name(self) -> &'static str {
        match self {
            Model::Pair => "pair",
            Model::Single => "single",
        }
    }

    /// Particles per weave point.
    pub fn species(self) -> usize {
        match self {
            Model::Pair => 2,
            Model::Single => 1,
        }
    }
}

/// Which particles of a weave point a pin holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PinWhich {
    /// Both particles of the pair (the only choice for the single model).
    Pair,
    Weft,
    Warp,
}

/// A pin: weave point `(s,t)` held at `target`. The target is where the
/// pair's midpoint (or the single particle) should be; each pinned particle
/// keeps the offset it had from it when pinned, so the crimp is kept.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pin {
    pub s: usize,
    pub t: usize,
    pub which: PinWhich,
    /// World position, m; `None` pins the point where it is now.
    pub target: Option<Vec3>,
}

impl Pin {
    pub fn at(s: usize, t: usize) -> Pin {
        Pin {
            s,
            t,
            which: PinWhich::Pair,
            target: None,
        }
    }
}

/// An edge of the fabric, for pinning a whole side at once.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Edge {
    /// `t = 0`.
    First,
    /// `t = n − 1`.
    Last,
    /// `s = 0`.
    Start,
    /// `s = m − 1`.
    End,
}

pub type PinId = u32;

/// What a tick did. A tick never fails; trouble is reported here.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepReport {
    /// Ticks completed since creation, including this one.
    pub tick: u64,
    /// Simulated time at the end of this tick, s.
    pub time_s: f64,
    pub substeps: u32,
    /// Kinetic energy at the end of the tick, J.
    pub kinetic_energy_j: f64,
    /// Largest strain of an intact weft / warp stretch link.
    pub max_strain: [f32; 2],
    /// Links torn by strain during this tick, in the order they broke.
    pub torn: Vec<LinkId>,
    /// The state went non-finite and was restored (velocities zeroed, links
    /// torn in the failed tick mended): to the start of the tick; on a second
    /// failure in a row to the last checkpoint (taken every second); on a
    /// third to the rest layout, keeping pins and tears.
    pub restored: bool,
}

/// Energy of a fabric's current state, J: kinetic from the last substep's
/// displacement, elastic in the form the Verlet step conserves (see
/// `Lattice::elastic_energy`), so that with damping the total never grows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Energy {
    pub kinetic: f64,
    pub elastic: f64,
    /// `−Σ m·g·p`, relative to the origin.
    pub gravitational: f64,
}

impl Energy {
    pub fn total(&self) -> f64 {
        self.kinetic + self.elastic + self.gravitational
    }
}

/// Particle positions in world space. Pair model: `weft[t·m + s]` and
/// `warp[t·m + s]`; single model: `weft` holds the particles, `warp` is empty.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Particles {
    pub m: usize,
    pub n: usize,
    pub weft: Vec<Vec3>,
    pub warp: Vec<Vec3>,
}

impl Particles {
    /// The pair midpoint (or single particle) of weave point `(s,t)`.
    pub fn point(&self, s: usize, t: usize) -> Vec3 {
        let i = t * self.m + s;
        if self.warp.is_empty() {
            self.weft[i]
        } else {
            0.5 * (self.weft[i] + self.warp[i])
        }
    }

    pub fn is_finite(&self) -> bool {
        self.weft.iter().chain(&self.warp).all(|p| p.is_finite())
    }
}

/// One fabric's simulation, on whatever backend. Commands are validated and
/// either applied whole or refused with nothing changed.
pub trait Solver: Send {
    fn model(&self) -> Model;
    /// "cpu" or "gpu".
    fn backend(&self) -> &'static str;
    fn spec(&self) -> &FabricSpec;
    fn params(&self) -> &SimParams;
    /// Change rate, substeps or any other parameter; the capped spring
    /// constants are recomputed.
    fn set_params(&mut self, params: SimParams) -> CommandResult<()>;

    /// Advance one tick: `K` substeps in the scene's wind and colliders.
    fn tick(&mut self, scene: &Scene) -> StepReport;

    /// Self- and fabric-on-fabric contact (`crate::contact`), or none.
    fn set_contact(&mut self, contact: Option<crate::Contact>) -> CommandResult<()> {
        match contact {
            None => Ok(()),
            Some(_) => Err(crate::CommandError::Unsupported(format!(
                "contact between fabrics runs on the CPU backend only; this fabric is on the {}",
                self.backend()
            ))),
        }
    }
    fn contact(&self) -> Option<crate::Contact> {
        None
    }
    /// This fabric as other fabrics touch it now (`fabric`: its id in the
    /// session), where it has contact.
    fn contact_surface(&self, _fabric: u32) -> Option<crate::Surface> {
        None
    }
    /// The other fabrics' surfaces for the next ticks (from their
    /// [`Solver::contact_surface`] as the tick begins).
    fn set_neighbours(&mut self, _others: Vec<std::sync::Arc<crate::Surface>>) {}
    fn tick_count(&self) -> u64;

    fn pin(&mut self, pin: Pin) -> CommandResult<PinId>;
    /// Pin every point of an edge where it is now.
    fn pin_edge(&mut self, edge: Edge) -> CommandResult<Vec<PinId>>;
    /// Move a pin's target; the pinned particles follow it over the next tick.
    fn move_pin(&mut self, id: PinId, target: Vec3) -> CommandResult<()>;
    fn unpin(&mut self, id: PinId) -> CommandResult<()>;
    fn pins(&self) -> Vec<(PinId, Pin)>;

    /// Sever the stretch links the cut crosses; returns them (only those
    /// that were intact), weft first.
    fn cut(&mut self, cut: &Cut) -> CommandResult<Vec<LinkId>>;
    /// Sever links by id; returns those that were intact.
    fn tear_links(&mut self, links: &[LinkId]) -> CommandResult<Vec<LinkId>>;
    /// Restore links by id (an explicit mend); returns those that were torn.
    fn mend_links(&mut self, links: &[LinkId]) -> CommandResult<Vec<LinkId>>;
    fn connectivity(&self) -> &Connectivity;
    /// Per weave point (row-major), outside the fabric's outline
    /// (`crate::clip`): its links are severed but it was never torn.
    /// Empty where the fabric has no outline.
    fn absent_points(&self) -> &[bool];

    /// A garment's fit map now ([`crate::FitMap`]), gaps to `scene`'s
    /// colliders; `None` where the backend does not measure one.
    fn fit_map(&self, scene: &crate::Scene) -> Option<crate::FitMap> {
        let _ = scene;
        None
    }

    /// Replace the weave (same repeat or any other): interlace classes and
    /// crimp offsets update in place, the particles stay where they are.
    fn set_draft(&mut self, draft: Draft) -> CommandResult<()>;
    /// Back to the initial layout: flat, untorn, unpinned, at rest.
    fn reset(&mut self);

    fn particles(&self) -> Particles;
    fn energy(&self) -> Energy;

    /// Everything needed to continue bit-exactly.
    fn save(&self) -> FabricState;
    fn load(&mut self, state: &FabricState) -> CommandResult<()>;
}
