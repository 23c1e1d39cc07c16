//! Sewing patterns in the GarmentCode / sewing-pattern JSON format
//! ("specification" files, `../shared/DESIGN.md` §8): panels with 2D
//! outlines of straight, Bézier and arc edges, placed in 3D, and the
//! stitches that pair their edges. This file reads and checks the format;
//! `geometry.rs` flattens the outlines (lyon_geom), checks them (geo) and
//! places them; `fabric.rs` makes a panel a fabric cut to its outline.
//!
//! Read as the format is written in the wild: `curvature` in its older
//! `[cx, cy]` form and its typed form, relative to the edge or (where
//! `properties.curvature_coords` is `"absolute"`, as some exporters write)
//! in panel coordinates, `properties.units_in_meter` 100 (centimetres) or
//! 300, `properties` at the top or inside `pattern`, optional `label`s, a
//! stitch's optional third element `"right_wrong"`, and any other keys
//! ignored. Bad input is
//! refused with the path of the field: `panels.front.edges[2].curvature`,
//! `stitches[1][0].edge`.

mod fabric;
mod garment;
mod geometry;

pub use garment::SEW_SECONDS;
pub use geometry::{MAX_STITCH_RATIO, Outline};

use serde_json::Value;

/// A whole pattern, lengths in its own units (`units_in_meter` per metre).
#[derive(Clone, Debug, PartialEq)]
pub struct Pattern {
    pub units_in_meter: f64,
    /// In the file's `panel_order` where it has one (panels it does not
    /// name after, by name), else by name.
    pub panels: Vec<Panel>,
    pub stitches: Vec<Stitch>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    pub name: String,
    pub vertices: Vec<[f64; 2]>,
    /// One closed loop, in order.
    pub edges: Vec<PanelEdge>,
    pub translation: [f64; 3],
    /// Degrees about x, y, z, applied as `Rz·Ry·Rx`.
    pub rotation_deg: [f64; 3],
    pub label: Option<String>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct PanelEdge {
    pub endpoints: [usize; 2],
    pub curve: Curve,
    /// The interface it belongs to (a waist, an armhole).
    pub label: Option<String>,
}

/// An edge's shape; control points in coordinates relative to the edge:
/// `start + cx·(end − start) + cy·perp(end − start)`, `perp(dx, dy) = (−dy, dx)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Curve {
    Straight,
    Quadratic([f64; 2]),
    Cubic([[f64; 2]; 2]),
    /// An SVG-style arc; `radius` in pattern units; `right`: it bulges to
    /// the right of the edge's direction.
    Circle {
        radius: f64,
        large_arc: bool,
        right: bool,
    },
}

/// One edge of one panel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EdgeRef {
    pub panel: String,
    pub edge: usize,
}

/// Two edges sewn together: the end of `a` to the start of `b`, or start
/// to start where `right_wrong`.
#[derive(Clone, Debug, PartialEq)]
pub struct Stitch {
    pub a: EdgeRef,
    pub b: EdgeRef,
    pub right_wrong: bool,
}

/// A pattern refused: the field's path and what is wrong with it.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{at}: {message}")]
pub struct PatternError {
    pub at: String,
    pub message: String,
}

pub(crate) fn refuse<T>(
    at: impl Into<String>,
    message: impl Into<String>,
) -> Result<T, PatternError> {
    Err(PatternError {
        at: at.into(),
        message: message.into(),
    })
}

/// Reads a pattern file's text and checks it: JSON, the fields, closed
/// outlines that do not cross themselves, and stitches that name edges
/// that exist and whose lengths are within [`MAX_STITCH_RATIO`].
pub fn parse_pattern(text: &str) -> Result<Pattern, PatternError> {
    let root: Value =
        serde_json::from_str(text).or_else(|e| refuse("(file)", format!("not JSON: {e}")))?;
    let properties = root
        .get("properties")
        .or_else(|| root.pointer("/pattern/properties"));
    let units_in_meter = match properties.and_then(|p| p.get("units_in_meter")) {
        None => 100.0,
        Some(v) => positive(v, "properties.units_in_meter")?,
    };
    let absolute = match properties.and_then(|p| p.get("curvature_coords")) {
        None => false,
        Some(Value::String(c)) if c == "relative" => false,
        Some(Value::String(c)) if c == "absolute" => true,
        Some(other) => {
            return refuse(
                "properties.curvature_coords",
                format!("{other} is not \"relative\" or \"absolute\""),
            );
        }
    };
    let Some(pattern) = root.get("pattern").and_then(Value::as_object) else {
        return refuse("pattern", "missing, or not an object");
    };
    let Some(panels) = pattern.get("panels").and_then(Value::as_object) else {
        return refuse(
            "pattern.panels",
            "missing, or not an object keyed by panel name",
        );
    };
    if panels.is_empty() {
        return refuse("pattern.panels", "no panels");
    }
    let mut panels = panels
        .iter()
        .map(|(name, p)| panel(name, p, absolute))
        .collect::<Result<Vec<_>, _>>()?;
    if let Some(order) = pattern.get("panel_order").and_then(Value::as_array) {
        let rank = |name: &str| {
            order
                .iter()
                .position(|o| o.as_str() == Some(name))
                .unwrap_or(usize::MAX)
        };
        panels.sort_by_key(|p| rank(&p.name));
    }
    let stitches = match pattern.get("stitches") {
        None => Vec::new(),
        Some(Value::Array(s)) => s
            .iter()
            .enumerate()
            .map(|(i, s)| stitch(i, s, &panels))
            .collect::<Result<_, _>>()?,
        Some(_) => return refuse("pattern.stitches", "not an array"),
    };
    let p = Pattern {
        units_in_meter,
        panels,
        stitches,
    };
    p.check_geometry()?;
    Ok(p)
}

