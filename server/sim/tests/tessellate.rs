//! Tessellation at the three scales and level of detail.

use glam::Vec3;
use twill_sim::tessellate::{
    self, FabricView, Geometry, Lod, Options, Patch, Region, Scale, YarnStyle,
};
use twill_sim::*;

const SPACING_M: f32 = 4e-3;

fn flat(m: usize, n: usize) -> CpuSolver {
    let spec = FabricSpec::panel(&preset("cotton-plain").unwrap(), m, n, SPACING_M);
    CpuSolver::new(spec, Model::Pair, SimParams::default()).unwrap()
}

fn geometry(s: &CpuSolver, scale: Scale, options: &Options) -> Geometry {
    let p = s.particles();
    let fabric = FabricView::of(s, &p);
    tessellate::tessellate_at(&fabric, scale, options)
}

fn check_buffers(g: &Geometry) {
    let t = &g.triangles;
    assert_eq!(t.positions.len(), t.normals.len());
    assert_eq!(t.positions.len(), t.colors.len());
    assert_eq!(t.positions.len(), t.uvs.len());
    assert_eq!(t.indices.len() % 3, 0);
    assert!(
        t.indices.iter().all(|&i| (i as usize) < t.positions.len()),
        "indices in range"
    );
    assert!(
        t.positions.iter().flatten().all(|x| x.is_finite()),
        "no NaN"
    );
    for n in &t.normals {
        assert!(
            (Vec3::from(*n).length() - 1.0).abs() < 1e-4,
            "unit normal {n:?}"
        );
    }
    let l = &g.lines;
    assert_eq!(*l.strip_offsets.last().unwrap() as usize, l.positions.len());
    assert!(
        l.strip_offsets.windows(2).all(|w| w[0] < w[1]),
        "strips are non-empty and ordered"
    );
    assert!(l.positions.iter().flatten().all(|x| x.is_finite()));
}

#[test]
fn counts_match_the_formulas_at_every_scale() {
    let (m, n) = (7, 5);
    let s = flat(m, n);
    let o = Options::default();
    let panel = geometry(&s, Scale::Panel, &o);
    check_buffers(&panel);
    assert_eq!(panel.triangles.positions.len(), m * n);
    assert_eq!(panel.triangles.indices.len(), 6 * (m - 1) * (n - 1));

    let yarn = geometry(&s, Scale::Yarn, &o);
    check_buffers(&yarn);
    let k = o.yarn_samples_per_link;
    let rings = n * ((m - 1) * k + 1) + m * ((n - 1) * k + 1);
    assert_eq!(yarn.triangles.positions.len(), rings * o.tube_sides);
    assert_eq!(
        yarn.triangles.indices.len(),
        6 * o.tube_sides * k * (n * (m - 1) + m * (n - 1))
    );

    let fiber = geometry(&s, Scale::Fiber, &o);
    check_buffers(&fiber);
    let k = o.fiber_samples_per_link;
    assert_eq!(fiber.lines.strip_count(), o.fibers * (n + m));
    assert_eq!(
        fiber.lines.positions.len(),
        o.fibers * (n * ((m - 1) * k + 1) + m * ((n - 1) * k + 1))
    );
    assert!(fiber.triangles.positions.is_empty());

    // The LOD budget's per-patch estimate is exact on untorn fabric.
    let whole = Region {
        s0: 0,
        s1: m,
        t0: 0,
        t1: n,
    };
    for (scale, g) in [
        (Scale::Panel, &panel),
        (Scale::Yarn, &yarn),
        (Scale::Fiber, &fiber),
    ] {
        assert_eq!(
            tessellate::patch_vertices(whole, m, n, scale, &o),
            g.vertex_count(),
            "{scale:?}"
        );
    }
}

