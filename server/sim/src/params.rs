//! Solver parameters: one plain `Copy` struct, every field with its unit,
//! default and reason (after rapier's `IntegrationParameters`).

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::error::{SpecError, SpecResult};
use crate::material::check_range;

/// Farthest any coordinate may be from the origin, m (10 km): a fabric
/// lives in a room, not in orbit, and at this distance f32 still resolves
/// a millimetre while squared lengths stay far inside its range. Every
/// check of a position, pin target, collider or placement uses this one.
pub const MAX_COORDINATE_M: f32 = 1e4;

/// Farthest a coordinate of a loaded state may be, m. Not the room's bound
/// above: the solver does not hold particles inside it (a simulation blown
/// up by too few substeps flings torn-off particles 1e9 m away, and its
/// saved state must still load), but a tick must stay finite, and squared
/// distances and forces overflow f32 from about 1e19 m.
pub const MAX_STATE_COORDINATE_M: f32 = 1e15;

/// How the solver steps. Shared by every fabric of a session.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimParams {
    /// Ticks per second, Hz. Default 60: the display rate of every viewer we
    /// serve, so one tick is one frame.
    pub rate_hz: f32,
    /// Substeps per tick `K`. Default 8: τ = 1/480 s keeps the capped springs
    /// stiff enough that strain limiting does little work at rest.
    pub substeps: u32,
    /// Gravity, m/s², in world coordinates (y up). Default (0, −9.81, 0).
    pub gravity: Vec3,
    /// Velocity damping `d` of the Verlet step, per substep, 0..1. Default
    /// 0.0005: small, so air drag and spring damping dominate; it only mops up
    /// what they miss (e.g. motion along a flat fabric's plane).
    pub damping: f32,
    /// Strain limit ε_max: stretch links are projected back to at most
    /// `(1 + ε_max)` of rest length. Default 0.03: woven fabrics stretch 1–3 %
    /// under their own weight, and it leaves a wide margin below every
    /// preset's tear strain (a fabric hung by two corners peaks near 0.08
    /// where the strain limiter lags), so only a real pull tears.
    pub strain_limit: f32,
    /// Gauss–Seidel iterations of strain limiting per substep. Default 4.
    pub strain_iterations: u32,
    /// Over-relaxation of strain limiting (1 = plain projection). Default 1:
    /// over-relaxing the in-place sweeps makes them overshoot into a
    /// sawtooth of alternately over- and under-stretched links.
    pub strain_relaxation: f32,
    /// Air density, kg/m³. Default 1.2 (sea level, 20 °C).
    pub air_density_kg_m3: f32,
    /// Drag coefficient of a fabric cell face-on. Default 1.2 (a flat plate).
    pub drag_coefficient: f32,
    /// Lift coefficient (peak at 45° incidence). Default 0.4, so a flag
    /// flutters instead of only being pushed.
    pub lift_coefficient: f32,
    /// Stiffness caps, each as the largest `k·τ²/m` a spring of the group may
    /// have, `m` being half a weave point's mass (one particle of a pair). The
    /// explicit step is stable while the sum over a particle's springs of
    /// `2·k·τ²/m` stays below 4 (Gershgorin bound); the defaults spend
    /// 2·(2·0.25 + 4·0.05 + 2·0.1 + 0.3) = 2.4 of it on the pair model.
    pub cap_stretch: f32,
    pub cap_shear: f32,
    pub cap_bend: f32,
    pub cap_interlace: f32,
    /// How stretch, shear and bending are integrated. Default
    /// [`Method::Capped`] (the only one the GPU backend runs yet).
    pub method: Method,
    /// Constraint iterations per substep of [`Method::Faithful`]. Default 2.
    pub iterations: u32,
}

/// How the solver integrates the fabric's stiff groups.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Explicit springs, each stiffness capped to what one substep holds
    /// (`k = min(real, cap·m/τ²)`), tension held by the strain limiter.
    #[default]
    Capped,
    /// The material's real stiffness, uncapped, as compliant constraints
    /// (XPBD, Macklin et al. 2016/2019): each yarn's stretch solved
    /// directly along the yarn, bending as hinges and shear as cell
    /// diagonals on the weave points (see `solver/lattice/faithful.rs`).
    Faithful,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Capped => "capped",
            Method::Faithful => "faithful",
        }
    }

    pub fn parse(name: &str) -> Option<Method> {
        [Method::Capped, Method::Faithful]
            .into_iter()
            .find(|m| m.name() == name)
    }
}

