//! The edge of the wire: `twill.v1` messages in, validated [`Command`]s out,
//! and the errors that answer what could not be read. Everything here is
//! pure and checks only what needs no session state (types, enums, finite
//! numbers, ranges); the session checks ids and indices against its fabrics.

use glam::{Quat, Vec3};
use prost::Message;
use twill_proto::v1 as pb;
use twill_sim::{
    Collider, Cut, Draft, Edge, FabricSpec, Model, PinWhich, Placement, Shape, TwillDirection, Wind,
};

use pb::ErrorCode;
use pb::client_message::Command as Pb;

/// A refusal: the code, the field to blame (dotted path, may be empty) and
/// what was wrong.
#[derive(Clone, Debug, PartialEq)]
pub struct ApiError {
    pub code: ErrorCode,
    pub field: String,
    pub message: String,
}

impl ApiError {
    pub fn new(code: ErrorCode, field: impl Into<String>, message: impl Into<String>) -> ApiError {
        ApiError {
            code,
            field: field.into(),
            message: message.into(),
        }
    }
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::InvalidArgument, field, message)
    }
    pub fn range(field: impl Into<String>, message: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::OutOfRange, field, message)
    }
    pub fn missing(field: impl Into<String>) -> ApiError {
        let field = field.into();
        let message = format!("{field} is required");
        ApiError::new(ErrorCode::Missing, field, message)
    }
    pub fn not_found(field: impl Into<String>, message: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::NotFound, field, message)
    }

    pub fn to_proto(&self, seq: u32) -> pb::Error {
        pb::Error {
            seq,
            code: self.code as i32,
            field: self.field.clone(),
            message: self.message.clone(),
        }
    }
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.code)?;
        if !self.field.is_empty() {
            write!(f, " {}", self.field)?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for ApiError {}

impl From<twill_sim::CommandError> for ApiError {
    fn from(e: twill_sim::CommandError) -> ApiError {
        use twill_sim::CommandError as E;
        let message = e.to_string();
        match e {
            E::PointOutOfRange { .. } => ApiError::range("s,t", message),
            E::LinkOutOfRange { .. } => ApiError::range("links", message),
            E::NotFinite { field } => ApiError::invalid(field, message),
            E::OutOfRange { field, .. } => ApiError::range(field, message),
            E::UnknownPin(_) => ApiError::not_found("pin_id", message),
            E::CutTooShort => ApiError::invalid("cut.points", message),
            E::StateMismatch(_) => ApiError::new(ErrorCode::FailedPrecondition, "", message),
            E::Spec(s) => ApiError::invalid(s.field, s.message),
        }
    }
}

impl From<twill_sim::SpecError> for ApiError {
    fn from(e: twill_sim::SpecError) -> ApiError {
        ApiError::invalid(e.field, e.message)
    }
}

pub type ApiResult<T> = Result<T, ApiError>;

/// Most fabric-name and client-name characters.
pub const MAX_NAME_CHARS: usize = 64;
/// Most ticks one `Step` advances.
pub const MAX_STEP_TICKS: u32 = 600;
/// Tick rates a session accepts, Hz.
pub const TICK_RATE_RANGE: std::ops::RangeInclusive<f32> = 1.0..=240.0;
/// Coordinates beyond this (m) are refused: the fabric lives in a room, not
/// in orbit, and f32 precision would be gone.
pub const MAX_COORD_M: f32 = 1e4;
/// Largest WIF text, bytes.
pub const MAX_WIF_BYTES: usize = 1 << 20;

/// A pin command, checked.
#[derive(Clone, Debug, PartialEq)]
pub struct PinCmd {
    pub fabric: u32,
    pub s: u32,
    pub t: u32,
    pub which: PinWhich,
    pub target: Option<Vec3>,
    pub edge: Option<Edge>,
}

/// How a fabric is to be created, checked except for session limits.
#[derive(Clone, Debug, PartialEq)]
pub struct CreateCmd {
    pub name: String,
    pub preset: String,
    pub model: Model,
    pub spec: FabricSpec,
    pub pin_edge: Option<Edge>,
}

#[derive(Clone, Debug, PartialEq)]
pub enum WeaveEdit {
    /// A new draft; `keep_colours`: the weave was generated (plain, twill...),
    /// so the fabric keeps its yarn colours.
    Replace { draft: Draft, keep_colours: bool },
    Region {
        s0: u32,
        t0: u32,
        width: u32,
        height: u32,
        warp_up: Vec<u8>,
    },
}

/// Link indices as sent (numbered as the proto's header says); the session
/// turns them into links of a fabric of known size.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LinkIndices {
    pub weft: Vec<u32>,
    pub warp: Vec<u32>,
}

/// A geometry subscription's level-of-detail settings, checked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeometrySub {
    pub lod: twill_sim::tessellate::Lod,
    pub ribbons: bool,
}

/// Most vertices a geometry frame may be asked for.
pub const MAX_VERTEX_BUDGET: u32 = 5_000_000;

