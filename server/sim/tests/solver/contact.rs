//! Self-contact and fabric-on-fabric contact (issue 21): two squares
//! dropped on each other on a table rest stacked a thickness apart (and
//! pass through each other without contact); a square dropped over a bar
//! onto the floor folds on itself with no cell of it crossing another,
//! checked by an exact triangle–triangle test written here.

use std::sync::Arc;

use glam::Vec3;
use twill_sim::contact::{Surface, cell_triangles, project};
use twill_sim::*;

use super::midpoints;

/// Steps fabrics together, each touching the others as the tick began.
fn tick_all(fabrics: &mut [CpuSolver], scene: &Scene) {
    let surfaces: Vec<Arc<Surface>> = (fabrics.iter().enumerate())
        .filter_map(|(k, f)| f.contact_surface(k as u32).map(Arc::new))
        .collect();
    for (k, f) in fabrics.iter_mut().enumerate() {
        let others = surfaces.iter().filter(|s| s.fabric != k as u32).cloned();
        f.set_neighbours(others.collect());
        f.tick(scene);
    }
}

fn square(n: usize, spacing: f32, corner: Vec3, contact: Option<Contact>) -> CpuSolver {
    square_with(n, spacing, corner, contact, SimParams::default())
}

fn square_with(
    n: usize,
    spacing: f32,
    corner: Vec3,
    contact: Option<Contact>,
    params: SimParams,
) -> CpuSolver {
    let spec = FabricSpec::panel(&preset("cotton-plain").unwrap(), n, n, spacing)
        .with_placement(Placement::flat(corner));
    let mut s = CpuSolver::new(spec, Model::Pair, params).unwrap();
    s.set_contact(contact).unwrap();
    s
}

fn table() -> Scene {
    Scene {
        colliders: vec![Collider::new(Shape::Plane {
            point: Vec3::ZERO,
            normal: Vec3::Y,
        })],
        ..Scene::default()
    }
}

/// How far `upper`'s points lie above `lower`'s cells, at least, over the
/// points that project onto one.
fn least_clearance(lower: &CpuSolver, upper: &CpuSolver) -> f32 {
    let (low, up) = (midpoints(lower), midpoints(upper));
    let tris = cell_triangles(lower.connectivity());
    let mut least = f32::INFINITY;
    for p in &up {
        for t in &tris {
            let [a, b, c] = t.map(|i| low[i as usize]);
            if let Some((w, n)) = project(*p, a, b, c)
                && w.iter().all(|&x| x >= 0.0)
            {
                let up_normal = if n.y < 0.0 { -n } else { n };
                least = least.min((*p - a).dot(up_normal));
            }
        }
    }
    least
}

#[test]
fn two_fabrics_dropped_on_each_other_rest_stacked() {
    let cotton = preset("cotton-plain").unwrap();
    let (n, spacing) = (24, 8e-3);
    let contact = Contact::for_fabric(cotton.yarn_diameter_m, spacing, true);
    let run = |contact: Option<Contact>| {
        let mut fabrics = vec![
            square(n, spacing, Vec3::new(-0.09, 0.01, 0.09), contact),
            // Smaller and turned a little, so its edges lie over the first's cells.
            square(n - 6, spacing, Vec3::new(-0.06, 0.03, 0.07), contact),
        ];
        let scene = table();
        let mut energy = 0.0;
        for tick in 0..120 {
            tick_all(&mut fabrics, &scene);
            if tick == 119 {
                energy = fabrics.iter().map(|f| f.energy().kinetic).sum::<f64>();
            }
        }
        (least_clearance(&fabrics[0], &fabrics[1]), energy)
    };
    let (apart, energy) = run(Some(contact));
    let (through, _) = run(None);
    eprintln!(
        "stacked: {apart} m apart (thickness {} m), {energy} J; without contact {through} m",
        contact.thickness_m
    );
    assert!(
        apart >= 0.8 * contact.thickness_m,
        "the upper square lies {apart} m above the lower one's cells; thickness {}",
        contact.thickness_m
    );
    assert!(
        apart < 4.0 * contact.thickness_m,
        "resting on it, not floating: {apart} m"
    );
    assert!(energy < 1e-4, "at rest: {energy} J");
    assert!(
        through < 0.5 * contact.thickness_m,
        "without contact they pass into each other ({through} m): the check can fail"
    );
}

/// Whether segment `p`–`q` passes through triangle `(a, b, c)` (its
/// inside, ends excluded; Möller–Trumbore).
pub(super) fn segment_hits(p: Vec3, q: Vec3, [a, b, c]: [Vec3; 3]) -> bool {
    let dir = q - p;
    let (e1, e2) = (b - a, c - a);
    let h = dir.cross(e2);
    let det = e1.dot(h);
    if det.abs() < 1e-12 {
        return false;
    }
    let f = 1.0 / det;
    let s = p - a;
    let u = f * s.dot(h);
    let qv = s.cross(e1);
    let v = f * dir.dot(qv);
    let t = f * e2.dot(qv);
    u > 0.0 && v > 0.0 && u + v < 1.0 && t > 0.0 && t < 1.0
}

