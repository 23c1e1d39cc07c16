//! # twill-sim
//!
//! The pure simulation core of twill: woven fabrics as *particle pair
//! systems* (docs/model.md, "The particle pair system"). Every weave point `(s,t)` holds a weft particle and
//! a warp particle joined by an interlace spring whose coefficients come from
//! the weave around it; stretch, bend and shear springs run along each yarn
//! direction separately; two connectivity matrices let weft and warp tear
//! independently. The single-particle (Provot) model sits behind the same
//! [`Solver`] interface for comparison.
//!
//! This crate does no I/O, never awaits, reads no clock and knows nothing of
//! the wire: inputs in, outputs out. The server adapts.
//!
//! ```
//! use twill_sim::{CpuSolver, FabricSpec, Model, Pin, Placement, Scene, SimParams, Solver, preset};
//! let cotton = preset("cotton-plain").unwrap();
//! let spec = FabricSpec::panel(&cotton, 16, 16, 5e-3).with_placement(Placement::hanging(glam::Vec3::new(0.0, 1.0, 0.0)));
//! let mut solver = CpuSolver::new(spec, Model::Pair, SimParams::default()).unwrap();
//! solver.pin(Pin::at(0, 0)).unwrap();
//! solver.pin(Pin::at(15, 0)).unwrap();
//! let report = solver.tick(&Scene::default());
//! assert!(!report.restored);
//! ```

/// Defines `$name` (with visibility `$vis`) as `$imp` compiled for AVX-512 or AVX2 where the CPU has
/// it (four or two times the lanes of the baseline SSE2 build), chosen at
/// run time. Rust never fuses a multiply and an add on its own, so all
/// builds compute bit-identical results; only the hot kernels (lattice,
/// tessellation) get this.
macro_rules! simd_dispatch {
    ($(#[$meta:meta])* $vis:vis fn $name:ident => $imp:ident($($arg:ident: $ty:ty),* $(,)?)) => {
        $(#[$meta])*
        #[allow(clippy::too_many_arguments)]
        #[inline]
        $vis fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                #[allow(clippy::too_many_arguments)]
                fn avx2($($arg: $ty),*) {
                    $imp($($arg),*)
                }
                #[target_feature(enable = "avx512f,avx512vl,avx512bw,avx512dq")]
                #[allow(clippy::too_many_arguments)]
                fn avx512($($arg: $ty),*) {
                    $imp($($arg),*)
                }
                if $crate::simd::usable($crate::simd::Simd::Avx512) {
                    // SAFETY: the CPU supports these features (`usable`
                    // checked them).
                    return unsafe { avx512($($arg),*) };
                }
                if $crate::simd::usable($crate::simd::Simd::Avx2) {
                    // SAFETY: the CPU supports AVX2 (`usable` checked it),
                    // and `avx2` needs nothing else beyond the baseline target.
                    return unsafe { avx2($($arg),*) };
                }
            }
            $imp($($arg),*)
        }
    };
}

pub mod simd;

pub mod body;
pub mod clip;
pub mod connectivity;
pub mod contact;
pub mod cut;
pub mod draft;
pub mod error;
pub mod fit;
pub mod garment;
pub mod interlace;
pub mod lab;
pub mod material;
pub mod params;
pub mod pattern;
pub mod scene;
pub mod solver;
pub mod spec;
pub mod state;
pub mod tessellate;
pub mod wif;

pub use body::{Body, BodyError, BodyMesh};
pub use connectivity::{Connectivity, LinkDir, LinkId, Tethers};
pub use contact::{Contact, Surface};
pub use cut::Cut;
pub use draft::{Draft, Rgb, TwillDirection};
pub use error::{CommandError, CommandResult, SpecError, SpecResult, WifError, WifResult};
pub use fit::FitMap;
pub use garment::{Garment, GarmentPanel, Seam};
pub use interlace::{InterlaceClass, InterlaceMultipliers, class_of_code};
pub use material::{
    DirectionalMaterial, InterlaceMaterial, Material, PRESET_NAMES, Preset, preset,
};
pub use params::{MAX_COORDINATE_M, Method, SimParams};
pub use scene::{Collider, Motion, Scene, Shape, Wind};
#[cfg(feature = "gpu")]
pub use solver::{AdapterPolicy, GpuContext, GpuError, GpuSolver};
pub use solver::{
    CpuSolver, Edge, Energy, Model, Particles, Pin, PinId, PinWhich, Solver, StepReport,
};
pub use spec::{FabricSpec, Placement, StiffnessLine};
pub use state::FabricState;
pub use wif::{Drive, WifImport, WifWarning, import_wif, parse_wif};