fn geometry_sub(g: Option<&pb::GeometryOptions>) -> ApiResult<GeometrySub> {
    let g = g.copied().unwrap_or_default();
    let default = twill_sim::tessellate::Lod::default();
    let patch = if g.patch == 0 {
        default.patch
    } else if (1..=256).contains(&g.patch) {
        g.patch as usize
    } else {
        return Err(ApiError::range(
            "subscribe.geometry.patch",
            format!("patch = {} is outside 1..=256", g.patch),
        ));
    };
    let d_micro = if g.d_micro == 0.0 {
        default.d_micro
    } else {
        number(g.d_micro, "subscribe.geometry.d_micro", 0.0..=1e6)?
    };
    let d_meso = if g.d_meso == 0.0 {
        default.d_meso
    } else {
        number(g.d_meso, "subscribe.geometry.d_meso", 0.0..=1e6)?
    };
    if d_micro > d_meso {
        return Err(ApiError::invalid(
            "subscribe.geometry.d_micro",
            format!("d_micro {d_micro} is above d_meso {d_meso}"),
        ));
    }
    let budget = if g.vertex_budget == 0 {
        250_000
    } else {
        g.vertex_budget
    };
    if budget > MAX_VERTEX_BUDGET {
        return Err(ApiError::range(
            "subscribe.geometry.vertex_budget",
            format!("{budget} is over {MAX_VERTEX_BUDGET}"),
        ));
    }
    Ok(GeometrySub {
        lod: twill_sim::tessellate::Lod {
            patch,
            d_micro,
            d_meso,
            vertex_budget: Some(budget as usize),
        },
        ribbons: g.ribbons,
    })
}

/// A command that passed every check that needs no session state.
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    CreateFabric(Box<CreateCmd>),
    RemoveFabric(u32),
    SetWind(Wind),
    Pin(PinCmd),
    MovePin {
        fabric: u32,
        pin: u32,
        target: Vec3,
    },
    Unpin {
        fabric: u32,
        pins: Vec<u32>,
    },
    Cut {
        fabric: u32,
        cut: Cut,
    },
    TearLinks {
        fabric: u32,
        links: LinkIndices,
    },
    Mend {
        fabric: u32,
        links: LinkIndices,
    },
    EditWeave {
        fabric: u32,
        edit: WeaveEdit,
    },
    AddCollider(Collider),
    MoveCollider(u32, Collider),
    RemoveCollider(u32),
    Reset(Option<u32>),
    Pause,
    Resume,
    Step(u32),
    SetTickRate(f32),
    Camera {
        eye: Vec3,
        target: Vec3,
        fov_y_rad: f32,
    },
    Subscribe {
        fabrics: Vec<u32>,
        rate_hz: f32,
        geometry: Option<GeometrySub>,
    },
    Unsubscribe {
        fabrics: Vec<u32>,
    },
    AttachRerun(RerunAttach),
    DetachRerun,
}

/// Where `AttachRerun` sends the stream, as the client named it (the session
/// resolves it against its configuration).
#[derive(Clone, Debug, PartialEq)]
pub enum RerunWhere {
    Connect(String),
    ServePort(u16),
    SaveFile(String),
}

#[derive(Clone, Debug, PartialEq)]
pub struct RerunAttach {
    pub target: RerunWhere,
    pub options: twill_rerun::Options,
}

impl Command {
    /// Whether a viewer may send it: only what changes its own stream.
    pub fn viewer_may(&self) -> bool {
        matches!(
            self,
            Command::Camera { .. } | Command::Subscribe { .. } | Command::Unsubscribe { .. }
        )
    }

    /// Whether other clients hear of it as an event (edits do; a client's
    /// own camera and subscriptions do not).
    pub fn is_shared(&self) -> bool {
        !self.viewer_may()
    }

    /// Whether a saved session journals it for replay: edits of the
    /// simulation do; a Rerun stream is the instance's, not the session's.
    pub fn is_journaled(&self) -> bool {
        self.is_shared() && !matches!(self, Command::AttachRerun(_) | Command::DetachRerun)
    }
}

/// Decodes one binary WebSocket message.
pub fn decode(bytes: &[u8]) -> ApiResult<pb::ClientMessage> {
    pb::ClientMessage::decode(bytes).map_err(|e| {
        ApiError::new(
            ErrorCode::Malformed,
            "",
            format!("not a twill.v1.ClientMessage: {e}"),
        )
    })
}

fn vec3(v: &Option<pb::Vec3>, field: &str) -> ApiResult<Vec3> {
    let v = v.as_ref().ok_or_else(|| ApiError::missing(field))?;
    point(v, field)
}

fn point(v: &pb::Vec3, field: &str) -> ApiResult<Vec3> {
    let p = Vec3::new(v.x, v.y, v.z);
    if !p.is_finite() {
        return Err(ApiError::invalid(
            field,
            format!("{field} is not finite ({}, {}, {})", v.x, v.y, v.z),
        ));
    }
    if p.abs().max_element() > MAX_COORD_M {
        return Err(ApiError::range(
            field,
            format!("{field} lies beyond ±{MAX_COORD_M} m"),
        ));
    }
    Ok(p)
}

fn quat(q: &Option<pb::Quat>, field: &str) -> ApiResult<Quat> {
    let Some(q) = q else {
        return Ok(Quat::IDENTITY);
    };
    let v = Quat::from_xyzw(q.x, q.y, q.z, q.w);
    if !v.is_finite() {
        return Err(ApiError::invalid(field, format!("{field} is not finite")));
    }
    if v.length_squared() == 0.0 {
        return Ok(Quat::IDENTITY);
    }
    if (v.length() - 1.0).abs() > 1e-3 {
        return Err(ApiError::invalid(
            field,
            format!("{field} is not a unit quaternion (length {})", v.length()),
        ));
    }
    Ok(v.normalize())
}

