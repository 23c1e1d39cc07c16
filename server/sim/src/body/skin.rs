//! Skinned bodies: a skeleton of joints (glTF 2.0's skin: a hierarchy of
//! nodes with rest transforms and inverse bind matrices) and up to four
//! joint weights per vertex. A client sends joint rotations; the server
//! poses the mesh by linear blend skinning (glTF's own rule,
//! `v' = Σ wᵢ·Jᵢ·IBMᵢ·v`) and the solver meets the posed mesh
//! ([`super::pose`]).

use glam::{Affine3A, Mat4, Quat, Vec3};
use serde::{Deserialize, Serialize};

use super::{BodyError, BodyResult};

/// Most joints a skin may have.
pub const MAX_JOINTS: usize = 1024;

/// One joint: its parent (an index into the skin's joints), its rest
/// transform relative to that parent, and its inverse bind matrix.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Joint {
    pub name: String,
    pub parent: Option<u32>,
    pub translation: Vec3,
    pub rotation: Quat,
    pub scale: Vec3,
    pub inverse_bind: Mat4,
}

/// A skeleton, each vertex's joints and weights (weights sum to 1), and
/// the vertices as bound (glTF's mesh positions; the body's own mesh is
/// this skin at its rest rotations).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Skin {
    pub joints: Vec<Joint>,
    pub weights: Vec<[(u32, f32); 4]>,
    pub bind: Vec<Vec3>,
    /// Joints in an order where each parent comes before its children.
    order: Vec<u32>,
}

impl Skin {
    /// Checks the skeleton (parents in range, no cycles, finite transforms),
    /// the weights (one set per vertex of `bind`, joints in range, finite
    /// and non-negative, not all zero; normalised here) and `bind` (finite).
    pub fn new(
        joints: Vec<Joint>,
        mut weights: Vec<[(u32, f32); 4]>,
        bind: Vec<Vec3>,
    ) -> BodyResult<Skin> {
        let vertices = bind.len();
        if let Some(v) = bind.iter().position(|p| !p.is_finite()) {
            return Err(BodyError::Format(format!(
                "skin: bind vertex {v} is not finite"
            )));
        }
        let bad = |m: String| Err(BodyError::Format(format!("skin: {m}")));
        if joints.is_empty() || joints.len() > MAX_JOINTS {
            return bad(format!("{} joints (1..={MAX_JOINTS})", joints.len()));
        }
        if weights.len() != vertices {
            return bad(format!("{} weights for {vertices} vertices", weights.len()));
        }
        for (i, j) in joints.iter().enumerate() {
            let finite = j.translation.is_finite()
                && j.rotation.is_finite()
                && j.scale.is_finite()
                && j.inverse_bind.is_finite();
            if !finite || j.parent.is_some_and(|p| p as usize >= joints.len()) {
                return bad(format!(
                    "joint {i} (\"{}\") has a parent out of range or a non-finite transform",
                    j.name
                ));
            }
        }
        let order = order(&joints)
            .ok_or_else(|| BodyError::Format("skin: the joints' parents form a cycle".into()))?;
        for (v, set) in weights.iter_mut().enumerate() {
            let sum: f32 = set.iter().map(|w| w.1).sum();
            let fine = set
                .iter()
                .all(|&(j, w)| w.is_finite() && w >= 0.0 && (j as usize) < joints.len());
            if !fine || sum.is_nan() || sum <= 1e-6 {
                return bad(format!(
                    "vertex {v}'s weights {set:?} need joints in range and finite weights ≥ 0, not all zero"
                ));
            }
            set.iter_mut().for_each(|w| w.1 /= sum);
        }
        Ok(Skin {
            joints,
            weights,
            bind,
            order,
        })
    }

    /// The joints' world transforms with `rotations` (joint index, local
    /// rotation) in place of their rest rotations.
    pub fn world(&self, rotations: &[(u32, Quat)]) -> Vec<Affine3A> {
        let mut local: Vec<Quat> = self.joints.iter().map(|j| j.rotation).collect();
        for &(j, q) in rotations {
            if let Some(r) = local.get_mut(j as usize) {
                *r = q.normalize();
            }
        }
        let mut world = vec![Affine3A::IDENTITY; self.joints.len()];
        for &j in &self.order {
            let joint = &self.joints[j as usize];
            let own = Affine3A::from_scale_rotation_translation(
                joint.scale,
                local[j as usize],
                joint.translation,
            );
            world[j as usize] = match joint.parent {
                Some(p) => world[p as usize] * own,
                None => own,
            };
        }
        world
    }

    /// The mesh posed with `rotations`: every bound vertex moved by its
    /// joints' blended skinning matrices.
    pub fn pose(&self, rotations: &[(u32, Quat)]) -> Vec<Vec3> {
        let skinning: Vec<Affine3A> = (self.world(rotations).iter())
            .zip(&self.joints)
            .map(|(w, j)| *w * Affine3A::from_mat4(j.inverse_bind))
            .collect();
        (self.bind.iter())
            .zip(&self.weights)
            .map(|(&v, set)| {
                set.iter()
                    .filter(|w| w.1 > 0.0)
                    .map(|&(j, w)| skinning[j as usize].transform_point3(v) * w)
                    .sum()
            })
            .collect()
    }

