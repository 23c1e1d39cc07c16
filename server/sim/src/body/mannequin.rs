//! twill's own mannequin: a neutral human body, ~1.70 m, feet on y = 0,
//! facing +z, arms slightly away from the sides (an A pose). Written here,
//! not taken from a body model, so it ships under the project's licence.
//! The body is a smooth union of capsules and ellipsoids (a signed
//! distance function), meshed by naive surface nets (fast-surface-nets)
//! and repaired into a closed mesh like any uploaded body.

use fast_surface_nets::ndshape::{RuntimeShape, Shape};
use fast_surface_nets::{SurfaceNetsBuffer, surface_nets};
use glam::Vec3;

use super::mesh::{BodyMesh, BodyResult};
use super::skin::{Joint, Skin};

/// The mannequin's height, m.
pub const HEIGHT_M: f32 = 1.70;

/// The meshing cell the mannequin is built at (~68.5k triangles).
pub const CELL_M: f32 = 8e-3;

/// Where the upper arms point as built: this many degrees out from
/// straight down (from the shoulder joint to the elbow).
pub const ARMS_DEG: f32 = 12.99;

/// The arms of the try-on pose: far enough from the sides that a sleeve
/// closes under the arm without meeting the torso (42°: surface nets
/// meshes 40°, 43°–46° with an edge shared by three triangles there).
pub const TRYON_ARMS_DEG: f32 = 42.0;

/// The arm angles, degrees out from down, a mannequin may be built with
/// (down to straight out).
pub const ARMS_RANGE_DEG: std::ops::RangeInclusive<f32> = 0.0..=90.0;

/// The shoulder joints, right then left (the arms turn about them).
const SHOULDERS: [Vec3; 2] = [Vec3::new(-0.19, 1.37, -0.01), Vec3::new(0.19, 1.37, -0.01)];

/// One primitive of the body, in metres.
#[derive(Clone, Copy, Debug)]
enum Part {
    /// A segment swept by a radius that runs linearly from `ra` to `rb`.
    Limb { a: Vec3, b: Vec3, ra: f32, rb: f32 },
    /// An axis-aligned ellipsoid.
    Blob { centre: Vec3, radii: Vec3 },
}

impl Part {
    fn distance(&self, p: Vec3) -> f32 {
        match *self {
            Part::Limb { a, b, ra, rb } => {
                let ab = b - a;
                let h = ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
                (p - (a + ab * h)).length() - (ra + (rb - ra) * h)
            }
            Part::Blob { centre, radii } => {
                // The ellipsoid bound of Quílez: exact on the axes, a close
                // under-estimate between them, smooth everywhere.
                let q = (p - centre) / radii;
                let k0 = q.length();
                let k1 = ((p - centre) / (radii * radii)).length();
                if k1 > 0.0 {
                    k0 * (k0 - 1.0) / k1
                } else {
                    -radii.min_element()
                }
            }
        }
    }
}

/// The parts: head, neck, torso (chest, waist, hips), shoulders, arms,
/// hands, legs and feet, mirrored in x; the arms (upper arm, forearm,
/// hand) turned in the body's plane to point `arms_deg` out from down.
fn parts(arms_deg: f32) -> Vec<Part> {
    let limb = |a: [f32; 3], b: [f32; 3], ra: f32, rb: f32| Part::Limb {
        a: Vec3::from_array(a),
        b: Vec3::from_array(b),
        ra,
        rb,
    };
    let blob = |c: [f32; 3], r: [f32; 3]| Part::Blob {
        centre: Vec3::from_array(c),
        radii: Vec3::from_array(r),
    };
    let mut parts = vec![
        blob([0.0, 1.585, 0.005], [0.075, 0.105, 0.09]), // head
        blob([0.0, 1.56, 0.085], [0.014, 0.022, 0.02]),  // nose (faces +z)
        limb([0.0, 1.43, -0.005], [0.0, 1.52, 0.0], 0.055, 0.05), // neck
        blob([0.0, 1.28, 0.0], [0.165, 0.16, 0.105]),    // chest
        blob([0.0, 1.06, 0.0], [0.135, 0.14, 0.095]),    // waist
        blob([0.0, 0.93, -0.005], [0.17, 0.12, 0.11]),   // hips
        limb([-0.16, 1.385, -0.01], [0.16, 1.385, -0.01], 0.06, 0.06), // shoulder line
    ];
    for side in [-1.0f32, 1.0] {
        let x = |v: f32| v * side;
        let turn = arm_turn(side, arms_deg);
        let arm = |part: Part| match part {
            Part::Limb { a, b, ra, rb } => Part::Limb {
                a: turn.transform_point3(a),
                b: turn.transform_point3(b),
                ra,
                rb,
            },
            // The hand is nearly a sphere: its centre turns, its axes stay.
            Part::Blob { centre, radii } => Part::Blob {
                centre: turn.transform_point3(centre),
                radii,
            },
        };
        parts.extend(
            [
                limb([x(0.19), 1.37, -0.01], [x(0.25), 1.11, -0.01], 0.048, 0.04), // upper arm
                limb([x(0.25), 1.11, -0.01], [x(0.29), 0.86, 0.02], 0.038, 0.03),  // forearm
                blob([x(0.30), 0.79, 0.025], [0.022, 0.07, 0.045]),                // hand
            ]
            .map(arm),
        );
        parts.extend([
            limb([x(0.09), 0.90, 0.0], [x(0.10), 0.49, 0.0], 0.085, 0.055), // thigh
            limb([x(0.10), 0.49, 0.0], [x(0.10), 0.09, -0.01], 0.052, 0.037), // shin
            limb([x(0.10), 0.038, -0.04], [x(0.11), 0.032, 0.15], 0.038, 0.03), // foot
        ]);
    }
    parts
}