fn number(v: f32, field: &str, range: std::ops::RangeInclusive<f32>) -> ApiResult<f32> {
    if !v.is_finite() {
        return Err(ApiError::invalid(
            field,
            format!("{field} is not finite ({v})"),
        ));
    }
    if !range.contains(&v) {
        return Err(ApiError::range(
            field,
            format!(
                "{field} = {v} is outside {}..={}",
                range.start(),
                range.end()
            ),
        ));
    }
    Ok(v)
}

/// An enum field's value, refusing values this server does not know.
fn known<E: TryFrom<i32>>(v: i32, field: &str) -> ApiResult<E> {
    E::try_from(v)
        .map_err(|_| ApiError::invalid(field, format!("{field} = {v} is not a known value")))
}

fn name(v: &str, field: &str) -> ApiResult<String> {
    if v.chars().count() > MAX_NAME_CHARS {
        return Err(ApiError::range(
            field,
            format!("{field} is longer than {MAX_NAME_CHARS} characters"),
        ));
    }
    Ok(v.to_owned())
}

fn edge(v: i32, field: &str) -> ApiResult<Option<Edge>> {
    Ok(match known::<pb::Edge>(v, field)? {
        pb::Edge::Unspecified => None,
        pb::Edge::Top => Some(Edge::First),
        pb::Edge::Bottom => Some(Edge::Last),
        pb::Edge::Left => Some(Edge::Start),
        pb::Edge::Right => Some(Edge::End),
    })
}

fn count(v: u32, field: &str) -> ApiResult<usize> {
    let lo = twill_sim::spec::MIN_YARNS as u32;
    let hi = twill_sim::spec::MAX_YARNS as u32;
    if !(lo..=hi).contains(&v) {
        return Err(ApiError::range(
            field,
            format!("{field} = {v} is outside {lo}..={hi}"),
        ));
    }
    Ok(v as usize)
}

fn colours(v: &[u32], len: usize, field: &str) -> ApiResult<Vec<twill_sim::Rgb>> {
    if !v.is_empty() && v.len() != len {
        return Err(ApiError::invalid(
            field,
            format!("{field} has {} colours for a repeat of {len}", v.len()),
        ));
    }
    v.iter()
        .map(|&c| {
            if c > 0xff_ffff {
                Err(ApiError::range(
                    field,
                    format!("colour {c:#x} is not 0xRRGGBB"),
                ))
            } else {
                Ok(twill_sim::Rgb([(c >> 16) as u8, (c >> 8) as u8, c as u8]))
            }
        })
        .collect()
}

pub fn draft_from_proto(d: &pb::Draft, field: &str) -> ApiResult<Draft> {
    let (ends, picks) = (d.ends as usize, d.picks as usize);
    let max = twill_sim::draft::MAX_DRAFT_REPEAT;
    if !(1..=max).contains(&ends) || !(1..=max).contains(&picks) {
        return Err(ApiError::range(
            format!("{field}.ends"),
            format!("a draft repeat is 1..={max} in each direction, not {ends}×{picks}"),
        ));
    }
    if d.warp_up.len() != ends * picks {
        return Err(ApiError::invalid(
            format!("{field}.warp_up"),
            format!(
                "{} bytes for a {ends}×{picks} repeat (want {})",
                d.warp_up.len(),
                ends * picks
            ),
        ));
    }
    let mut draft = Draft::custom(ends, picks, &d.warp_up)?;
    if !d.warp_colours.is_empty() {
        draft.warp_colours = colours(&d.warp_colours, ends, &format!("{field}.warp_colours"))?;
    }
    if !d.weft_colours.is_empty() {
        draft.weft_colours = colours(&d.weft_colours, picks, &format!("{field}.weft_colours"))?;
    }
    Ok(draft)
}

pub fn draft_to_proto(d: &Draft) -> pb::Draft {
    let mut warp_up = Vec::with_capacity(d.ends() * d.picks());
    for t in 0..d.picks() {
        for s in 0..d.ends() {
            warp_up.push(u8::from(d.get(s as i64, t as i64)));
        }
    }
    let rgb = |c: twill_sim::Rgb| (c.0[0] as u32) << 16 | (c.0[1] as u32) << 8 | c.0[2] as u32;
    pb::Draft {
        ends: d.ends() as u32,
        picks: d.picks() as u32,
        warp_up,
        warp_colours: (0..d.ends()).map(|s| rgb(d.warp_colour(s))).collect(),
        weft_colours: (0..d.picks()).map(|t| rgb(d.weft_colour(t))).collect(),
    }
}