/// Pairs of triangles sharing no vertex that cross, by an edge of one
/// through the other (sweep and prune along x, then the exact test).
fn crossings(points: &[Vec3], triangles: &[[u32; 3]]) -> usize {
    let corners = |t: &[u32; 3]| t.map(|i| points[i as usize]);
    let mut order: Vec<(f32, f32, usize)> = (triangles.iter().enumerate())
        .map(|(k, t)| {
            let v = corners(t);
            let xs = v.map(|p| p.x);
            (
                xs.iter().copied().fold(f32::INFINITY, f32::min),
                xs.iter().copied().fold(f32::NEG_INFINITY, f32::max),
                k,
            )
        })
        .collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut found = 0;
    for (i, &(_, hi, k)) in order.iter().enumerate() {
        let (tk, vk) = (triangles[k], corners(&triangles[k]));
        for &(lo2, _, j) in &order[i + 1..] {
            if lo2 > hi {
                break;
            }
            let tj = triangles[j];
            if tk.iter().any(|v| tj.contains(v)) {
                continue;
            }
            let vj = corners(&tj);
            let edges = |v: [Vec3; 3]| [(v[0], v[1]), (v[1], v[2]), (v[2], v[0])];
            let hit = edges(vk).iter().any(|&(p, q)| segment_hits(p, q, vj))
                || edges(vj).iter().any(|&(p, q)| segment_hits(p, q, vk));
            found += hit as usize;
        }
    }
    found
}

/// The least distance from a weave point to a cell it projects onto that
/// is more than `steps` weave points from it on the lattice (brute force).
fn least_gap(points: &[Vec3], triangles: &[[u32; 3]], m: usize, steps: usize) -> f32 {
    let far = |i: usize, j: u32| {
        let j = j as usize;
        (i % m).abs_diff(j % m) > steps || (i / m).abs_diff(j / m) > steps
    };
    let mut least = f32::INFINITY;
    for (i, p) in points.iter().enumerate() {
        for t in triangles {
            if !t.iter().all(|&j| far(i, j)) {
                continue;
            }
            let [a, b, c] = t.map(|j| points[j as usize]);
            if (*p - a).length() > 0.05 {
                continue;
            }
            if let Some((w, n)) = project(*p, a, b, c)
                && w.iter().all(|&x| x >= 0.0)
            {
                least = least.min((*p - a).dot(n).abs());
            }
        }
    }
    least
}

/// A 1 m square dropped over a 5 cm bar: its halves hang to the floor and
/// slide under the bar into each other. Faithful cotton at 48² (21 mm
/// cells), 5 s.
#[test]
fn a_square_folded_over_a_bar_never_crosses_itself() {
    let cotton = preset("cotton-plain").unwrap();
    let n = 48;
    let spacing = 1.0 / (n - 1) as f32;
    let contact = Contact::for_fabric(cotton.yarn_diameter_m, spacing, true);
    let high = 0.35;
    let corner = Vec3::new(-0.5, high + 0.03, 0.5);
    let mut scene = table();
    scene.colliders.push(Collider::new(Shape::Capsule {
        a: Vec3::new(-1.0, high, 0.0),
        b: Vec3::new(1.0, high, 0.0),
        radius: 0.025,
    }));
    let run = |contact: Option<Contact>| {
        let params = SimParams::for_method(Method::Faithful);
        let mut fabric = [square_with(n, spacing, corner, contact, params)];
        let tris = cell_triangles(fabric[0].connectivity());
        let mut worst = 0;
        for tick in 1..=300 {
            tick_all(&mut fabric, &scene);
            if tick % 10 == 0 {
                worst = worst.max(crossings(&midpoints(&fabric[0]), &tris));
            }
        }
        let gap = least_gap(&midpoints(&fabric[0]), &tris, n, 2);
        (worst, gap)
    };
    let (crossed, gap) = run(Some(contact));
    let (without, touching) = run(None);
    eprintln!(
        "folded: {crossed} crossing pairs at worst, layers {gap} m apart (thickness {} m); without contact {without} pairs, {touching} m",
        contact.thickness_m
    );
    assert_eq!(crossed, 0, "cells crossing each other in some 10th frame");
    assert!(
        gap >= 0.5 * contact.thickness_m,
        "layers {gap} m apart; thickness {}",
        contact.thickness_m
    );
    assert!(
        without > 0 && touching < 0.5 * contact.thickness_m,
        "without contact the halves cross ({without} pairs) and touch ({touching} m): the checks can fail"
    );
}

/// Contact is deterministic: the same bits on 1 and 2 threads, and after a
/// save and load mid-fall (contact is set again; it is not in the state).
#[test]
fn contact_is_the_same_bits_across_threads_and_a_restore() {
    let cotton = preset("cotton-plain").unwrap();
    let (n, spacing) = (20, 8e-3);
    let contact = Contact::for_fabric(cotton.yarn_diameter_m, spacing, true);
    let make = || {
        vec![
            square(n, spacing, Vec3::new(-0.08, 0.01, 0.08), Some(contact)),
            square(n - 6, spacing, Vec3::new(-0.05, 0.03, 0.06), Some(contact)),
        ]
    };
    let bits = |fs: &[CpuSolver]| -> Vec<u32> {
        fs.iter()
            .flat_map(|f| {
                let p = f.particles();
                p.weft
                    .iter()
                    .chain(&p.warp)
                    .flat_map(|v| v.to_array())
                    .map(f32::to_bits)
                    .collect::<Vec<_>>()
            })
            .collect()
    };
    let scene = table();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut fs = make();
            let mut saved = Vec::new();
            for tick in 0..60 {
                if tick == 20 {
                    saved = fs.iter().map(|f| f.save()).collect();
                }
                tick_all(&mut fs, &scene);
            }
            (bits(&fs), saved)
        })
    };
    let (one, saved) = run(1);
    let (two, _) = run(2);
    assert!(one == two, "1 and 2 threads differ");
    let mut again = make();
    for (f, st) in again.iter_mut().zip(&saved) {
        f.load(st).unwrap();
    }
    for _ in 20..60 {
        tick_all(&mut again, &scene);
    }
    assert!(bits(&again) == one, "a restore differs");
}