/// The turn of the arm on `side` (−1 right, +1 left) about its shoulder
/// joint, from the built [`ARMS_DEG`] to `arms_deg` out from down.
fn arm_turn(side: f32, arms_deg: f32) -> glam::Affine3A {
    let shoulder = SHOULDERS[usize::from(side > 0.0)];
    let angle = side * (arms_deg - ARMS_DEG).to_radians();
    glam::Affine3A::from_translation(shoulder)
        * glam::Affine3A::from_rotation_z(angle)
        * glam::Affine3A::from_translation(-shoulder)
}

/// Polynomial smooth minimum (Quílez), blending over `k` metres.
fn smooth_min(a: f32, b: f32, k: f32) -> f32 {
    let h = (0.5 + 0.5 * (b - a) / k).clamp(0.0, 1.0);
    b + (a - b) * h - k * h * (1.0 - h)
}

/// The body's signed distance at `p`, m (negative inside).
pub fn distance(p: Vec3) -> f32 {
    distance_of(&parts(ARMS_DEG), p)
}

fn distance_of(parts: &[Part], p: Vec3) -> f32 {
    parts
        .iter()
        .map(|part| part.distance(p))
        .reduce(|a, b| smooth_min(a, b, 0.025))
        .unwrap_or(f32::INFINITY)
}

/// The mannequin meshed at `cell_m` (8 mm gives ~70k triangles).
pub fn mesh(cell_m: f32) -> BodyResult<BodyMesh> {
    mesh_with_arms(cell_m, ARMS_DEG)
}

/// The mannequin meshed at `cell_m` with its upper arms `arms_deg` out
/// from straight down (its own pose is [`ARMS_DEG`]; the try-on pose
/// [`TRYON_ARMS_DEG`]).
pub fn mesh_with_arms(cell_m: f32, arms_deg: f32) -> BodyResult<BodyMesh> {
    let parts = parts(arms_deg);
    // The box the built pose is meshed in, grown to hold raised arms.
    let (mut lo, mut hi) = (
        Vec3::new(-0.45, -0.02, -0.2),
        Vec3::new(0.45, HEIGHT_M + 0.05, 0.25),
    );
    for part in &parts {
        let (a, b) = match *part {
            Part::Limb { a, b, ra, rb } => {
                let r = Vec3::splat(ra.max(rb) + 0.03);
                (a.min(b) - r, a.max(b) + r)
            }
            Part::Blob { centre, radii } => (centre - radii - 0.03, centre + radii + 0.03),
        };
        // Turned in the body's plane, arms reach out in x and up in y; the
        // box's other sides stay where the built pose has them, so its
        // mesh is the same at every cell.
        (lo.x, hi.x, hi.y) = (lo.x.min(a.x), hi.x.max(b.x), hi.y.max(b.y));
    }
    let n = ((hi - lo) / cell_m).ceil().as_uvec3() + glam::UVec3::ONE;
    let shape = RuntimeShape::<u32, 3>::new([n.x, n.y, n.z]);
    let mut sdf = vec![0.0f32; shape.usize()];
    for (i, v) in sdf.iter_mut().enumerate() {
        let [x, y, z] = shape.delinearize(i as u32);
        let p = lo + Vec3::new(x as f32, y as f32, z as f32) * cell_m;
        // The floor at y = 0 flattens the soles.
        *v = distance_of(&parts, p).max(-p.y);
    }
    let mut out = SurfaceNetsBuffer::default();
    surface_nets(&sdf, &shape, [0; 3], [n.x - 1, n.y - 1, n.z - 1], &mut out);
    let positions = out
        .positions
        .iter()
        .map(|&p| lo + Vec3::from_array(p) * cell_m)
        .collect();
    let triangles = out
        .indices
        .chunks_exact(3)
        .map(|t| [t[0], t[1], t[2]])
        .collect();
    BodyMesh::new(positions, triangles).map(|(mesh, _)| mesh)
}