/// A weave message as a draft; `base` gives the colours a generated weave
/// keeps (the preset's).
pub fn weave(w: &pb::Weave, base: &Draft, field: &str) -> ApiResult<Draft> {
    let f = |k: &str| format!("{field}.{k}");
    let keep_colours = |mut d: Draft| {
        d.warp_colours = base.warp_colours.clone();
        d.weft_colours = base.weft_colours.clone();
        d
    };
    Ok(match known::<pb::WeaveKind>(w.kind, &f("kind"))? {
        pb::WeaveKind::Unspecified => return Err(ApiError::missing(f("kind"))),
        pb::WeaveKind::Plain => keep_colours(Draft::plain()),
        pb::WeaveKind::Twill => {
            let direction = match known::<pb::TwillDirection>(w.direction, &f("direction"))? {
                pb::TwillDirection::Left => TwillDirection::Left,
                _ => TwillDirection::Right,
            };
            if w.over == 0 || w.under == 0 || w.over > 64 || w.under > 64 {
                return Err(ApiError::range(
                    f("over"),
                    format!(
                        "twill {}/{} needs over and under in 1..=64",
                        w.over, w.under
                    ),
                ));
            }
            keep_colours(Draft::twill(w.over as usize, w.under as usize, direction)?)
        }
        pb::WeaveKind::Satin => {
            if !(5..=64).contains(&w.shafts) {
                return Err(ApiError::range(
                    f("shafts"),
                    format!("satin shafts = {} is outside 5..=64", w.shafts),
                ));
            }
            let d = if w.r#move == 0 {
                Draft::satin_default(w.shafts as usize)
            } else {
                Draft::satin(w.shafts as usize, w.r#move as usize)
            };
            keep_colours(d.map_err(|e| ApiError::invalid(f("move"), e.message))?)
        }
        pb::WeaveKind::Basket => {
            if !(2..=32).contains(&w.basket_size) {
                return Err(ApiError::range(
                    f("basket_size"),
                    format!("basket_size = {} is outside 2..=32", w.basket_size),
                ));
            }
            keep_colours(Draft::basket(w.basket_size as usize)?)
        }
        pb::WeaveKind::Custom => draft_from_proto(
            w.custom
                .as_ref()
                .ok_or_else(|| ApiError::missing(f("custom")))?,
            &f("custom"),
        )?,
        pb::WeaveKind::Wif => {
            if w.wif.len() > MAX_WIF_BYTES {
                return Err(ApiError::new(
                    ErrorCode::TooLarge,
                    f("wif"),
                    format!("WIF text over {MAX_WIF_BYTES} bytes"),
                ));
            }
            twill_sim::parse_wif(&w.wif).map_err(|e| ApiError::invalid(f("wif"), e.to_string()))?
        }
        pb::WeaveKind::Ascii => keep_colours(
            Draft::from_ascii(&w.ascii).map_err(|e| ApiError::invalid(f("ascii"), e.message))?,
        ),
    })
}

fn directional(
    d: &pb::DirectionalMaterial,
    field: &str,
) -> ApiResult<twill_sim::DirectionalMaterial> {
    let f = |k: &str| format!("{field}.{k}");
    Ok(twill_sim::DirectionalMaterial {
        tensile_stiffness_n_per_m: number(
            d.tensile_stiffness_n_per_m,
            &f("tensile_stiffness_n_per_m"),
            1.0..=1e7,
        )?,
        shear_rigidity_n_per_m: number(
            d.shear_rigidity_n_per_m,
            &f("shear_rigidity_n_per_m"),
            1e-4..=1e6,
        )?,
        bend_rigidity_n_m: number(d.bend_rigidity_n_m, &f("bend_rigidity_n_m"), 1e-9..=1.0)?,
        stretch_damping_ratio: number(
            d.stretch_damping_ratio,
            &f("stretch_damping_ratio"),
            0.0..=2.0,
        )?,
        shear_damping_ratio: number(d.shear_damping_ratio, &f("shear_damping_ratio"), 0.0..=2.0)?,
        bend_damping_ratio: number(d.bend_damping_ratio, &f("bend_damping_ratio"), 0.0..=2.0)?,
        tear_strain: number(d.tear_strain, &f("tear_strain"), 1e-3..=100.0)?,
    })
}

fn create(c: &pb::CreateFabric) -> ApiResult<CreateCmd> {
    let preset_name = if c.preset.is_empty() {
        "cotton-plain"
    } else {
        c.preset.as_str()
    };
    let preset = twill_sim::preset(preset_name).ok_or_else(|| {
        ApiError::invalid(
            "create_fabric.preset",
            format!(
                "unknown preset {preset_name:?}; known: {}",
                twill_sim::PRESET_NAMES.join(", ")
            ),
        )
    })?;
    let m = count(c.warp_count, "create_fabric.warp_count")?;
    let n = count(c.weft_count, "create_fabric.weft_count")?;
    let spacing = if c.spacing_m == 0.0 {
        5e-3
    } else {
        number(c.spacing_m, "create_fabric.spacing_m", 1e-4..=0.1)?
    };
    let mut spec = FabricSpec::panel(&preset, m, n, spacing);
    if let Some(w) = &c.weave {
        spec.draft = weave(w, &preset.draft, "create_fabric.weave")?;
    }
    if let Some(o) = &c.material {
        let mat = &mut spec.material;
        if let Some(v) = o.mass_per_area_kg_m2 {
            mat.mass_per_area_kg_m2 =
                number(v, "create_fabric.material.mass_per_area_kg_m2", 0.005..=5.0)?;
        }
        if let Some(v) = o.friction {
            mat.friction = number(v, "create_fabric.material.friction", 0.0..=5.0)?;
        }
        if let Some(d) = &o.weft {
            mat.weft = directional(d, "create_fabric.material.weft")?;
        }
        if let Some(d) = &o.warp {
            mat.warp = directional(d, "create_fabric.material.warp")?;
        }
        if let Some(v) = o.interlace_stiffness_n_per_m {
            mat.interlace.stiffness_n_per_m = number(
                v,
                "create_fabric.material.interlace_stiffness_n_per_m",
                1.0..=1e9,
            )?;
        }
        if let Some(v) = o.interlace_damping_ratio {
            mat.interlace.damping_ratio = number(
                v,
                "create_fabric.material.interlace_damping_ratio",
                0.0..=2.0,
            )?;
        }
    }
    let pl = c.placement.unwrap_or_default();
    let origin = match &pl.origin {
        Some(o) => point(o, "create_fabric.placement.origin")?,
        None => Vec3::new(0.0, 1.5, 0.0),
    };
    spec.placement = match known::<pb::PlacementKind>(pl.kind, "create_fabric.placement.kind")? {
        pb::PlacementKind::Unspecified | pb::PlacementKind::Hanging => Placement::hanging(origin),
        pb::PlacementKind::Flat => Placement::flat(origin),
        pb::PlacementKind::Custom => Placement {
            translation: origin,
            rotation: quat(&pl.rotation, "create_fabric.placement.rotation")?,
        },
    };
    let model = match known::<pb::Model>(c.model, "create_fabric.model")? {
        pb::Model::Single => Model::Single,
        _ => Model::Pair,
    };
    spec.validate()
        .map_err(|e| ApiError::invalid(format!("create_fabric.{}", e.field), e.message))?;
    Ok(CreateCmd {
        name: name(&c.name, "create_fabric.name")?,
        preset: preset_name.to_owned(),
        model,
        spec,
        pin_edge: edge(c.pin_edge, "create_fabric.pin_edge")?,
    })
}

