//! What a session looks like in Rerun: each [`TickRecord`] logged on the entity
//! paths the crate documentation lists.

use std::collections::{BTreeMap, BTreeSet};

use glam::{Quat, Vec3};
use rerun::{RecordingStream, RecordingStreamResult};
use serde::{Deserialize, Serialize};
use twill_sim::tessellate::{self, Scale, Tessellation};
use twill_sim::{Collider, LinkDir, Shape};

use crate::record::{FabricRecord, TickRecord};

/// How particles are coloured.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ColorBy {
    /// Each yarn's colour from the draft (WIF colours where the fabric came
    /// from a WIF file).
    #[default]
    Yarn,
    /// The strain of the particle's stretch links along its yarn: blue at
    /// rest, through green and yellow to red at 10 %.
    Strain,
}

/// What the recorder logs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Options {
    /// Tessellated geometry at this scale (`None`: particles only). Default
    /// panel.
    pub scale: Option<Scale>,
    pub color_by: ColorBy,
    /// Log every `every`-th tick. Default 1.
    pub every: u32,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            scale: Some(Scale::Panel),
            color_by: ColorBy::Yarn,
            every: 1,
        }
    }
}

/// What was last logged for one fabric.
struct Logged {
    /// The mesh topology the viewer has (indices, colours, UVs).
    topology: Option<u64>,
    /// The fabric's tessellation, kept so that a frame of the same topology
    /// only refreshes positions and normals.
    tessellation: Option<Tessellation>,
}

/// Logs frames to a recording stream. Keeps what it already logged, so that
/// static parts (the mesh's indices, colliders) are sent only when they
/// change; [`Recorder::resend`] forgets it, for a viewer that (re)joins
/// without the history.
pub struct Recorder {
    rec: RecordingStream,
    options: Options,
    fabrics: BTreeMap<u32, Logged>,
    colliders: BTreeMap<u32, Collider>,
    /// The posed bodies' vertices as last logged, by collider id.
    poses: BTreeMap<u32, std::sync::Arc<[Vec3]>>,
    coordinates: bool,
    frames: u64,
}

const STRAIN_FULL_SCALE: f32 = 0.10;

/// Every this many frames everything is logged again, so that a `serve`
/// stream whose memory limit dropped the oldest rows (the topology, the
/// colours) still shows whole fabrics to a viewer joining late.
pub const REFRESH_FRAMES: u64 = 600;

impl Recorder {
    pub fn new(rec: RecordingStream, options: Options) -> Recorder {
        Recorder {
            rec,
            options,
            fabrics: BTreeMap::new(),
            colliders: BTreeMap::new(),
            poses: BTreeMap::new(),
            coordinates: false,
            frames: 0,
        }
    }

    pub fn stream(&self) -> &RecordingStream {
        &self.rec
    }

    pub fn options(&self) -> &Options {
        &self.options
    }

    /// Forget what was logged: the next frame logs everything again.
    pub fn resend(&mut self) {
        self.fabrics.values_mut().for_each(|f| f.topology = None);
        self.colliders.clear();
        self.coordinates = false;
    }

    /// Log one frame at its tick and simulated time.
    pub fn log(&mut self, frame: &TickRecord) -> RecordingStreamResult<()> {
        if self.frames > 0 && self.frames.is_multiple_of(REFRESH_FRAMES) {
            self.resend();
        }
        self.frames += 1;
        let rec = &self.rec;
        if !self.coordinates {
            rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Y_UP())?;
            self.coordinates = true;
        }
        rec.set_time_sequence("tick", frame.tick as i64);
        rec.set_duration_secs("sim_time", frame.time_s);

        // Fabrics that went away.
        let present: BTreeSet<u32> = frame.fabrics.iter().map(|f| f.id).collect();
        let gone: Vec<u32> = self
            .fabrics
            .keys()
            .copied()
            .filter(|id| !present.contains(id))
            .collect();
        for id in gone {
            rec.log(format!("world/fabrics/{id}"), &rerun::Clear::recursive())?;
            rec.log(format!("stats/fabrics/{id}"), &rerun::Clear::recursive())?;
            self.fabrics.remove(&id);
        }
        for fabric in &frame.fabrics {
            let logged = self.fabrics.entry(fabric.id).or_insert(Logged {
                topology: None,
                tessellation: None,
            });
            log_fabric(rec, &self.options, fabric, logged)?;
        }