fn number(v: &Value, at: &str) -> Result<f64, PatternError> {
    match v.as_f64() {
        Some(x) if x.is_finite() => Ok(x),
        _ => refuse(at, format!("{v} is not a finite number")),
    }
}

fn positive(v: &Value, at: &str) -> Result<f64, PatternError> {
    let x = number(v, at)?;
    if x <= 0.0 {
        return refuse(at, format!("{x} must be above 0"));
    }
    Ok(x)
}

fn numbers<const N: usize>(v: &Value, at: &str) -> Result<[f64; N], PatternError> {
    let Some(a) = v.as_array().filter(|a| a.len() == N) else {
        return refuse(at, format!("{v} is not an array of {N} numbers"));
    };
    let mut out = [0.0; N];
    for (i, x) in a.iter().enumerate() {
        out[i] = number(x, &format!("{at}[{i}]"))?;
    }
    Ok(out)
}

fn label(v: &Value, at: &str) -> Result<Option<String>, PatternError> {
    match v.get("label") {
        None | Some(Value::Null) => Ok(None),
        Some(Value::String(s)) => Ok(Some(s.clone())),
        Some(other) => refuse(format!("{at}.label"), format!("{other} is not a string")),
    }
}

fn panel(name: &str, v: &Value, absolute: bool) -> Result<Panel, PatternError> {
    let at = format!("panels.{name}");
    let vertices = match v.get("vertices").and_then(Value::as_array) {
        Some(vs) if vs.len() >= 2 => vs
            .iter()
            .enumerate()
            .map(|(i, p)| numbers::<2>(p, &format!("{at}.vertices[{i}]")))
            .collect::<Result<Vec<_>, _>>()?,
        _ => return refuse(format!("{at}.vertices"), "missing, or fewer than 2"),
    };
    let Some(edges) = v
        .get("edges")
        .and_then(Value::as_array)
        .filter(|e| e.len() >= 2)
    else {
        return refuse(format!("{at}.edges"), "missing, or fewer than 2");
    };
    let edges = edges
        .iter()
        .enumerate()
        .map(|(i, e)| edge(&format!("{at}.edges[{i}]"), e, vertices.len()))
        .collect::<Result<Vec<_>, _>>()?;
    let edges = if absolute {
        edges.into_iter().map(|e| relative(e, &vertices)).collect()
    } else {
        edges
    };
    for (i, e) in edges.iter().enumerate() {
        let next = &edges[(i + 1) % edges.len()];
        if e.endpoints[1] != next.endpoints[0] {
            return refuse(
                format!("{at}.edges[{i}]"),
                format!(
                    "the outline is open: it ends at vertex {} and edge {} starts at vertex {}",
                    e.endpoints[1],
                    (i + 1) % edges.len(),
                    next.endpoints[0]
                ),
            );
        }
    }
    let triple = |key: &str| match v.get(key) {
        None => Ok([0.0; 3]),
        Some(t) => numbers::<3>(t, &format!("{at}.{key}")),
    };
    Ok(Panel {
        name: name.to_owned(),
        vertices,
        edges,
        translation: triple("translation")?,
        rotation_deg: triple("rotation")?,
        label: label(v, &at)?,
    })
}

fn edge(at: &str, v: &Value, vertex_count: usize) -> Result<PanelEdge, PatternError> {
    let Some(ends) = v
        .get("endpoints")
        .and_then(Value::as_array)
        .filter(|e| e.len() == 2)
    else {
        return refuse(
            format!("{at}.endpoints"),
            "missing, or not two vertex indices",
        );
    };
    let mut endpoints = [0usize; 2];
    for (i, e) in ends.iter().enumerate() {
        match e.as_u64() {
            Some(k) if (k as usize) < vertex_count => endpoints[i] = k as usize,
            _ => {
                return refuse(
                    format!("{at}.endpoints[{i}]"),
                    format!("{e} is not a vertex index below {vertex_count}"),
                );
            }
        }
    }
    if endpoints[0] == endpoints[1] {
        return refuse(format!("{at}.endpoints"), "both ends are the same vertex");
    }
    let curve = match v.get("curvature") {
        None | Some(Value::Null) => Curve::Straight,
        Some(c @ Value::Array(_)) => Curve::Quadratic(numbers::<2>(c, &format!("{at}.curvature"))?),
        Some(c @ Value::Object(_)) => curvature(&format!("{at}.curvature"), c)?,
        Some(c) => return refuse(format!("{at}.curvature"), format!("{c} is not a curvature")),
    };
    Ok(PanelEdge {
        endpoints,
        curve,
        label: label(v, at)?,
    })
}