pub fn wind(w: &pb::Wind, field: &str) -> ApiResult<Wind> {
    let wind = Wind {
        // No velocity: still air.
        velocity: match &w.velocity {
            Some(v) => point(v, &format!("{field}.velocity"))?,
            None => Vec3::ZERO,
        },
        gust_amplitude: w.gust_amplitude,
        gust_frequency_hz: w.gust_frequency_hz,
        turbulence: w.turbulence,
        turbulence_scale_m: w.turbulence_scale_m,
    };
    wind.validate().map_err(|e| {
        let mut a = ApiError::from(e);
        a.field = a.field.replacen("wind", field, 1);
        a
    })?;
    Ok(wind)
}

pub fn collider(c: &pb::Collider, field: &str) -> ApiResult<Collider> {
    use pb::collider::Shape as S;
    let f = |k: &str| format!("{field}.{k}");
    let radius = |r: f32, k: &str| number(r, &f(k), 1e-4..=MAX_COORD_M);
    let shape = match c
        .shape
        .as_ref()
        .ok_or_else(|| ApiError::missing(f("shape")))?
    {
        S::Plane(p) => {
            let normal = vec3(&p.normal, &f("plane.normal"))?;
            if normal.length() < 1e-6 {
                return Err(ApiError::invalid(f("plane.normal"), "plane normal is zero"));
            }
            Shape::Plane {
                point: vec3(&p.point, &f("plane.point"))?,
                normal: normal.normalize(),
            }
        }
        S::Sphere(s) => Shape::Sphere {
            center: vec3(&s.center, &f("sphere.center"))?,
            radius: radius(s.radius, "sphere.radius")?,
        },
        S::Capsule(s) => Shape::Capsule {
            a: vec3(&s.a, &f("capsule.a"))?,
            b: vec3(&s.b, &f("capsule.b"))?,
            radius: radius(s.radius, "capsule.radius")?,
        },
        S::Box(b) => {
            let half = vec3(&b.half_extents, &f("box.half_extents"))?;
            if half.min_element() <= 0.0 {
                return Err(ApiError::range(
                    f("box.half_extents"),
                    "every half extent must be > 0",
                ));
            }
            Shape::Box {
                center: vec3(&b.center, &f("box.center"))?,
                half_extents: half,
                rotation: quat(&b.rotation, &f("box.rotation"))?,
            }
        }
    };
    let collider = Collider {
        shape,
        thickness_m: number(c.thickness_m, &f("thickness_m"), 0.0..=1.0)?,
        friction: number(c.friction, &f("friction"), 0.0..=5.0)?,
    };
    collider.validate()?;
    Ok(collider)
}

pub fn collider_to_proto(c: &Collider) -> pb::Collider {
    use pb::collider::Shape as S;
    let v = |v: Vec3| {
        Some(pb::Vec3 {
            x: v.x,
            y: v.y,
            z: v.z,
        })
    };
    let shape = match c.shape {
        Shape::Plane { point, normal } => S::Plane(pb::Plane {
            point: v(point),
            normal: v(normal),
        }),
        Shape::Sphere { center, radius } => S::Sphere(pb::Sphere {
            center: v(center),
            radius,
        }),
        Shape::Capsule { a, b, radius } => S::Capsule(pb::Capsule {
            a: v(a),
            b: v(b),
            radius,
        }),
        Shape::Box {
            center,
            half_extents,
            rotation,
        } => S::Box(pb::Box {
            center: v(center),
            half_extents: v(half_extents),
            rotation: Some(pb::Quat {
                x: rotation.x,
                y: rotation.y,
                z: rotation.z,
                w: rotation.w,
            }),
        }),
    };
    pb::Collider {
        shape: Some(shape),
        thickness_m: c.thickness_m,
        friction: c.friction,
    }
}

