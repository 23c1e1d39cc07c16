use glam::Vec3;

use super::*;

/// A sphere of radius `r` as an icosphere subdivided `levels` times.
fn icosphere(r: f32, levels: u32) -> BodyMesh {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut p: Vec<Vec3> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|&v| Vec3::from_array(v).normalize())
    .collect();
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mids = std::collections::HashMap::new();
        let mut mid = |a: u32, b: u32, p: &mut Vec<Vec3>| {
            *mids.entry((a.min(b), a.max(b))).or_insert_with(|| {
                p.push(((p[a as usize] + p[b as usize]) * 0.5).normalize());
                p.len() as u32 - 1
            })
        };
        let mut next = Vec::new();
        for [a, b, c] in f {
            let (ab, bc, ca) = (mid(a, b, &mut p), mid(b, c, &mut p), mid(c, a, &mut p));
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = next;
    }
    let p = p.into_iter().map(|v| v * r).collect();
    BodyMesh::new(p, f).unwrap().0
}

#[test]
fn the_grid_agrees_with_exact_projection_near_a_sphere() {
    let body = Body::new("ball", icosphere(0.2, 5), 4e-3).unwrap();
    let mut worst = 0.0f32;
    let mut worst_normal = 0.0f32;
    // Points from 8 mm inside to 8 mm outside, all around.
    for i in 0..2000 {
        let u = (i as f32 * 0.618_034).fract() * 2.0 - 1.0;
        let phi = i as f32 * 2.399_963;
        let dir = Vec3::new(
            (1.0 - u * u).sqrt() * phi.cos(),
            u,
            (1.0 - u * u).sqrt() * phi.sin(),
        );
        let off = ((i % 17) as f32 / 16.0 - 0.5) * 0.016;
        let p = dir * (0.2 + off);
        let (d, n) = body.distance(p, 0.0);
        let (e, m) = body.exact_distance(p);
        worst = worst.max((d - e).abs());
        worst_normal = worst_normal.max((n - m).length());
    }
    // Against the faceted mesh's own exact distance: trilinear error only.
    assert!(worst < 2e-4, "grid vs exact distance: {worst} m");
    assert!(worst_normal < 0.05, "grid vs exact normal: {worst_normal}");
    // Deep inside, far outside: the sign holds.
    assert!(body.distance(Vec3::ZERO, 0.0).0 < -0.15);
    assert!(body.distance(Vec3::new(0.0, 0.5, 0.0), 0.0).0 > 0.0);
    assert!(body.distance(Vec3::new(3.0, 0.0, 0.0), 0.0).0 > 0.0);
}

#[test]
fn a_body_round_trips_through_serde_bit_for_bit() {
    let body = Body::new("ball", icosphere(0.1, 3), 5e-3).unwrap();
    let json = serde_json::to_string(&body).unwrap();
    let back: Body = serde_json::from_str(&json).unwrap();
    assert_eq!(back, body);
    assert_eq!(back.field().samples, body.field().samples);
    assert_eq!(back.field().brick_slots, body.field().brick_slots);
}

#[test]
fn the_mannequin_is_closed_upright_and_facing_plus_z() {
    let started = std::time::Instant::now();
    let mesh = mannequin::mesh(8e-3).unwrap();
    let meshed = started.elapsed();
    let (lo, hi) = mesh.bounds();
    assert!(lo.y.abs() < 0.01, "feet at {}", lo.y);
    assert!((hi.y - mannequin::HEIGHT_M).abs() < 0.03, "top at {}", hi.y);
    // Nose and toes forward.
    assert!(hi.z > -lo.z, "front {} back {}", hi.z, lo.z);
    let tris = mesh.triangles.len();
    assert!((40_000..120_000).contains(&tris), "{tris} triangles");
    // A human's volume: ~0.06–0.08 m³.
    let v = mesh.volume();
    assert!((0.04..0.1).contains(&v), "volume {v} m³");
    let body = Body::new("mannequin", mesh, DEFAULT_CELL_M).unwrap();
    eprintln!(
        "mannequin: {tris} triangles, meshed in {meshed:?}, field {:?} ({} MiB, {} exact samples) in {:?}",
        body.field().dims,
        body.bytes() >> 20,
        body.field().exact_samples,
        started.elapsed() - meshed
    );
    // Inside the chest, outside in front of it, on the shoulder.
    assert!(body.distance(Vec3::new(0.0, 1.28, 0.0), 0.0).0 < -0.05);
    // In front of it: past the band, where the grid holds the band's width
    // (a lower bound); exactly, the chest's depth away.
    let front = Vec3::new(0.0, 1.28, 0.3);
    assert!(body.distance(front, 0.0).0 >= body.field().band * 0.999);
    assert!((body.exact_distance(front).0 - 0.195).abs() < 0.01);
    let (top, n) = body.distance(Vec3::new(0.16, 1.50, -0.01), 0.0);
    assert!(top > 0.0 && n.y > 0.5, "above the shoulder: {top} {n}");
}