        // Colliders: logged when added or moved, cleared when removed.
        let now: BTreeMap<u32, Collider> = frame
            .colliders
            .iter()
            .map(|c| (c.id, c.collider.clone()))
            .collect();
        for id in self.colliders.keys().filter(|id| !now.contains_key(id)) {
            rec.log(format!("world/colliders/{id}"), &rerun::Clear::recursive())?;
        }
        for (id, c) in &now {
            let before = self.colliders.get(id);
            if before != Some(c) {
                log_collider(rec, *id, c, before)?;
                if !matches!((before, &c.shape), (Some(b), Shape::Mesh { body, .. })
                    if matches!(&b.shape, Shape::Mesh { body: was, .. } if was == body))
                {
                    // Its mesh was logged afresh, at rest.
                    self.poses.remove(id);
                }
            }
        }
        self.colliders = now;
        // Posed bodies: the vertices and normals when the pose changes (back
        // at rest, the mesh's own).
        let posed: BTreeMap<u32, std::sync::Arc<[Vec3]>> = (frame.colliders.iter())
            .filter_map(|c| Some((c.id, c.pose.clone()?)))
            .collect();
        for c in &frame.colliders {
            let Shape::Mesh { body, .. } = &c.collider.shape else {
                continue;
            };
            let (was, is) = (self.poses.get(&c.id), posed.get(&c.id));
            let same = match (was, is) {
                (Some(a), Some(b)) => std::sync::Arc::ptr_eq(a, b) || a == b,
                (None, None) => true,
                _ => false,
            };
            if !same {
                let mesh = twill_sim::body::BodyMesh {
                    positions: is.map_or_else(|| body.mesh().positions.clone(), |p| p.to_vec()),
                    triangles: body.mesh().triangles.clone(),
                };
                rec.log(
                    format!("world/colliders/{}", c.id),
                    &rerun::Mesh3D::update_fields()
                        .with_vertex_positions(mesh.positions.iter().map(|p| p.to_array()))
                        .with_vertex_normals(mesh.vertex_normals().iter().map(|n| n.to_array())),
                )?;
            }
        }
        self.poses = posed;

        // The wind where the fabrics are.
        let centre = if frame.fabrics.is_empty() {
            Vec3::new(0.0, 1.0, 0.0)
        } else {
            frame
                .fabrics
                .iter()
                .map(|f| centroid(&f.particles.weft))
                .sum::<Vec3>()
                / frame.fabrics.len() as f32
        };
        let wind = frame.wind.at(centre, frame.time_s as f32);
        rec.log(
            "world/wind",
            &rerun::Arrows3D::from_vectors([(wind * 0.1).to_array()])
                .with_origins([centre.to_array()])
                .with_colors([rerun::Color::from_rgb(120, 170, 255)]),
        )?;

        rec.log(
            "stats/tick_ms",
            &rerun::Scalars::single(frame.tick_ms as f64),
        )?;
        rec.log(
            "stats/substep_ms",
            &rerun::Scalars::single(frame.tick_ms as f64 / frame.substeps.max(1) as f64),
        )?;
        Ok(())
    }
}

fn centroid(points: &[Vec3]) -> Vec3 {
    if points.is_empty() {
        return Vec3::ZERO;
    }
    points.iter().copied().sum::<Vec3>() / points.len() as f32
}

fn rgb(c: [u8; 3]) -> rerun::Color {
    rerun::Color::from_rgb(c[0], c[1], c[2])
}

/// Blue (0) → green → yellow → red (full scale).
fn strain_colour(strain: f32) -> rerun::Color {
    let x = (strain / STRAIN_FULL_SCALE).clamp(0.0, 1.0);
    let stops = [
        [40.0, 80.0, 220.0],
        [40.0, 200.0, 90.0],
        [240.0, 220.0, 40.0],
        [230.0, 40.0, 30.0],
    ];
    let f = x * 3.0;
    let i = (f as usize).min(2);
    let u = f - i as f32;
    let c: Vec<u8> = (0..3)
        .map(|k| (stops[i][k] + (stops[i + 1][k] - stops[i][k]) * u) as u8)
        .collect();
    rerun::Color::from_rgb(c[0], c[1], c[2])
}