pub fn wind_to_proto(w: &Wind) -> pb::Wind {
    pb::Wind {
        velocity: Some(pb::Vec3 {
            x: w.velocity.x,
            y: w.velocity.y,
            z: w.velocity.z,
        }),
        gust_amplitude: w.gust_amplitude,
        gust_frequency_hz: w.gust_frequency_hz,
        turbulence: w.turbulence,
        turbulence_scale_m: w.turbulence_scale_m,
    }
}

fn links(l: Option<&pb::Links>, field: &str) -> ApiResult<LinkIndices> {
    let l = l.ok_or_else(|| ApiError::missing(field))?;
    if l.weft.is_empty() && l.warp.is_empty() {
        return Err(ApiError::missing(format!("{field}.weft")));
    }
    const MAX: usize = 1 << 22;
    if l.weft.len() + l.warp.len() > MAX {
        return Err(ApiError::new(
            ErrorCode::TooLarge,
            field,
            format!("more than {MAX} links"),
        ));
    }
    Ok(LinkIndices {
        weft: l.weft.clone(),
        warp: l.warp.clone(),
    })
}

/// Checks a decoded message and turns it into a [`Command`].
pub fn validate(msg: &pb::ClientMessage) -> ApiResult<Command> {
    let cmd = msg
        .command
        .as_ref()
        .ok_or_else(|| ApiError::missing("command"))?;
    Ok(match cmd {
        Pb::CreateFabric(c) => Command::CreateFabric(Box::new(create(c)?)),
        Pb::RemoveFabric(c) => Command::RemoveFabric(c.fabric_id),
        Pb::SetWind(c) => Command::SetWind(wind(
            c.wind
                .as_ref()
                .ok_or_else(|| ApiError::missing("set_wind.wind"))?,
            "set_wind.wind",
        )?),
        Pb::Pin(c) => {
            let which = match known::<pb::PinWhich>(c.which, "pin.which")? {
                pb::PinWhich::Unspecified | pb::PinWhich::Pair => PinWhich::Pair,
                pb::PinWhich::Weft => PinWhich::Weft,
                pb::PinWhich::Warp => PinWhich::Warp,
            };
            let target = c
                .target
                .as_ref()
                .map(|t| point(t, "pin.target"))
                .transpose()?;
            Command::Pin(PinCmd {
                fabric: c.fabric_id,
                s: c.s,
                t: c.t,
                which,
                target,
                edge: edge(c.edge, "pin.edge")?,
            })
        }
        Pb::MovePin(c) => Command::MovePin {
            fabric: c.fabric_id,
            pin: c.pin_id,
            target: vec3(&c.target, "move_pin.target")?,
        },
        Pb::Unpin(c) => {
            if c.pin_ids.is_empty() {
                return Err(ApiError::missing("unpin.pin_ids"));
            }
            Command::Unpin {
                fabric: c.fabric_id,
                pins: c.pin_ids.clone(),
            }
        }
        Pb::Tear(c) => match c
            .how
            .as_ref()
            .ok_or_else(|| ApiError::missing("tear.how"))?
        {
            pb::tear::How::Cut(cut) => {
                let n = cut.points.len();
                if !(2..=twill_sim::cut::MAX_CUT_POINTS).contains(&n) {
                    return Err(ApiError::range(
                        "tear.cut.points",
                        format!(
                            "a cut has 2..={} points, not {n}",
                            twill_sim::cut::MAX_CUT_POINTS
                        ),
                    ));
                }
                let points = cut
                    .points
                    .iter()
                    .enumerate()
                    .map(|(i, p)| point(p, &format!("tear.cut.points[{i}]")))
                    .collect::<ApiResult<Vec<_>>>()?;
                let direction = cut
                    .direction
                    .as_ref()
                    .map(|d| point(d, "tear.cut.direction"))
                    .transpose()?;
                if direction.is_some_and(|d| d.length() < 1e-6) {
                    return Err(ApiError::invalid(
                        "tear.cut.direction",
                        "blade direction is zero",
                    ));
                }
                Command::Cut {
                    fabric: c.fabric_id,
                    cut: Cut { points, direction },
                }
            }
            pb::tear::How::Links(l) => Command::TearLinks {
                fabric: c.fabric_id,
                links: links(Some(l), "tear.links")?,
            },
        },
        Pb::Mend(c) => Command::Mend {
            fabric: c.fabric_id,
            links: links(c.links.as_ref(), "mend.links")?,
        },
        Pb::EditWeave(c) => {
            let edit = match c
                .edit
                .as_ref()
                .ok_or_else(|| ApiError::missing("edit_weave.edit"))?
            {
                // Colours of a replaced weave are kept by the session (it knows the old draft).
                pb::edit_weave::Edit::Weave(w) => WeaveEdit::Replace {
                    draft: weave(w, &Draft::plain(), "edit_weave.weave")?,
                    keep_colours: !matches!(w.kind, k if k == pb::WeaveKind::Custom as i32 || k == pb::WeaveKind::Wif as i32),
                },
                pb::edit_weave::Edit::Region(r) => {
                    if r.width == 0
                        || r.height == 0
                        || r.width as usize > twill_sim::spec::MAX_YARNS
                        || r.height as usize > twill_sim::spec::MAX_YARNS
                    {
                        return Err(ApiError::range(
                            "edit_weave.region.width",
                            format!(
                                "a region of {}×{} is empty or larger than a fabric",
                                r.width, r.height
                            ),
                        ));
                    }
                    if r.warp_up.len() != (r.width * r.height) as usize {
                        return Err(ApiError::invalid(
                            "edit_weave.region.warp_up",
                            format!(
                                "{} bytes for a {}×{} region",
                                r.warp_up.len(),
                                r.width,
                                r.height
                            ),
                        ));
                    }
                    WeaveEdit::Region {
                        s0: r.s0,
                        t0: r.t0,
                        width: r.width,
                        height: r.height,
                        warp_up: r.warp_up.to_vec(),
                    }
                }
            };
            Command::EditWeave {
                fabric: c.fabric_id,
                edit,
            }
        }
        Pb::AddCollider(c) => Command::AddCollider(collider(
            c.collider
                .as_ref()
                .ok_or_else(|| ApiError::missing("add_collider.collider"))?,
            "add_collider.collider",
        )?),
        Pb::MoveCollider(c) => Command::MoveCollider(
            c.collider_id,
            collider(
                c.collider
                    .as_ref()
                    .ok_or_else(|| ApiError::missing("move_collider.collider"))?,
                "move_collider.collider",
            )?,
        ),
        Pb::RemoveCollider(c) => Command::RemoveCollider(c.collider_id),
        Pb::Reset(c) => Command::Reset((c.fabric_id != 0).then_some(c.fabric_id)),
        Pb::Pause(_) => Command::Pause,
        Pb::Resume(_) => Command::Resume,
        Pb::Step(c) => {
            if !(1..=MAX_STEP_TICKS).contains(&c.ticks) {
                return Err(ApiError::range(
                    "step.ticks",
                    format!("step.ticks = {} is outside 1..={MAX_STEP_TICKS}", c.ticks),
                ));
            }
            Command::Step(c.ticks)
        }
        Pb::SetTickRate(c) => {
            Command::SetTickRate(number(c.rate_hz, "set_tick_rate.rate_hz", TICK_RATE_RANGE)?)
        }
        Pb::Camera(c) => Command::Camera {
            eye: vec3(&c.eye, "camera.eye")?,
            target: vec3(&c.target, "camera.target")?,
            fov_y_rad: number(c.fov_y_rad, "camera.fov_y_rad", 0.0..=std::f32::consts::PI)?,
        },
        Pb::Subscribe(c) => {
            let geometry = match known::<pb::StreamKind>(c.kind, "subscribe.kind")? {
                pb::StreamKind::Geometry => Some(geometry_sub(c.geometry.as_ref())?),
                _ => None,
            };
            Command::Subscribe {
                fabrics: c.fabric_ids.clone(),
                rate_hz: number(c.rate_hz, "subscribe.rate_hz", 0.0..=240.0)?,
                geometry,
            }
        }
        Pb::Unsubscribe(c) => Command::Unsubscribe {
            fabrics: c.fabric_ids.clone(),
        },
        Pb::AttachRerun(c) => Command::AttachRerun(attach_rerun(c)?),
        Pb::DetachRerun(_) => Command::DetachRerun,
    })
}