/// The mannequin's joints, its arms `arms_deg` out from down: name, parent
/// and place (its rest rotations are the identity). The parts' bones are
/// listed in [`bone_of`].
fn joints(arms_deg: f32) -> Vec<(String, Option<u32>, Vec3)> {
    let mut joints = vec![
        ("hips".to_string(), None, Vec3::new(0.0, 0.93, 0.0)),
        ("spine".into(), Some(0), Vec3::new(0.0, 1.06, 0.0)),
        ("chest".into(), Some(1), Vec3::new(0.0, 1.25, 0.0)),
        ("neck".into(), Some(2), Vec3::new(0.0, 1.43, 0.0)),
        ("head".into(), Some(3), Vec3::new(0.0, 1.52, 0.0)),
    ];
    // Right (−x) then left (+x): the mannequin faces +z.
    for (side, tag) in [(-1.0f32, "R"), (1.0, "L")] {
        let base = joints.len() as u32;
        let x = |v: f32| v * side;
        let turn = arm_turn(side, arms_deg);
        let arm = |p: Vec3| turn.transform_point3(p);
        joints.extend([
            (
                format!("upper_arm.{tag}"),
                Some(2),
                arm(Vec3::new(x(0.19), 1.37, -0.01)),
            ),
            (
                format!("forearm.{tag}"),
                Some(base),
                arm(Vec3::new(x(0.25), 1.11, -0.01)),
            ),
            (
                format!("hand.{tag}"),
                Some(base + 1),
                arm(Vec3::new(x(0.29), 0.86, 0.02)),
            ),
            (
                format!("thigh.{tag}"),
                Some(0),
                Vec3::new(x(0.09), 0.90, 0.0),
            ),
            (
                format!("shin.{tag}"),
                Some(base + 3),
                Vec3::new(x(0.10), 0.49, 0.0),
            ),
            (
                format!("foot.{tag}"),
                Some(base + 4),
                Vec3::new(x(0.10), 0.09, -0.01),
            ),
        ]);
    }
    joints
}

/// The joint that moves part `k` of [`parts`].
fn bone_of(k: usize) -> u32 {
    match k {
        0 | 1 => 4,        // head, nose
        2 => 3,            // neck
        3 | 6 => 2,        // chest, shoulder line
        4 => 1,            // waist
        5 => 0,            // hips
        k => k as u32 - 2, // the limbs, in the joints' order
    }
}

/// How far, m, the weights blend from one part's bone to the next.
const BLEND_M: f32 = 0.012;

/// A skin for the mannequin's `mesh`: each vertex weighted to the bones
/// of the up to four parts nearest it, by `exp(−(d − d_min)/BLEND_M)`
/// of the parts' distances, so joints bend smoothly.
pub fn skin(mesh: &BodyMesh) -> BodyResult<Skin> {
    skin_with_arms(mesh, ARMS_DEG)
}

/// A skin for [`mesh_with_arms`] at `arms_deg`: the same bones, placed
/// where that pose puts them (its bind pose).
pub fn skin_with_arms(mesh: &BodyMesh, arms_deg: f32) -> BodyResult<Skin> {
    let parts = parts(arms_deg);
    let placed = joints(arms_deg);
    let joints: Vec<Joint> = (placed.iter())
        .map(|(name, parent, at)| Joint {
            name: name.clone(),
            parent: *parent,
            translation: *at - parent.map_or(Vec3::ZERO, |p| placed[p as usize].2),
            rotation: glam::Quat::IDENTITY,
            scale: Vec3::ONE,
            inverse_bind: glam::Mat4::from_translation(-*at),
        })
        .collect();
    let weights = (mesh.positions.iter())
        .map(|&p| {
            let mut near = vec![f32::INFINITY; joints.len()];
            for (k, part) in parts.iter().enumerate() {
                let b = bone_of(k) as usize;
                near[b] = near[b].min(part.distance(p));
            }
            let mut ranked: Vec<(u32, f32)> = (0..joints.len() as u32)
                .map(|b| (b, near[b as usize]))
                .collect();
            ranked.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
            let nearest = ranked[0].1;
            let mut set = [(0u32, 0.0f32); 4];
            for (slot, &(b, d)) in set.iter_mut().zip(&ranked) {
                *slot = (b, (-(d - nearest) / BLEND_M).exp());
            }
            set
        })
        .collect();
    Skin::new(joints, weights, mesh.positions.clone())
}