/// Per particle of one species, the largest strain of its intact stretch
/// links along its own yarn (weft particles along `s`, warp along `t`),
/// against the yarn spacing as rest length.
fn strains(f: &FabricRecord, weft: bool) -> Vec<f32> {
    let (m, n) = (f.particles.m, f.particles.n);
    let p = if weft {
        &f.particles.weft
    } else {
        &f.particles.warp
    };
    let rest = if weft { f.spacing_m.0 } else { f.spacing_m.1 };
    let mut out = vec![0.0f32; m * n];
    for t in 0..n {
        for s in 0..m {
            let (ok, j) = if weft {
                (s + 1 < m && f.connectivity.weft(s, t), t * m + s + 1)
            } else {
                (t + 1 < n && f.connectivity.warp(s, t), (t + 1) * m + s)
            };
            if ok {
                let i = t * m + s;
                let e = ((p[i] - p[j]).length() / rest - 1.0).max(0.0);
                out[i] = out[i].max(e);
                out[j] = out[j].max(e);
            }
        }
    }
    out
}

fn particle_colours(options: &Options, f: &FabricRecord, weft: bool) -> Vec<rerun::Color> {
    let (m, n) = (f.particles.m, f.particles.n);
    match options.color_by {
        ColorBy::Strain => strains(f, weft).into_iter().map(strain_colour).collect(),
        ColorBy::Yarn => (0..m * n)
            .map(|i| {
                rgb(if weft {
                    f.draft.weft_colour(i / m).0
                } else {
                    f.draft.warp_colour(i % m).0
                })
            })
            .collect(),
    }
}

fn positions(points: &[Vec3]) -> impl Iterator<Item = [f32; 3]> + '_ {
    points.iter().map(|p| p.to_array())
}

/// The whole fabric at `scale`, refreshed in `kept` (built there first).
fn tessellation<'k>(
    kept: &'k mut Option<Tessellation>,
    fabric: &tessellate::FabricView,
    scale: Scale,
) -> &'k tessellate::Geometry {
    let patches = [tessellate::Patch {
        region: tessellate::Region::whole(fabric.particles),
        scale,
        distance: 0.0,
    }];
    let options = tessellate::Options::default();
    match kept {
        Some(t) => {
            t.update(fabric, &patches, &options);
        }
        None => *kept = Some(Tessellation::new(fabric, &patches, &options)),
    }
    kept.as_ref().expect("just set").geometry()
}

/// One fabric: its particles, its geometry at the options' scale, its pins
/// and torn links, and its statistics.
fn log_fabric(
    rec: &RecordingStream,
    options: &Options,
    f: &FabricRecord,
    logged: &mut Logged,
) -> RecordingStreamResult<()> {
    let base = format!("world/fabrics/{}", f.id);
    // Topology, yarn colours and radii change only with the fabric's
    // topology: logged then, positions alone otherwise (strain colours
    // change every frame).
    let full = logged.topology != Some(f.topology);
    log_particles(rec, options, f, &base, full)?;
    let fabric = tessellate::FabricView {
        particles: &f.particles,
        connectivity: &f.connectivity,
        draft: &f.draft,
        spacing_m: f.spacing_m,
        yarn_diameter_m: f.yarn_diameter_m,
    };
    match options.scale {
        None => {}
        Some(Scale::Panel) => {
            let g = tessellation(&mut logged.tessellation, &fabric, Scale::Panel);
            log_panel(rec, &g.triangles, &base, full)?;
        }
        Some(Scale::Yarn) => log_yarns(rec, f, &fabric, &base)?,
        Some(Scale::Fiber) => {
            let g = tessellation(&mut logged.tessellation, &fabric, Scale::Fiber);
            log_fibers(rec, &g.lines, 0.5 * f.yarn_diameter_m, &base)?;
        }
    }
    logged.topology = Some(f.topology);
    let torn = log_pins_and_tears(rec, f, &base)?;
    if !f.seams.is_empty() {
        log_seams(rec, f, &base)?;
    }
    log_stats(rec, f, torn)
}