#[test]
fn nothing_joins_the_two_sides_of_a_cut() {
    let mut s = flat(12, 8);
    // Across every weft yarn between columns 5 and 6.
    let severed = s
        .cut(&Cut::segment(
            Vec3::new(5.5 * SPACING_M, -0.01, 0.0),
            Vec3::new(5.5 * SPACING_M, 0.1, 0.0),
        ))
        .unwrap();
    assert_eq!(severed.len(), 8);
    let cut_x = 5.5 * SPACING_M;
    let panel = geometry(&s, Scale::Panel, &Options::default());
    check_buffers(&panel);
    for tri in panel.triangles.indices.chunks(3) {
        let sides: Vec<bool> = tri
            .iter()
            .map(|&i| panel.triangles.positions[i as usize][0] < cut_x)
            .collect();
        assert!(
            sides.iter().all(|&x| x == sides[0]),
            "a triangle spans the cut"
        );
    }
    assert_eq!(
        panel.triangles.indices.len(),
        6 * (11 - 1) * 7,
        "one column of cells is gone"
    );
    // Tubes: consecutive rings of one tube never straddle the cut.
    let o = Options::default();
    let yarn = geometry(&s, Scale::Yarn, &o);
    check_buffers(&yarn);
    for tri in yarn.triangles.indices.chunks(3) {
        let xs: Vec<f32> = tri
            .iter()
            .map(|&i| yarn.triangles.positions[i as usize][0])
            .collect();
        assert!(
            xs.iter().all(|&x| x < cut_x) || xs.iter().all(|&x| x > cut_x),
            "a tube segment spans the cut: {xs:?}"
        );
    }
    // Each weft yarn became two runs (left of 6 points, right of 6), warp yarns are whole.
    let p = s.particles();
    let fabric = FabricView {
        particles: &p,
        connectivity: s.connectivity(),
        draft: &s.spec().draft,
        spacing_m: (SPACING_M, SPACING_M),
        yarn_diameter_m: 2.5e-4,
    };
    let runs = tessellate::runs(&fabric, Region::whole(&p));
    assert_eq!(runs.iter().filter(|r| r.weft).count(), 16);
    assert_eq!(runs.iter().filter(|r| !r.weft).count(), 12);
}

#[test]
fn a_plain_weave_weft_yarn_crosses_over_and_under_the_warp_as_drafted() {
    let s = flat(9, 3);
    let o = Options {
        tube_sides: 4,
        ..Options::default()
    };
    let p = s.particles();
    let fabric = FabricView::of(&s, &p);
    let h = s.spec().yarn_diameter_m;
    // Weft yarn t = 1 only.
    let mesh = tessellate::tessellate(
        &fabric,
        &[Patch {
            region: Region {
                s0: 0,
                s1: 9,
                t0: 1,
                t1: 2,
            },
            scale: Scale::Yarn,
            distance: 0.0,
        }],
        &o,
    )
    .triangles;
    let k = o.yarn_samples_per_link;
    let ring_centre = |r: usize| -> Vec3 {
        (0..o.tube_sides)
            .map(|j| Vec3::from(mesh.positions[r * o.tube_sides + j]))
            .sum::<Vec3>()
            / o.tube_sides as f32
    };
    for si in 0..9usize {
        // At each weave point the centreline sits half a diameter above the
        // midplane where the weft is on top, below where the warp is.
        let z = ring_centre(si * k).z;
        let weft_on_top = !s.spec().draft.get(si as i64, 1);
        assert!(
            (z - if weft_on_top { 0.5 * h } else { -0.5 * h }).abs() < 1e-6,
            "s={si}: z={z}"
        );
    }
    // And between points it crosses the midplane: over, under, over...
    for si in 0..8usize {
        let (a, b) = (ring_centre(si * k).z, ring_centre((si + 1) * k).z);
        assert!(
            a * b < 0.0,
            "the yarn alternates between s={si} and s={}",
            si + 1
        );
    }
}

#[test]
fn patches_meet_without_seams() {
    let mut s = flat(20, 20);
    s.pin(Pin::at(0, 0)).unwrap();
    s.pin(Pin::at(19, 0)).unwrap();
    for _ in 0..30 {
        s.tick(&Scene::default());
    }
    let p = s.particles();
    let fabric = FabricView::of(&s, &p);
    let panels = |regions: &[Region]| {
        let patches: Vec<Patch> = regions
            .iter()
            .map(|&region| Patch {
                region,
                scale: Scale::Panel,
                distance: 0.0,
            })
            .collect();
        tessellate::tessellate(&fabric, &patches, &Options::default()).triangles
    };
    let whole = panels(&[Region::whole(&p)]);
    // Four patches of unequal size: [0, 8) and [8, 20) each way.
    let mut quarters = Vec::new();
    for (s0, s1) in [(0, 8), (8, 20)] {
        for (t0, t1) in [(0, 8), (8, 20)] {
            quarters.push(Region { s0, s1, t0, t1 });
        }
    }
    let parts = panels(&quarters);
    // Same triangles (as positions) and, at every shared position, the same normal.
    let tri_set = |mesh: &tessellate::TriangleMesh| {
        let mut v: Vec<[u32; 9]> = mesh
            .indices
            .chunks(3)
            .map(|t| {
                let mut out = [0u32; 9];
                for (k, &i) in t.iter().enumerate() {
                    for c in 0..3 {
                        out[k * 3 + c] = mesh.positions[i as usize][c].to_bits();
                    }
                }
                out
            })
            .collect();
        v.sort();
        v
    };
    assert_eq!(tri_set(&whole), tri_set(&parts));
    for (pos, normal) in parts.positions.iter().zip(&parts.normals) {
        let i = whole.positions.iter().position(|q| q == pos).unwrap();
        assert_eq!(whole.normals[i], *normal, "seam in the shading at {pos:?}");
    }
}

