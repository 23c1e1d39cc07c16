//! `CreateFabric` and weaves: the fabric's spec, material and draft, checked.

use glam::Vec3;
use twill_proto::v1 as pb;
use twill_sim::{Draft, FabricSpec, Model, Placement, TwillDirection};

use pb::ErrorCode;

use super::*;

pub(super) fn colours(v: &[u32], len: usize, field: &str) -> ApiResult<Vec<twill_sim::Rgb>> {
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

/// A weave message as a draft; `base` gives the colours a generated weave
/// keeps (the preset's).
pub fn weave(w: &pb::Weave, base: &Draft, field: &str) -> ApiResult<Draft> {
    weave_read(w, base, field).map(|(draft, _)| draft)
}

/// [`weave`], with what a lenient reading accepted (a WIF file's liberties,
/// each `FIELD: [SECTION] key: what`).
pub fn weave_read(w: &pb::Weave, base: &Draft, field: &str) -> ApiResult<(Draft, Vec<String>)> {
    if known::<pb::WeaveKind>(w.kind, &format!("{field}.kind"))? == pb::WeaveKind::Wif {
        if w.wif.len() > MAX_WIF_BYTES {
            return Err(ApiError::new(
                ErrorCode::TooLarge,
                format!("{field}.wif"),
                format!("WIF text over {MAX_WIF_BYTES} bytes"),
            ));
        }
        let read = twill_sim::import_wif(&w.wif)
            .map_err(|e| ApiError::invalid(format!("{field}.wif"), e.to_string()))?;
        let warnings = read
            .warnings
            .iter()
            .map(|x| format!("{field}.wif: {x}"))
            .collect();
        return Ok((read.draft, warnings));
    }
    generated(w, base, field).map(|d| (d, Vec::new()))
}

/// Every weave kind but WIF.
fn generated(w: &pb::Weave, base: &Draft, field: &str) -> ApiResult<Draft> {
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
        pb::WeaveKind::Wif => unreachable!("weave_read reads WIF"),
        pb::WeaveKind::Ascii => keep_colours(
            Draft::from_ascii(&w.ascii).map_err(|e| ApiError::invalid(f("ascii"), e.message))?,
        ),
    })
}

pub(super) fn directional(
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

/// `CreateFabric.outline`'s x, y pairs; `None` where empty. The polygon
/// itself is checked with the spec (`twill_sim::clip`).
fn outline(xy: &[f32]) -> ApiResult<Option<Vec<[f32; 2]>>> {
    let field = "create_fabric.outline";
    if xy.is_empty() {
        return Ok(None);
    }
    if !xy.len().is_multiple_of(2) {
        return Err(ApiError::invalid(
            field,
            format!("{} values: x, y pairs", xy.len()),
        ));
    }
    let most = twill_sim::clip::MAX_OUTLINE_POINTS;
    if xy.len() > 2 * most {
        return Err(ApiError::range(
            field,
            format!("{} points; at most {most}", xy.len() / 2),
        ));
    }
    if let Some(i) = xy.iter().position(|v| !(v.is_finite() && v.abs() <= 100.0)) {
        return Err(ApiError::range(
            field,
            format!("value {i} is {}: not a length within 100 m", xy[i]),
        ));
    }
    Ok(Some(xy.chunks_exact(2).map(|p| [p[0], p[1]]).collect()))
}

/// The preset a command names under `field` ("cotton-plain" where it
/// names none), and the name.
pub(super) fn preset_named<'a>(
    name: &'a str,
    field: &str,
) -> ApiResult<(&'a str, twill_sim::Preset)> {
    let name = if name.is_empty() {
        "cotton-plain"
    } else {
        name
    };
    let preset = twill_sim::preset(name).ok_or_else(|| {
        ApiError::invalid(
            field,
            format!(
                "unknown preset {name:?}; known: {}",
                twill_sim::PRESET_NAMES.join(", ")
            ),
        )
    })?;
    Ok((name, preset))
}

pub(super) fn create(c: &pb::CreateFabric) -> ApiResult<CreateCmd> {
    let (preset_name, preset) = preset_named(&c.preset, "create_fabric.preset")?;
    let m = count(c.warp_count, "create_fabric.warp_count")?;
    let n = count(c.weft_count, "create_fabric.weft_count")?;
    let spacing = if c.spacing_m == 0.0 {
        5e-3
    } else {
        number(c.spacing_m, "create_fabric.spacing_m", 1e-4..=0.1)?
    };
    let mut spec = FabricSpec::panel(&preset, m, n, spacing);
    let mut warnings = Vec::new();
    if let Some(w) = &c.weave {
        (spec.draft, warnings) = weave_read(w, &preset.draft, "create_fabric.weave")?;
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
    spec.outline = outline(&c.outline)?;
    spec.validate()
        .map_err(|e| ApiError::invalid(format!("create_fabric.{}", e.field), e.message))?;
    Ok(CreateCmd {
        name: name(&c.name, "create_fabric.name")?,
        preset: preset_name.to_owned(),
        model,
        spec,
        pin_edge: edge(c.pin_edge, "create_fabric.pin_edge")?,
        contact: super::contact(c.contact.as_ref(), "create_fabric.contact")?,
        warnings,
    })
}
