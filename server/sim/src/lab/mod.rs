//! The fabric lab: standard textile tests run in the simulator, each
//! measuring a strip of a preset the way a textile laboratory measures the
//! cloth, against the preset's own measured properties.
//!
//! - `cantilever.rs`: bending length (ASTM D1388 / the Shirley tester);
//! - `tensile.rs`: strip tensile, strain at 500 gf/cm (ISO 13934-1, KES EMT);
//! - `bias.rs`: bias extension, shear rigidity G below 20°;
//! - `tear.rs`: strip tear onset, force at first break at three draw rates;
//! - `drape.rs`: the Cusick drape coefficient and its node count.
//!
//! A test takes a [`Case`] (preset, yarn direction, spacing, model) and a
//! [`MakeSolver`], so the same code runs on the CPU reference and on the GPU
//! backend, from `twill lab` and from tests. It returns a [`LabResult`]:
//! the figure, its target, the curve behind it and the settled shape.

mod bias;
mod cantilever;
mod drape;
mod tear;
mod tensile;

use glam::{Mat3, Quat, Vec3};
use serde::Serialize;

use crate::error::SpecResult;
use crate::material::{DirectionalMaterial, Preset};
use crate::params::{Method, SimParams};
use crate::solver::{Model, Particles, Solver};
use crate::spec::{FabricSpec, Placement};

pub use bias::bias;
pub use cantilever::{CANTILEVER_ANGLE_DEG, cantilever, cantilever_tip_angle};
pub use drape::drape;
pub use tear::{TEAR_RATES_PER_S, tear};
pub use tensile::{EMT_LOAD_N_PER_M, tensile};

/// Which yarns run along a test strip's length.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Direction {
    Weft,
    Warp,
}

impl Direction {
    pub const BOTH: [Direction; 2] = [Direction::Weft, Direction::Warp];

    pub fn name(self) -> &'static str {
        match self {
            Direction::Weft => "weft",
            Direction::Warp => "warp",
        }
    }

    /// The preset's properties along this direction.
    pub fn of(self, preset: &Preset) -> &DirectionalMaterial {
        match self {
            Direction::Weft => &preset.material.weft,
            Direction::Warp => &preset.material.warp,
        }
    }
}

/// The lab's tests, by the names `--test` and the JSON `test` field use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LabTest {
    Cantilever,
    Tensile,
    Bias,
    Tear,
    Drape,
}

impl LabTest {
    pub const ALL: [LabTest; 5] = [
        LabTest::Cantilever,
        LabTest::Tensile,
        LabTest::Bias,
        LabTest::Tear,
        LabTest::Drape,
    ];

    /// Whether the test runs once per yarn direction (the drape and the
    /// bias extension are of the whole fabric).
    pub fn directional(self) -> bool {
        !matches!(self, LabTest::Drape | LabTest::Bias)
    }

    pub fn name(self) -> &'static str {
        match self {
            LabTest::Cantilever => "cantilever",
            LabTest::Tensile => "tensile",
            LabTest::Bias => "bias",
            LabTest::Tear => "tear",
            LabTest::Drape => "drape",
        }
    }

    pub fn parse(name: &str) -> Option<LabTest> {
        LabTest::ALL.into_iter().find(|t| t.name() == name)
    }
}

/// The spacings every test is refined over, m (2.5, 5 and 10 mm).
pub const SPACINGS_M: [f32; 3] = [2.5e-3, 5e-3, 10e-3];

/// One test's subject: a strip of `preset` along `direction` at weave-point
/// spacing `spacing_m`, on `model`.
#[derive(Clone, Copy, Debug)]
pub struct Case<'a> {
    pub preset: &'a Preset,
    pub direction: Direction,
    pub spacing_m: f32,
    pub model: Model,
    /// The solver method the strip runs on.
    pub method: Method,
}

impl Case<'_> {
    /// The spacing in mm, to a hundredth (as `--spacing-mm` gave it).
    pub fn spacing_mm(&self) -> f32 {
        (self.spacing_m * 1e5).round() / 100.0
    }
}

/// Builds the solver a test runs on (the CPU reference or a GPU one).
pub type MakeSolver<'a> = dyn Fn(FabricSpec, Model, SimParams) -> SpecResult<Box<dyn Solver>> + 'a;