#[test]
fn lod_refines_from_quads_to_yarns_to_fibers_as_the_eye_approaches() {
    let s = flat(64, 64);
    let p = s.particles();
    let fabric = FabricView::of(&s, &p);
    let lod = Lod::default();
    let o = Options::default();
    let scales = |eye: Vec3, lod: &Lod| tessellate::choose(&fabric, eye, lod, &o);
    // d = distance / 4 mm: far (> 400 spacings = 1.6 m), middle, near (< 40 = 16 cm).
    assert!(
        scales(Vec3::new(0.1, 0.1, 3.0), &lod)
            .iter()
            .all(|p| p.scale == Scale::Panel)
    );
    assert!(
        scales(Vec3::new(0.1, 0.1, 1.0), &lod)
            .iter()
            .all(|p| p.scale == Scale::Yarn)
    );
    // Close above one corner: that corner's patch shows fibers, the far corner yarns or quads.
    let near = scales(Vec3::new(0.0, 0.0, 0.05), &lod);
    let corner = near
        .iter()
        .find(|p| p.region.s0 == 0 && p.region.t0 == 0)
        .unwrap();
    let far = near
        .iter()
        .find(|p| p.region.s0 == 48 && p.region.t0 == 48)
        .unwrap();
    assert_eq!(corner.scale, Scale::Fiber);
    assert!(
        far.scale < Scale::Fiber,
        "the far corner is coarser: {far:?}"
    );
    // The thresholds are the ones configured.
    let moved = Lod {
        d_micro: 1.0,
        d_meso: 2.0,
        ..lod
    };
    assert!(
        scales(Vec3::new(0.0, 0.0, 0.05), &moved)
            .iter()
            .all(|p| p.scale == Scale::Panel)
    );
    // A vertex budget coarsens the farthest patches first and is respected.
    let all_fine = scales(Vec3::new(0.1, 0.1, 0.03), &lod);
    let fine: usize = all_fine
        .iter()
        .map(|p| tessellate::patch_vertices(p.region, 64, 64, p.scale, &o))
        .sum();
    let budget = Lod {
        vertex_budget: Some(fine / 3),
        ..lod
    };
    let limited = scales(Vec3::new(0.1, 0.1, 0.03), &budget);
    let geometry = tessellate::tessellate(&fabric, &limited, &o);
    assert!(
        geometry.vertex_count() <= fine / 3,
        "{} vertices over a budget of {}",
        geometry.vertex_count(),
        fine / 3
    );
    let nearest = limited
        .iter()
        .min_by(|a, b| a.distance.total_cmp(&b.distance))
        .unwrap();
    let farthest = limited
        .iter()
        .max_by(|a, b| a.distance.total_cmp(&b.distance))
        .unwrap();
    assert!(
        nearest.scale >= farthest.scale,
        "the nearest patch keeps the most detail"
    );
}

#[test]
fn ribbons_face_the_eye_and_count_two_vertices_per_sample() {
    let (m, n) = (6, 4);
    let s = flat(m, n);
    let eye = Vec3::new(0.01, 0.006, 0.5);
    let o = Options {
        yarn_style: YarnStyle::Ribbon { eye },
        ..Options::default()
    };
    let g = geometry(&s, Scale::Yarn, &o);
    check_buffers(&g);
    let k = o.yarn_samples_per_link;
    assert_eq!(
        g.triangles.positions.len(),
        2 * (n * ((m - 1) * k + 1) + m * ((n - 1) * k + 1))
    );
    assert_eq!(
        g.triangles.indices.len(),
        6 * k * (n * (m - 1) + m * (n - 1))
    );
    assert_eq!(
        tessellate::patch_vertices(
            Region {
                s0: 0,
                s1: m,
                t0: 0,
                t1: n
            },
            m,
            n,
            Scale::Yarn,
            &o
        ),
        g.triangles.positions.len()
    );
    for (p, normal) in g.triangles.positions.iter().zip(&g.triangles.normals) {
        let to_eye = (eye - Vec3::from(*p)).normalize();
        assert!(
            Vec3::from(*normal).dot(to_eye).abs() > 0.95,
            "a ribbon turns its face to the eye"
        );
    }
}