/// A garment's seams: each a line through its holding stitches (broken
/// where one is torn), a colour per seam; and each holding stitch as its
/// thread between the two weave points it joins (long while sewing, gone
/// to a point once sewn).
fn log_seams(rec: &RecordingStream, f: &FabricRecord, base: &str) -> RecordingStreamResult<()> {
    let m = f.particles.m;
    let at = |i: u32| f.particles.point(i as usize % m, i as usize / m);
    let ends = f.connectivity.seam_ends();
    let (mut lines, mut colours, mut threads) = (Vec::new(), Vec::new(), Vec::new());
    let mut k = 0;
    for (seam, &count) in f.seams.iter().enumerate() {
        let mut run: Vec<[f32; 3]> = Vec::new();
        for (stitch, ends) in ends.iter().enumerate().skip(k).take(count) {
            let [a, b] = ends.map(at);
            if f.connectivity.seam(stitch) {
                run.push(((a + b) / 2.0).to_array());
                threads.push([a.to_array(), b.to_array()]);
            } else if !run.is_empty() {
                lines.push(std::mem::take(&mut run));
                colours.push(seam_colour(seam));
            }
        }
        if !run.is_empty() {
            lines.push(run);
            colours.push(seam_colour(seam));
        }
        k += count;
    }
    rec.log(
        format!("{base}/seams"),
        &rerun::LineStrips3D::new(lines)
            .with_radii([f.yarn_diameter_m])
            .with_colors(colours),
    )?;
    rec.log(
        format!("{base}/stitches"),
        &rerun::LineStrips3D::new(threads)
            .with_radii([0.5 * f.yarn_diameter_m])
            .with_colors([rerun::Color::from_rgb(250, 250, 250)]),
    )
}

/// Seam `k`'s colour: a hue per seam, golden-angle apart.
fn seam_colour(k: usize) -> rerun::Color {
    let h = (k as f32 * 137.508).rem_euclid(360.0) / 60.0;
    let x = 1.0 - (h.rem_euclid(2.0) - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    let c = |v: f32| (60.0 + 195.0 * v) as u8;
    rerun::Color::from_rgb(c(r), c(g), c(b))
}

/// The particles, weft and warp apart in the pair model: in full (radii,
/// colours) when the topology changed or colours follow strain, else only
/// their positions.
fn log_particles(
    rec: &RecordingStream,
    options: &Options,
    f: &FabricRecord,
    base: &str,
    full: bool,
) -> RecordingStreamResult<()> {
    let radius = 0.5 * f.yarn_diameter_m;
    let points = |path: String, species: &[Vec3], weft: bool| {
        if full || options.color_by == ColorBy::Strain {
            rec.log(
                path,
                &rerun::Points3D::new(positions(species))
                    .with_radii([radius])
                    .with_colors(particle_colours(options, f, weft)),
            )
        } else {
            rec.log(
                path,
                &rerun::Points3D::update_fields().with_positions(positions(species)),
            )
        }
    };
    if !f.particles.warp.is_empty() {
        points(format!("{base}/weft"), &f.particles.weft, true)?;
        points(format!("{base}/warp"), &f.particles.warp, false)
    } else {
        points(format!("{base}/particles"), &f.particles.weft, true)
    }
}

/// The panel mesh: whole when its topology changed, else its positions and
/// normals.
fn log_panel(
    rec: &RecordingStream,
    mesh: &tessellate::TriangleMesh,
    base: &str,
    full: bool,
) -> RecordingStreamResult<()> {
    if full {
        let colours = mesh
            .colors
            .iter()
            .map(|c| rerun::Color::from_unmultiplied_rgba(c[0], c[1], c[2], c[3]));
        rec.log(
            format!("{base}/mesh"),
            &rerun::Mesh3D::new(mesh.positions.iter().copied())
                .with_vertex_normals(mesh.normals.iter().copied())
                .with_vertex_colors(colours)
                .with_vertex_texcoords(mesh.uvs.iter().copied())
                .with_triangle_indices(mesh.indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]])),
        )
    } else {
        rec.log(
            format!("{base}/mesh"),
            &rerun::Mesh3D::update_fields()
                .with_vertex_positions(mesh.positions.iter().copied())
                .with_vertex_normals(mesh.normals.iter().copied()),
        )
    }
}