impl Default for SimParams {
    fn default() -> Self {
        SimParams {
            rate_hz: 60.0,
            substeps: 8,
            gravity: Vec3::new(0.0, -9.81, 0.0),
            damping: 0.0005,
            strain_limit: 0.03,
            strain_iterations: 4,
            strain_relaxation: 1.0,
            air_density_kg_m3: 1.2,
            drag_coefficient: 1.2,
            lift_coefficient: 0.4,
            cap_stretch: 0.25,
            cap_shear: 0.05,
            cap_bend: 0.1,
            cap_interlace: 0.3,
            method: Method::Capped,
            iterations: 2,
        }
    }
}

/// Largest substep count per tick: beyond this a tick cannot finish in time
/// at any size worth simulating.
pub const MAX_SUBSTEPS: u32 = 64;

impl SimParams {
    /// The defaults with the faithful solver: 16 substeps of 2 iterations
    /// (τ = 1/960 s; the lab's cantilever and bias figures stop moving by
    /// 32 at 5 mm, see docs/lab.md), and the strain limit raised to 0.3, a
    /// safety net above every preset's strain at 500 gf/cm (with one sweep),
    /// so it is idle in normal loads.
    pub fn faithful() -> SimParams {
        SimParams {
            method: Method::Faithful,
            substeps: 16,
            iterations: 2,
            strain_limit: 0.3,
            strain_iterations: 1,
            ..SimParams::default()
        }
    }

    /// The defaults of `method`: [`SimParams::default`] or
    /// [`SimParams::faithful`].
    pub fn for_method(method: Method) -> SimParams {
        match method {
            Method::Capped => SimParams::default(),
            Method::Faithful => SimParams::faithful(),
        }
    }

    /// The substep τ, seconds.
    pub fn substep_s(&self) -> f32 {
        1.0 / (self.rate_hz * self.substeps as f32)
    }

    /// The tick length, seconds.
    pub fn tick_s(&self) -> f32 {
        1.0 / self.rate_hz
    }

    pub fn validate(&self) -> SpecResult<()> {
        check_range("params.rate_hz", self.rate_hz, 1.0, 1000.0)?;
        if self.substeps == 0 || self.substeps > MAX_SUBSTEPS {
            return Err(SpecError::field(
                "params.substeps",
                format!("must be 1..={MAX_SUBSTEPS}"),
            ));
        }
        if !self.gravity.is_finite() || self.gravity.length() > 1000.0 {
            return Err(SpecError::field(
                "params.gravity",
                "must be finite and below 1000 m/s²",
            ));
        }
        check_range("params.damping", self.damping, 0.0, 0.5)?;
        check_range("params.strain_limit", self.strain_limit, 0.0, 10.0)?;
        if self.strain_iterations > 64 {
            return Err(SpecError::field(
                "params.strain_iterations",
                "must be at most 64",
            ));
        }
        check_range(
            "params.strain_relaxation",
            self.strain_relaxation,
            0.5,
            1.95,
        )?;
        check_range(
            "params.air_density_kg_m3",
            self.air_density_kg_m3,
            0.0,
            100.0,
        )?;
        check_range("params.drag_coefficient", self.drag_coefficient, 0.0, 10.0)?;
        check_range("params.lift_coefficient", self.lift_coefficient, 0.0, 10.0)?;
        check_range("params.cap_stretch", self.cap_stretch, 0.0, 1.0)?;
        check_range("params.cap_shear", self.cap_shear, 0.0, 1.0)?;
        check_range("params.cap_bend", self.cap_bend, 0.0, 1.0)?;
        check_range("params.cap_interlace", self.cap_interlace, 0.0, 1.0)?;
        if self.iterations == 0 || self.iterations > 64 {
            return Err(SpecError::field("params.iterations", "must be 1..=64"));
        }
        Ok(())
    }
}
