//! [`validate`]: a decoded message checked and turned into a [`Command`].

use twill_proto::v1 as pb;
use twill_sim::{Cut, Draft, PinWhich};

use pb::ErrorCode;
use pb::client_message::Command as Pb;

use super::*;

/// Most vertices a geometry frame may be asked for.
pub const MAX_VERTEX_BUDGET: u32 = 5_000_000;

pub(super) fn geometry_sub(g: Option<&pb::GeometryOptions>) -> ApiResult<GeometrySub> {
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

pub(super) fn links(l: Option<&pb::Links>, field: &str) -> ApiResult<LinkIndices> {
    let l = l.ok_or_else(|| ApiError::missing(field))?;
    if l.weft.is_empty() && l.warp.is_empty() && l.seam.is_empty() {
        return Err(ApiError::missing(format!("{field}.weft")));
    }
    const MAX: usize = 1 << 22;
    if l.weft.len() + l.warp.len() + l.seam.len() > MAX {
        return Err(ApiError::new(
            ErrorCode::TooLarge,
            field,
            format!("more than {MAX} links"),
        ));
    }
    Ok(LinkIndices {
        weft: l.weft.clone(),
        warp: l.warp.clone(),
        seam: l.seam.clone(),
    })
}

/// `Pin`: a weave point (or an edge) and which particles.
fn pin(c: &pb::Pin) -> ApiResult<PinCmd> {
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
    Ok(PinCmd {
        fabric: c.fabric_id,
        s: c.s,
        t: c.t,
        which,
        target,
        edge: edge(c.edge, "pin.edge")?,
    })
}

/// `Tear`: a cut stroke, or links by index.
fn tear(c: &pb::Tear) -> ApiResult<Command> {
    match c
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
            Ok(Command::Cut {
                fabric: c.fabric_id,
                cut: Cut {
                    points,
                    direction,
                    max_work: None,
                },
            })
        }
        pb::tear::How::Links(l) => Ok(Command::TearLinks {
            fabric: c.fabric_id,
            links: links(Some(l), "tear.links")?,
        }),
    }
}

/// `EditWeave`: a new weave, or a region of crossings.
fn edit_weave(c: &pb::EditWeave) -> ApiResult<Command> {
    let edit = match c
        .edit
        .as_ref()
        .ok_or_else(|| ApiError::missing("edit_weave.edit"))?
    {
        // Colours of a replaced weave are kept by the session (it knows the old draft).
        pb::edit_weave::Edit::Weave(w) => {
            let (draft, warnings) = weave_read(w, &Draft::plain(), "edit_weave.weave")?;
            WeaveEdit::Replace {
                draft,
                keep_colours: !matches!(w.kind, k if k == pb::WeaveKind::Custom as i32 || k == pb::WeaveKind::Wif as i32),
                warnings,
            }
        }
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
    Ok(Command::EditWeave {
        fabric: c.fabric_id,
        edit,
    })
}

/// `Subscribe`: particle frames or geometry, at a rate.
fn subscribe(c: &pb::Subscribe) -> ApiResult<Command> {
    let geometry = match known::<pb::StreamKind>(c.kind, "subscribe.kind")? {
        pb::StreamKind::Geometry => Some(geometry_sub(c.geometry.as_ref())?),
        _ => None,
    };
    if c.fit_map && geometry.is_some() {
        return Err(ApiError::invalid(
            "subscribe.fit_map",
            "fit maps come with particle frames (kind PARTICLES), not geometry",
        ));
    }
    Ok(Command::Subscribe {
        fabrics: c.fabric_ids.clone(),
        rate_hz: number(c.rate_hz, "subscribe.rate_hz", 0.0..=240.0)?,
        geometry,
        fit_map: c.fit_map,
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
        Pb::Pin(c) => Command::Pin(pin(c)?),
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
        Pb::Tear(c) => tear(c)?,
        Pb::Mend(c) => Command::Mend {
            fabric: c.fabric_id,
            links: links(c.links.as_ref(), "mend.links")?,
        },
        Pb::EditWeave(c) => edit_weave(c)?,
        Pb::AddCollider(c) => Command::AddCollider(collider_spec(
            c.collider
                .as_ref()
                .ok_or_else(|| ApiError::missing("add_collider.collider"))?,
            "add_collider.collider",
        )?),
        Pb::MoveCollider(c) => Command::MoveCollider(
            c.collider_id,
            collider_spec(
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
        Pb::Subscribe(c) => subscribe(c)?,
        Pb::Unsubscribe(c) => Command::Unsubscribe {
            fabrics: c.fabric_ids.clone(),
        },
        Pb::AttachRerun(c) => Command::AttachRerun(attach_rerun(c)?),
        Pb::DetachRerun(_) => Command::DetachRerun,
        Pb::AddBody(c) => super::body::add_body(c)?,
        Pb::RemoveBody(c) => super::body::remove_body(c)?,
        Pb::SetContact(c) => Command::SetContact {
            fabric: c.fabric_id,
            contact: super::contact(c.contact.as_ref(), "set_contact.contact")?,
        },
        Pb::PoseBody(c) => super::pose::pose_body(c)?,
        Pb::CreateGarment(c) => Command::CreateFabric(Box::new(super::garment::create_garment(c)?)),
    })
}

pub(super) fn attach_rerun(c: &pb::AttachRerun) -> ApiResult<RerunAttach> {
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