/// Yarn centrelines through their own particles; a torn link ends a run,
/// so the line breaks there.
fn log_yarns(
    rec: &RecordingStream,
    f: &FabricRecord,
    fabric: &tessellate::FabricView,
    base: &str,
) -> RecordingStreamResult<()> {
    let mut strips: Vec<Vec<[f32; 3]>> = Vec::new();
    let mut colours = Vec::new();
    let m = f.particles.m;
    for run in tessellate::runs(fabric, tessellate::Region::whole(&f.particles)) {
        let strip: Vec<[f32; 3]> = (run.first..=run.last)
            .map(|i| {
                if run.weft {
                    f.particles.weft[run.yarn * m + i]
                } else {
                    f.particles
                        .warp
                        .get(i * m + run.yarn)
                        .copied()
                        .unwrap_or(f.particles.weft[i * m + run.yarn])
                }
                .to_array()
            })
            .collect();
        strips.push(strip);
        colours.push(rgb(if run.weft {
            f.draft.weft_colour(run.yarn).0
        } else {
            f.draft.warp_colour(run.yarn).0
        }));
    }
    rec.log(
        format!("{base}/yarns"),
        &rerun::LineStrips3D::new(strips)
            .with_radii([0.5 * f.yarn_diameter_m])
            .with_colors(colours),
    )
}

/// The fiber strips, a quarter of the yarn radius thick.
fn log_fibers(
    rec: &RecordingStream,
    lines: &tessellate::LineStrips,
    radius: f32,
    base: &str,
) -> RecordingStreamResult<()> {
    let mut strips = Vec::with_capacity(lines.strip_count());
    let mut colours = Vec::with_capacity(lines.strip_count());
    for w in lines.strip_offsets.windows(2) {
        let (a, b) = (w[0] as usize, w[1] as usize);
        strips.push(lines.positions[a..b].to_vec());
        let c = lines.colors.get(a).copied().unwrap_or([255; 4]);
        colours.push(rerun::Color::from_unmultiplied_rgba(c[0], c[1], c[2], c[3]));
    }
    rec.log(
        format!("{base}/fibers"),
        &rerun::LineStrips3D::new(strips)
            .with_radii([radius / 4.0])
            .with_colors(colours),
    )
}

/// The pins, and each torn link as a red segment; the torn links' count.
fn log_pins_and_tears(
    rec: &RecordingStream,
    f: &FabricRecord,
    base: &str,
) -> RecordingStreamResult<usize> {
    let radius = 0.5 * f.yarn_diameter_m;
    let pair = !f.particles.warp.is_empty();
    rec.log(
        format!("{base}/pins"),
        &rerun::Points3D::new(positions(&f.pins))
            .with_radii([radius * 3.0])
            .with_colors([rerun::Color::from_rgb(255, 80, 200)]),
    )?;
    let m = f.particles.m;
    let absent = |(s, t): (usize, usize)| f.absent.get(t * m + s).copied().unwrap_or(false);
    let torn: Vec<[[f32; 3]; 2]> = f
        .connectivity
        .broken()
        .into_iter()
        .filter(|link| {
            let (a, b) = f.connectivity.ends(*link);
            !absent(a) && !absent(b)
        })
        .map(|link| {
            let ((s0, t0), (s1, t1)) = f.connectivity.ends(link);
            let species = match link.dir {
                LinkDir::Weft | LinkDir::Seam => &f.particles.weft,
                LinkDir::Warp if pair => &f.particles.warp,
                LinkDir::Warp => &f.particles.weft,
            };
            [
                species[t0 * m + s0].to_array(),
                species[t1 * m + s1].to_array(),
            ]
        })
        .collect();
    let torn_count = torn.len();
    rec.log(
        format!("{base}/torn"),
        &rerun::LineStrips3D::new(torn)
            .with_radii([radius])
            .with_colors([rerun::Color::from_rgb(255, 60, 40)]),
    )?;
    Ok(torn_count)
}

/// The fabric's scalars: kinetic energy, largest strains, torn links.
fn log_stats(rec: &RecordingStream, f: &FabricRecord, torn: usize) -> RecordingStreamResult<()> {
    let stats = format!("stats/fabrics/{}", f.id);
    for (path, value) in [
        ("kinetic_energy", f.kinetic_energy_j as f64),
        ("max_strain/weft", f.max_strain[0] as f64),
        ("max_strain/warp", f.max_strain[1] as f64),
        ("links_torn", torn as f64),
    ] {
        rec.log(format!("{stats}/{path}"), &rerun::Scalars::single(value))?;
    }
    Ok(())
}