/// An edge whose control points were given in panel coordinates, with
/// them made relative: `P = a + cx·d + cy·perp(d)` solved for `cx`, `cy`.
fn relative(mut e: PanelEdge, vertices: &[[f64; 2]]) -> PanelEdge {
    let [a, b] = e.endpoints.map(|i| vertices[i]);
    let d = [b[0] - a[0], b[1] - a[1]];
    let n = d[0] * d[0] + d[1] * d[1];
    let rel = |p: [f64; 2]| {
        let q = [p[0] - a[0], p[1] - a[1]];
        [
            (q[0] * d[0] + q[1] * d[1]) / n,
            (q[1] * d[0] - q[0] * d[1]) / n,
        ]
    };
    e.curve = match e.curve {
        Curve::Quadratic(c) => Curve::Quadratic(rel(c)),
        Curve::Cubic([c1, c2]) => Curve::Cubic([rel(c1), rel(c2)]),
        other => other,
    };
    e
}

fn curvature(at: &str, c: &Value) -> Result<Curve, PatternError> {
    let params = c.get("params").and_then(Value::as_array);
    let kind = c.get("type").and_then(Value::as_str).unwrap_or("");
    let Some(params) = params else {
        return refuse(format!("{at}.params"), "missing, or not an array");
    };
    let count = |n: usize| {
        if params.len() == n {
            Ok(())
        } else {
            refuse(
                format!("{at}.params"),
                format!(
                    "a {kind} curvature has {n} parameters, not {}",
                    params.len()
                ),
            )
        }
    };
    let point = |i: usize| numbers::<2>(&params[i], &format!("{at}.params[{i}]"));
    Ok(match kind {
        "quadratic" => {
            count(1)?;
            Curve::Quadratic(point(0)?)
        }
        "cubic" => {
            count(2)?;
            Curve::Cubic([point(0)?, point(1)?])
        }
        "circle" => {
            count(3)?;
            let flag = |i: usize| -> Result<bool, PatternError> {
                match &params[i] {
                    Value::Bool(b) => Ok(*b),
                    v => Ok(number(v, &format!("{at}.params[{i}]"))? != 0.0),
                }
            };
            Curve::Circle {
                radius: positive(&params[0], &format!("{at}.params[0]"))?,
                large_arc: flag(1)?,
                right: flag(2)?,
            }
        }
        other => {
            return refuse(
                format!("{at}.type"),
                format!("{other:?} is not quadratic, cubic or circle"),
            );
        }
    })
}

fn stitch(i: usize, v: &Value, panels: &[Panel]) -> Result<Stitch, PatternError> {
    let at = format!("stitches[{i}]");
    let Some(parts) = v.as_array().filter(|a| a.len() == 2 || a.len() == 3) else {
        return refuse(at, "not two edges and an optional \"right_wrong\"");
    };
    let side = |k: usize| -> Result<EdgeRef, PatternError> {
        let at = format!("{at}[{k}]");
        let Some(name) = parts[k].get("panel").and_then(Value::as_str) else {
            return refuse(format!("{at}.panel"), "missing, or not a panel name");
        };
        let Some(panel) = panels.iter().find(|p| p.name == name) else {
            return refuse(format!("{at}.panel"), format!("no panel {name:?}"));
        };
        match parts[k].get("edge").and_then(Value::as_u64) {
            Some(e) if (e as usize) < panel.edges.len() => Ok(EdgeRef {
                panel: name.to_owned(),
                edge: e as usize,
            }),
            _ => refuse(
                format!("{at}.edge"),
                format!(
                    "{} is not an edge of {name:?} (it has {})",
                    parts[k].get("edge").unwrap_or(&Value::Null),
                    panel.edges.len()
                ),
            ),
        }
    };
    let right_wrong = match parts.get(2) {
        None => false,
        Some(Value::String(s)) if s == "right_wrong" => true,
        Some(other) => {
            return refuse(
                format!("{at}[2]"),
                format!("{other} is not \"right_wrong\""),
            );
        }
    };
    Ok(Stitch {
        a: side(0)?,
        b: side(1)?,
        right_wrong,
    })
}

impl Pattern {
    pub fn panel(&self, name: &str) -> Option<&Panel> {
        self.panels.iter().find(|p| p.name == name)
    }
}