/// What one test measured. Serialised as one JSON line by `twill lab --json`.
#[derive(Clone, Debug, Serialize)]
pub struct LabResult {
    pub test: &'static str,
    pub preset: String,
    /// `weft`, `warp`, or `none` for a test without a yarn direction.
    pub direction: &'static str,
    pub spacing_mm: f32,
    /// The figure, in `unit`; `None` when the test could not reach the
    /// condition it measures at (`note` says why).
    pub measured: Option<f32>,
    /// The preset's own figure, in `unit`; `None` where there is none.
    pub target: Option<f32>,
    pub unit: &'static str,
    pub model: &'static str,
    pub backend: &'static str,
    /// `capped` or `faithful`.
    pub method: &'static str,
    /// What limited or qualified the measurement; empty when nothing did.
    pub note: String,
    /// Names of the curve's two axes, with units.
    pub curve_axes: [&'static str; 2],
    /// The measurement behind the figure: cantilever, the tip chord angle
    /// of each overhang tried; tensile, force per width against strain.
    pub curve: Vec<[f32; 2]>,
    /// The strip's centre line at the end, `(along, height)` in m.
    pub shape: Vec<[f32; 2]>,
}

impl LabResult {
    /// `measured / target`, where both are there.
    pub fn ratio(&self) -> Option<f32> {
        Some(self.measured? / self.target?)
    }
}

/// Runs `test` on `case`.
pub fn run(test: LabTest, case: &Case, make: &MakeSolver) -> SpecResult<LabResult> {
    match test {
        LabTest::Cantilever => cantilever(case, make),
        LabTest::Tensile => tensile(case, make),
        LabTest::Bias => bias(case, make),
        LabTest::Tear => tear(case, make),
        LabTest::Drape => drape(case, make),
    }
}

/// A test strip: `along` weave points on its length, `across` on its width,
/// lying flat and face up with its length along world +x from `start`.
pub(crate) struct Strip {
    pub spec: FabricSpec,
    pub direction: Direction,
    pub along: usize,
    pub across: usize,
    pub spacing_m: f32,
}

impl Strip {
    pub fn new(case: &Case, length_m: f32, width_m: f32, start: Vec3) -> Strip {
        let l = case.spacing_m;
        let along = (length_m / l).round() as usize + 1;
        let across = ((width_m / l).round() as usize + 1).max(crate::spec::MIN_YARNS);
        let (m, n, cols) = match case.direction {
            // Weft yarns run along local x: local x → +x, y → −z, z → +y.
            Direction::Weft => (along, across, Mat3::from_cols(Vec3::X, -Vec3::Z, Vec3::Y)),
            // Warp yarns along local y: local y → +x, x → +z, z → +y.
            Direction::Warp => (across, along, Mat3::from_cols(Vec3::Z, Vec3::X, Vec3::Y)),
        };
        let spec = FabricSpec::panel(case.preset, m, n, l).with_placement(Placement {
            translation: start,
            rotation: Quat::from_mat3(&cols),
        });
        Strip {
            spec,
            direction: case.direction,
            along,
            across,
            spacing_m: l,
        }
    }

    /// The weave point `(s,t)` `i` points along the strip and `j` across.
    pub fn point(&self, i: usize, j: usize) -> (usize, usize) {
        match self.direction {
            Direction::Weft => (i, j),
            Direction::Warp => (j, i),
        }
    }

    /// Length of the strip at rest, m.
    pub fn length_m(&self) -> f32 {
        (self.along - 1) as f32 * self.spacing_m
    }

    /// Width the strip stands for (each yarn's share of it), m.
    pub fn width_m(&self) -> f32 {
        self.across as f32 * self.spacing_m
    }

    /// Mean position of row `i` (the points across the strip there).
    pub fn row_mean(&self, p: &Particles, i: usize) -> Vec3 {
        let sum: Vec3 = (0..self.across)
            .map(|j| {
                let (s, t) = self.point(i, j);
                p.point(s, t)
            })
            .sum();
        sum / self.across as f32
    }

    /// The centre line, `(x, y)` of every point along the middle of the width.
    pub fn centre_line(&self, p: &Particles) -> Vec<[f32; 2]> {
        (0..self.along)
            .map(|i| {
                let (s, t) = self.point(i, self.across / 2);
                let q = p.point(s, t);
                [q.x, q.y]
            })
            .collect()
    }
}

/// The lab's solver parameters: the case's method's defaults with more
/// velocity damping, so a strip settles in a second or two (a static
/// figure does not depend on how it got there).
pub(crate) fn lab_params(case: &Case, gravity: Vec3) -> SimParams {
    SimParams {
        gravity,
        damping: 0.02,
        ..SimParams::for_method(case.method)
    }
}