    /// The joint named `name`.
    pub fn joint(&self, name: &str) -> Option<u32> {
        self.joints
            .iter()
            .position(|j| j.name == name)
            .map(|i| i as u32)
    }
}

/// Parents before children, or `None` for a cycle.
fn order(joints: &[Joint]) -> Option<Vec<u32>> {
    let mut depth = vec![usize::MAX; joints.len()];
    for start in 0..joints.len() {
        let mut chain = vec![start];
        while let Some(p) = joints[*chain.last()?].parent {
            if depth[p as usize] != usize::MAX {
                break;
            }
            if chain.len() > joints.len() {
                return None;
            }
            chain.push(p as usize);
        }
        let last = *chain.last()?;
        let mut d = match joints[last].parent {
            Some(p) if depth[p as usize] != usize::MAX => depth[p as usize] + 1,
            _ => 0,
        };
        for &j in chain.iter().rev() {
            if depth[j] == usize::MAX {
                depth[j] = d;
            }
            d = depth[j] + 1;
        }
    }
    let mut order: Vec<u32> = (0..joints.len() as u32).collect();
    order.sort_by_key(|&j| (depth[j as usize], j));
    Some(order)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn joint(name: &str, parent: Option<u32>, at: Vec3) -> Joint {
        Joint {
            name: name.into(),
            parent,
            translation: at,
            rotation: Quat::IDENTITY,
            scale: Vec3::ONE,
            inverse_bind: Mat4::IDENTITY,
        }
    }

    /// Two joints in a line; inverse binds from their rest world transforms.
    fn arm() -> Skin {
        let mut joints = vec![
            joint("shoulder", None, Vec3::ZERO),
            joint("elbow", Some(0), Vec3::new(1.0, 0.0, 0.0)),
        ];
        joints[1].inverse_bind = Mat4::from_translation(Vec3::new(-1.0, 0.0, 0.0));
        let weights = vec![
            [(0, 1.0), (0, 0.0), (0, 0.0), (0, 0.0)],
            [(0, 1.0), (1, 1.0), (0, 0.0), (0, 0.0)],
            [(1, 2.0), (0, 0.0), (0, 0.0), (0, 0.0)],
        ];
        let bind = vec![Vec3::new(0.5, 0.0, 0.0), Vec3::X, Vec3::new(2.0, 0.0, 0.0)];
        Skin::new(joints, weights, bind).unwrap()
    }

    #[test]
    fn rest_rotations_leave_the_mesh_as_bound() {
        let skin = arm();
        let posed = skin.pose(&[]);
        let bind = &skin.bind;
        for (a, b) in posed.iter().zip(bind) {
            assert!((*a - *b).length() < 1e-6, "{a} vs {b}");
        }
    }

    #[test]
    fn a_turned_elbow_carries_its_vertices_and_blends_between() {
        let skin = arm();
        let bind = skin.bind.clone();
        let quarter = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2);
        let posed = skin.pose(&[(skin.joint("elbow").unwrap(), quarter)]);
        // The elbow's own vertex swings to (1, 1); the shoulder's stays;
        // the one at the elbow, weighted half and half, stays at (1, 0)
        // (the elbow turns about itself).
        assert!((posed[0] - bind[0]).length() < 1e-6);
        assert!(
            (posed[2] - Vec3::new(1.0, 1.0, 0.0)).length() < 1e-6,
            "{}",
            posed[2]
        );
        assert!((posed[1] - Vec3::X).length() < 1e-6, "{}", posed[1]);
        // Turning the shoulder carries the elbow's vertex with it.
        let posed = skin.pose(&[(0, quarter)]);
        assert!(
            (posed[2] - Vec3::new(0.0, 2.0, 0.0)).length() < 1e-6,
            "{}",
            posed[2]
        );
    }

    #[test]
    fn bad_skins_are_refused() {
        let mut joints = vec![
            joint("a", Some(1), Vec3::ZERO),
            joint("b", Some(0), Vec3::ZERO),
        ];
        let w = vec![[(0, 1.0), (0, 0.0), (0, 0.0), (0, 0.0)]];
        let one = || vec![Vec3::ZERO];
        let e = Skin::new(joints.clone(), w.clone(), one()).unwrap_err();
        assert!(e.to_string().contains("cycle"), "{e}");
        joints[0].parent = None;
        assert!(
            Skin::new(joints.clone(), w.clone(), vec![Vec3::ZERO; 2]).is_err(),
            "one weight set short"
        );
        let nan = vec![[(0, f32::NAN), (0, 0.0), (0, 0.0), (0, 0.0)]];
        assert!(Skin::new(joints.clone(), nan, one()).is_err());
        let out = vec![[(9, 1.0), (0, 0.0), (0, 0.0), (0, 0.0)]];
        assert!(Skin::new(joints.clone(), out, one()).is_err());
        assert!(Skin::new(joints, w, vec![Vec3::NAN]).is_err());
    }
}