/// Logs collider `id` as `c` now is, `before` as it was last logged.
fn log_collider(
    rec: &RecordingStream,
    id: u32,
    c: &Collider,
    before: Option<&Collider>,
) -> RecordingStreamResult<()> {
    let path = format!("world/colliders/{id}");
    let colour = [rerun::Color::from_unmultiplied_rgba(200, 200, 210, 160)];
    let body_before = match before.map(|b| &b.shape) {
        Some(Shape::Mesh { body, .. }) => Some(body),
        _ => None,
    };
    if let Some(body) = body_before
        && !matches!(&c.shape, Shape::Mesh { body: now, .. } if now == body)
    {
        // Another shape now: the body's mesh and pose go first.
        rec.log(path.clone(), &rerun::Clear::recursive())?;
    }
    match &c.shape {
        // A body: its mesh once, shaded with vertex normals; its pose as
        // the entity's transform whenever it moves.
        Shape::Mesh {
            body,
            translation,
            rotation,
        } => {
            if body_before.is_none_or(|b| b != body) {
                let mesh = body.mesh();
                rec.log(
                    path.clone(),
                    &rerun::Mesh3D::new(mesh.positions.iter().map(|p| p.to_array()))
                        .with_triangle_indices(mesh.triangles.iter().copied())
                        .with_vertex_normals(mesh.vertex_normals().iter().map(|n| n.to_array()))
                        .with_albedo_factor(rerun::Rgba32::from_rgb(205, 190, 175)),
                )?;
            }
            rec.log(
                path,
                &rerun::Transform3D::from_translation_rotation(
                    translation.to_array(),
                    rerun::Quaternion::from_xyzw(rotation.to_array()),
                ),
            )
        }
        _ => log_primitive(rec, path, c, colour),
    }
}

/// The analytic shapes, one archetype each.
fn log_primitive(
    rec: &RecordingStream,
    path: String,
    c: &Collider,
    colour: [rerun::Color; 1],
) -> RecordingStreamResult<()> {
    match c.shape.clone() {
        Shape::Sphere { center, radius } => rec.log(
            path,
            &rerun::Ellipsoids3D::from_centers_and_radii([center.to_array()], [radius])
                .with_colors(colour)
                .with_fill_mode(rerun::FillMode::Solid),
        ),
        Shape::Capsule { a, b, radius } => rec.log(
            path,
            &rerun::Capsules3D::from_endpoints_and_radii([a.to_array()], [b.to_array()], [radius])
                .with_colors(colour)
                .with_fill_mode(rerun::FillMode::Solid),
        ),
        Shape::Box {
            center,
            half_extents,
            rotation,
        } => rec.log(
            path,
            &rerun::Boxes3D::from_centers_and_half_sizes(
                [center.to_array()],
                [half_extents.to_array()],
            )
            .with_quaternions([rerun::Quaternion::from_xyzw(rotation.to_array())])
            .with_colors(colour)
            .with_fill_mode(rerun::FillMode::Solid),
        ),
        Shape::Plane { point, normal } => {
            // Rerun has no plane: a 4 m square, 1 mm thick, turned so its
            // thin side faces along the normal.
            let rotation = Quat::from_rotation_arc(Vec3::Y, normal.normalize_or(Vec3::Y));
            rec.log(
                path,
                &rerun::Boxes3D::from_centers_and_half_sizes(
                    [(point - 0.0005 * normal.normalize_or(Vec3::Y)).to_array()],
                    [[2.0, 0.0005, 2.0]],
                )
                .with_quaternions([rerun::Quaternion::from_xyzw(rotation.to_array())])
                .with_colors([rerun::Color::from_unmultiplied_rgba(120, 120, 130, 120)]),
            )
        }
        Shape::Mesh { .. } => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strain_colour_runs_blue_to_red() {
        assert_eq!(strain_colour(0.0), rerun::Color::from_rgb(40, 80, 220));
        assert_eq!(strain_colour(1.0), rerun::Color::from_rgb(230, 40, 30));
        assert_eq!(strain_colour(-1.0), strain_colour(0.0));
    }

    /// Red at 10 % strain (the full scale docs/rerun.md states), not only
    /// past it: a third of it is the green stop, half of it halfway from
    /// green to yellow. A full scale of 1 instead fails every line here.
    #[test]
    fn strain_colour_reaches_red_at_ten_percent() {
        assert_eq!(strain_colour(0.10), rerun::Color::from_rgb(230, 40, 30));
        assert_eq!(
            strain_colour(0.1 / 3.0),
            rerun::Color::from_rgb(40, 200, 90)
        );
        assert_eq!(strain_colour(0.05), rerun::Color::from_rgb(140, 210, 65));
        assert_ne!(strain_colour(0.099), strain_colour(0.10));
    }
}
