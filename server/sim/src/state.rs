//! A fabric's complete state, serializable with serde and restorable
//! bit-exactly (saved sessions, snapshots, tests of determinism).

use serde::{Deserialize, Serialize};

use crate::connectivity::{Connectivity, LinkId};
use crate::params::SimParams;
use crate::solver::{Model, Pin, PinId};
use crate::spec::FabricSpec;

/// Format version of [`FabricState`]; bump on any change of meaning.
pub const STATE_VERSION: u32 = 1;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FabricState {
    pub version: u32,
    pub model: Model,
    pub spec: FabricSpec,
    pub params: SimParams,
    pub tick: u64,
    pub time_s: f64,
    /// Current and previous positions in the solver's row-blocked layout:
    /// per row `t`, per species, x, y and z runs of `m` floats.
    pub positions: Vec<f32>,
    pub previous: Vec<f32>,
    pub connectivity: Connectivity,
    pub pins: Vec<(PinId, PinState)>,
    pub next_pin_id: PinId,
    /// Links past their tear strain, with the ticks in a row they have been
    /// (they tear at `TEAR_TICKS`).
    pub overloaded: Vec<(LinkId, u32)>,
    /// When a garment's seams began to close (its layout, or its last
    /// reset), s of `time_s`.
    #[serde(default)]
    pub sewing_from_s: f64,
}

/// A pin as the solver holds it: where its target is now and where it was at
/// the start of the tick (the particles move between the two over the tick).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PinState {
    pub pin: Pin,
    pub target: [f32; 3],
    pub start: [f32; 3],
    /// Offsets of the pinned particles from the target: (species, offset).
    pub offsets: Vec<(usize, [f32; 3])>,
}