fn attach_rerun(c: &pb::AttachRerun) -> ApiResult<RerunAttach> {
    use pb::attach_rerun::Target as T;
    use twill_sim::tessellate::Scale;
    let target = match c
        .target
        .as_ref()
        .ok_or_else(|| ApiError::missing("attach_rerun.target"))?
    {
        T::ConnectUrl(url) => {
            twill_rerun::Target::Connect { url: url.clone() }
                .validate()
                .map_err(|e| ApiError::invalid("attach_rerun.connect_url", e.to_string()))?;
            RerunWhere::Connect(url.clone())
        }
        T::ServePort(port) => {
            if !(1024..=65535).contains(port) {
                return Err(ApiError::range(
                    "attach_rerun.serve_port",
                    format!("port {port} is outside 1024..=65535"),
                ));
            }
            RerunWhere::ServePort(*port as u16)
        }
        T::SaveFile(name) => {
            let plain = !name.is_empty()
                && name.len() <= 128
                && !name.starts_with('.')
                && name
                    .chars()
                    .all(|ch| ch.is_ascii_alphanumeric() || "-_.".contains(ch));
            if !plain || !name.ends_with(".rrd") {
                return Err(ApiError::invalid(
                    "attach_rerun.save_file",
                    format!(
                        "{name:?} is not a plain file name ending in .rrd (letters, digits, - _ . only)"
                    ),
                ));
            }
            RerunWhere::SaveFile(name.clone())
        }
    };
    let scale = match known::<pb::Scale>(c.scale, "attach_rerun.scale")? {
        _ if c.particles_only => None,
        pb::Scale::Unspecified | pb::Scale::Panel => Some(Scale::Panel),
        pb::Scale::Yarn => Some(Scale::Yarn),
        pb::Scale::Fiber => Some(Scale::Fiber),
    };
    if c.every > 600 {
        return Err(ApiError::range(
            "attach_rerun.every",
            format!("every = {} is outside 0..=600", c.every),
        ));
    }
    let color_by = if c.color_by_strain {
        twill_rerun::ColorBy::Strain
    } else {
        twill_rerun::ColorBy::Yarn
    };
    Ok(RerunAttach {
        target,
        options: twill_rerun::Options {
            scale,
            color_by,
            every: c.every.max(1),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn msg(command: Pb) -> pb::ClientMessage {
        pb::ClientMessage {
            seq: 1,
            command: Some(command),
        }
    }

    #[test]
    fn unknown_enum_values_are_refused_by_name() {
        let e = validate(&msg(Pb::Pin(pb::Pin {
            fabric_id: 1,
            which: 99,
            ..Default::default()
        })))
        .unwrap_err();
        assert_eq!(
            (e.code, e.field.as_str()),
            (ErrorCode::InvalidArgument, "pin.which")
        );
        let e = validate(&msg(Pb::CreateFabric(pb::CreateFabric {
            warp_count: 8,
            weft_count: 8,
            model: 7,
            ..Default::default()
        })))
        .unwrap_err();
        assert_eq!(e.field, "create_fabric.model");
    }

    #[test]
    fn non_finite_numbers_are_refused_by_name() {
        let nan = Some(pb::Vec3 {
            x: f32::NAN,
            y: 0.0,
            z: 0.0,
        });
        let e = validate(&msg(Pb::MovePin(pb::MovePin {
            fabric_id: 1,
            pin_id: 1,
            target: nan,
        })))
        .unwrap_err();
        assert_eq!(
            (e.code, e.field.as_str()),
            (ErrorCode::InvalidArgument, "move_pin.target")
        );
        let inf = pb::Wind {
            velocity: Some(pb::Vec3 {
                x: f32::INFINITY,
                y: 0.0,
                z: 0.0,
            }),
            ..Default::default()
        };
        let e = validate(&msg(Pb::SetWind(pb::SetWind { wind: Some(inf) }))).unwrap_err();
        assert_eq!(e.field, "set_wind.wind.velocity");
        let e = validate(&msg(Pb::SetTickRate(pb::SetTickRate { rate_hz: 0.5 }))).unwrap_err();
        assert_eq!(
            (e.code, e.field.as_str()),
            (ErrorCode::OutOfRange, "set_tick_rate.rate_hz")
        );
    }

    #[test]
    fn a_fabric_needs_a_known_preset_and_a_valid_size() {
        let e = validate(&msg(Pb::CreateFabric(pb::CreateFabric {
            warp_count: 2,
            weft_count: 8,
            ..Default::default()
        })))
        .unwrap_err();
        assert_eq!(e.field, "create_fabric.warp_count");
        let e = validate(&msg(Pb::CreateFabric(pb::CreateFabric {
            warp_count: 8,
            weft_count: 8,
            preset: "tweed".into(),
            ..Default::default()
        })))
        .unwrap_err();
        assert!(e.message.contains("denim-twill"), "{e}");
        let ok = validate(&msg(Pb::CreateFabric(pb::CreateFabric {
            warp_count: 8,
            weft_count: 8,
            weave: Some(pb::Weave {
                kind: pb::WeaveKind::Twill as i32,
                over: 2,
                under: 1,
                ..Default::default()
            }),
            ..Default::default()
        })))
        .unwrap();
        let Command::CreateFabric(c) = ok else {
            panic!()
        };
        assert_eq!(c.spec.draft.ends(), 3);
    }

    #[test]
    fn malformed_bytes_are_malformed() {
        assert_eq!(
            decode(&[0xff, 0xff, 0xff]).unwrap_err().code,
            ErrorCode::Malformed
        );
    }

    proptest! {
        // Whatever bytes arrive, decoding and validation answer without
        // panicking, and every refusal carries a message.
        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
            match decode(&bytes) {
                Ok(m) => { if let Err(e) = validate(&m) { prop_assert!(!e.message.is_empty()); } }
                Err(e) => prop_assert_eq!(e.code, ErrorCode::Malformed),
            }
        }

        // Well-formed messages with arbitrary field values: validation either
        // accepts or names a field.
        #[test]
        fn arbitrary_commands_validate_or_name_a_field(
            which in any::<i32>(), s in any::<u32>(), x in any::<f32>(), y in any::<f32>(), rate in any::<f32>(), ticks in any::<u32>(), kind in any::<i32>(), n in any::<u32>(),
        ) {
            let cmds = [
                Pb::Pin(pb::Pin { fabric_id: 1, s, t: s, which, target: Some(pb::Vec3 { x, y, z: 0.0 }), edge: which }),
                Pb::SetTickRate(pb::SetTickRate { rate_hz: rate }),
                Pb::Step(pb::Step { ticks }),
                Pb::CreateFabric(pb::CreateFabric { warp_count: n % 5000, weft_count: s % 5000, spacing_m: x, weave: Some(pb::Weave { kind, over: ticks % 70, under: s % 70, shafts: n % 70, r#move: ticks % 70, basket_size: n % 40, ..Default::default() }), ..Default::default() }),
                Pb::AddCollider(pb::AddCollider { collider: Some(pb::Collider { shape: Some(pb::collider::Shape::Sphere(pb::Sphere { center: Some(pb::Vec3 { x, y, z: x }), radius: y })), thickness_m: rate, friction: x }) }),
                Pb::Camera(pb::Camera { eye: Some(pb::Vec3 { x, y, z: 1.0 }), target: None, fov_y_rad: rate }),
            ];
            for c in cmds {
                let m = msg(c);
                let bytes = m.encode_to_vec();
                let back = decode(&bytes).unwrap();
                prop_assert_eq!(&back, &m);
                if let Err(e) = validate(&back) {
                    prop_assert!(!e.field.is_empty(), "{}", e);
                    prop_assert!(!e.message.is_empty());
                }
            }
        }
    }
}