#[test]
fn the_drawdown_texture_is_the_draft() {
    let draft = Draft::twill(3, 1, TwillDirection::Right).unwrap();
    let tex = tessellate::drawdown_texture(&draft, 8, 4);
    assert_eq!(tex.len(), 4 * 8 * 4);
    for t in 0..4 {
        for s in 0..8 {
            let texel = &tex[4 * (t * 8 + s)..4 * (t * 8 + s) + 3];
            let expected = if draft.get(s as i64, t as i64) {
                draft.warp_colour(s)
            } else {
                draft.weft_colour(t)
            };
            assert_eq!(texel, expected.0);
        }
    }
}

#[test]
fn a_kept_tessellation_refreshes_to_exactly_what_a_fresh_one_builds() {
    // A hanging fabric in a breeze, its 16² patches at all three scales.
    let mut s = flat(40, 40);
    s.pin(Pin::at(0, 0)).unwrap();
    s.pin(Pin::at(39, 0)).unwrap();
    let scene = Scene {
        wind: Wind::steady(Vec3::new(0.5, 0.0, 1.0)),
        colliders: vec![],
        motions: Vec::new(),
        poses: Vec::new(),
    };
    let eye = Vec3::new(0.0, 0.0, 0.3);
    let mut patches = Vec::new();
    for (i, (s0, t0)) in [0, 16, 32]
        .into_iter()
        .flat_map(|t0| [0, 16, 32].map(|s0| (s0, t0)))
        .enumerate()
    {
        patches.push(Patch {
            region: Region {
                s0,
                s1: (s0 + 16).min(40),
                t0,
                t1: (t0 + 16).min(40),
            },
            scale: [Scale::Fiber, Scale::Yarn, Scale::Panel][i % 3],
            distance: 0.0,
        });
    }
    let mut kept: Option<tessellate::Tessellation> = None;
    let mut rebuilds = Vec::new();
    for frame in 0..6 {
        for _ in 0..5 {
            s.tick(&scene);
        }
        if frame == 3 {
            // A tear changes the topology.
            s.cut(&Cut::segment(
                Vec3::new(0.06, 0.2, -1.0),
                Vec3::new(0.06, -1.0, 1.0),
            ))
            .unwrap();
        }
        let p = s.particles();
        let fabric = FabricView::of(&s, &p);
        for style in [YarnStyle::Tube, YarnStyle::Ribbon { eye }] {
            let o = Options {
                yarn_style: style,
                ..Options::default()
            };
            let fresh = tessellate::tessellate(&fabric, &patches, &o);
            check_buffers(&fresh);
            if matches!(style, YarnStyle::Tube) {
                let rebuilt = match kept.as_mut() {
                    Some(t) => t.update(&fabric, &patches, &o),
                    None => {
                        kept = Some(tessellate::Tessellation::new(&fabric, &patches, &o));
                        true
                    }
                };
                rebuilds.push(rebuilt);
                assert!(
                    kept.as_ref().unwrap().geometry() == &fresh,
                    "frame {frame}: the refreshed buffers equal a fresh build"
                );
            }
        }
    }
    // Built once, rebuilt for the tear, refreshed in place otherwise.
    assert_eq!(rebuilds, [true, false, false, true, false, false]);
}

#[test]
fn a_collapsed_fabric_still_gives_finite_unit_normals_at_every_scale() {
    // Every particle at one point, and one row folded back onto itself:
    // zero tangents and zero normals everywhere, which the vector paths
    // hand to their scalar fallbacks.
    let s = flat(9, 6);
    let (m, n) = (9, 6);
    let mut p = s.particles();
    for (i, q) in p.weft.iter_mut().enumerate() {
        *q = if i / m == 2 {
            Vec3::new((i % 2) as f32 * 1e-3, 0.0, 0.0)
        } else {
            Vec3::ZERO
        };
    }
    p.warp.iter_mut().for_each(|q| *q = Vec3::ZERO);
    let fabric = FabricView::of(&s, &p);
    for style in [YarnStyle::Tube, YarnStyle::Ribbon { eye: Vec3::ZERO }] {
        let o = Options {
            yarn_style: style,
            ..Options::default()
        };
        for scale in [Scale::Panel, Scale::Yarn, Scale::Fiber] {
            let g = tessellate::tessellate_at(&fabric, scale, &o);
            check_buffers(&g);
            assert!(g.vertex_count() > 0);
            assert_eq!(
                g.vertex_count(),
                tessellate::patch_vertices(Region::whole(&p), m, n, scale, &o)
            );
        }
    }
}
