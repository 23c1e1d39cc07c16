//! # twill-rerun
//!
//! A twill session seen in the [Rerun](https://rerun.io) viewer: what is
//! logged and on which entity paths ([`Recorder`]), where it goes
//! ([`Target`]: a running viewer, a gRPC server viewers join, an `.rrd`
//! file), and the worker thread that keeps all of it off the simulation
//! thread ([`Stream`]).
//!
//! The session hands over one [`TickRecord`] per tick: owned copies of what the
//! solver holds, nothing borrowed, so the tick never waits on the viewer.
//! The stream's queue is bounded; when the viewer falls behind, frames are
//! dropped and counted, and the next frame that gets through brings the
//! viewer up to date (every frame carries full positions).
//!
//! ## Entity paths
//!
//! Timelines: `tick` (sequence, the session tick) and `sim_time` (duration,
//! simulated seconds). `{f}` is the fabric id.
//!
//! | path | archetype | when |
//! |---|---|---|
//! | `world` | ViewCoordinates (right-handed, Y up) | static, once |
//! | `world/fabrics/{f}/weft`, `…/warp` | Points3D: pair model particles, radius half the yarn diameter, coloured by yarn or by strain | positions every frame; yarn colours and radii with the topology |
//! | `world/fabrics/{f}/particles` | Points3D: single-model particles | every frame |
//! | `world/fabrics/{f}/mesh` | Mesh3D, panel scale: indices, colours, UVs when the topology changes (a tear, a weave edit); positions and normals every frame | every frame |
//! | `world/fabrics/{f}/yarns` | LineStrips3D, yarn scale: one strip per unbroken yarn run, through its particles | every frame |
//! | `world/fabrics/{f}/fibers` | LineStrips3D, fiber scale: the twisted fibers | every frame |
//! | `world/fabrics/{f}/pins` | Points3D: pinned weave points | every frame |
//! | `world/fabrics/{f}/torn` | LineStrips3D: one two-point strip per torn stretch link, between its particles | every frame |
//! | `world/colliders/{c}` | Ellipsoids3D (sphere), Capsules3D, Boxes3D (box; a plane is a thin 4 m square); a body: Mesh3D once, Transform3D per move, its vertices and normals per new pose | when added, moved or posed |
//! | `world/wind` | Arrows3D: the wind at the fabrics' centre, gusts included, 1 m per m/s × 0.1 | every frame |
//! | `stats/fabrics/{f}/kinetic_energy` | Scalars, J | every frame |
//! | `stats/fabrics/{f}/max_strain/weft`, `…/warp` | Scalars | every frame |
//! | `stats/fabrics/{f}/links_torn` | Scalars: torn links in total | every frame |
//! | `stats/tick_ms`, `stats/substep_ms` | Scalars: wall time of the tick's stepping and of one substep | every frame |
//!
//! A removed fabric or collider is cleared (recursively) at the tick it goes.
//! Every 600 frames (`REFRESH_FRAMES`) everything is logged again.

mod record;
mod recorder;
mod stream;

pub use record::{ColliderRecord, FabricRecord, TickRecord};
pub use recorder::{ColorBy, Options, REFRESH_FRAMES, Recorder};
pub use stream::{Counters, Stream, Target, TargetError};

/// The Rerun SDK as this crate uses it (`rerun` 0.36.3), for callers that
/// need its types (tests, benches).
pub use rerun;
