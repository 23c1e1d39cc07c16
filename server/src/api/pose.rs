//! `PoseBody`: a body collider re-posed by streamed vertices (quantized
//! and coded like frames), by joint rotations of its skin, or back to rest.
//! The vertices are decoded here, off the session thread; what depends on
//! the body (its vertex count, its rest positions for a delta, its skin's
//! joint names) is checked by the session (`session/commands/pose.rs`).

use glam::Quat;
use twill_proto::codec::{self, Grid};
use twill_proto::v1 as pb;

use super::*;

/// Most vertices a streamed pose may carry: a closed mesh has about half
/// as many vertices as triangles, so no body has more than its triangle
/// limit (the session checks the body's own count).
pub const MAX_POSE_VERTICES: u32 = twill_sim::body::MAX_BODY_TRIANGLES as u32;

/// How a validated `PoseBody` poses its body.
#[derive(Clone, Debug, PartialEq)]
pub enum PoseSpec {
    /// Quantized planes (x, y, z) on `grid`: absolute for a keyframe, less
    /// the body's rest for a delta.
    Vertices {
        grid: Grid,
        delta: bool,
        values: Vec<i32>,
        count: u32,
    },
    /// Local rotations by joint name.
    Joints(Vec<(String, Quat)>),
    Rest,
}

pub(super) fn pose_body(c: &pb::PoseBody) -> ApiResult<Command> {
    use pb::pose_body::Pose;
    let spec = match c
        .pose
        .as_ref()
        .ok_or_else(|| ApiError::missing("pose_body.pose"))?
    {
        Pose::Vertices(v) => vertices(v)?,
        Pose::Joints(j) => {
            if j.joints.len() > twill_sim::body::skin::MAX_JOINTS {
                return Err(ApiError::range(
                    "pose_body.joints.joints",
                    format!(
                        "{} joint rotations; at most {}",
                        j.joints.len(),
                        twill_sim::body::skin::MAX_JOINTS
                    ),
                ));
            }
            let joints = (j.joints.iter().enumerate())
                .map(|(i, r)| {
                    let field = format!("pose_body.joints.joints[{i}]");
                    if r.joint.is_empty() || r.joint.len() > 256 {
                        return Err(ApiError::invalid(
                            format!("{field}.joint"),
                            "a joint's name is 1..=256 bytes",
                        ));
                    }
                    let q = quat(&r.rotation, &format!("{field}.rotation"))?;
                    Ok((r.joint.clone(), q))
                })
                .collect::<ApiResult<_>>()?;
            PoseSpec::Joints(joints)
        }
        Pose::Rest(_) => PoseSpec::Rest,
    };
    Ok(Command::PoseBody(c.collider_id, spec))
}

fn vertices(v: &pb::BodyVertices) -> ApiResult<PoseSpec> {
    let f = "pose_body.vertices";
    let kind: pb::FrameKind = known(v.kind, &format!("{f}.kind"))?;
    let delta = match kind {
        pb::FrameKind::Key => false,
        pb::FrameKind::Delta => true,
        pb::FrameKind::Unspecified => {
            return Err(ApiError::invalid(
                format!("{f}.kind"),
                "KEY or DELTA, not unspecified",
            ));
        }
    };
    let (lo, hi) = (
        vec3(&v.grid_min, &format!("{f}.grid_min"))?,
        vec3(&v.grid_max, &format!("{f}.grid_max"))?,
    );
    if !(hi - lo).cmpgt(glam::Vec3::ZERO).all() {
        return Err(ApiError::invalid(
            format!("{f}.grid_max"),
            format!("the box needs grid_max > grid_min on every axis ({lo} .. {hi})"),
        ));
    }
    if !(1..=MAX_POSE_VERTICES).contains(&v.vertex_count) {
        return Err(ApiError::range(
            format!("{f}.vertex_count"),
            format!("{} vertices; 1..={MAX_POSE_VERTICES}", v.vertex_count),
        ));
    }
    let n = v.vertex_count as usize;
    let values = codec::decode_values(&v.data, 3 * n, n, n, 1)
        .map_err(|e| ApiError::invalid(format!("{f}.data"), format!("{f}.data: {e}")))?;
    if !delta
        && let Some((i, x)) = values
            .iter()
            .enumerate()
            .find(|(_, x)| !(0..=65535).contains(*x))
    {
        return Err(ApiError::range(
            format!("{f}.data"),
            format!("value {i} of the keyframe is {x}, outside 0..=65535"),
        ));
    }
    Ok(PoseSpec::Vertices {
        grid: Grid {
            min: lo.to_array(),
            max: hi.to_array(),
        },
        delta,
        values,
        count: v.vertex_count,
    })
}

/// Vertices as little-endian f32 x, y, z: a pose's tag is the CRC-32 of
/// these bytes, and `GET …/colliders/{id}/pose` answers them.
pub fn vertex_bytes(vertices: &[glam::Vec3]) -> Vec<u8> {
    (vertices.iter())
        .flat_map(|v| v.to_array())
        .flat_map(f32::to_le_bytes)
        .collect()
}

/// The `BodyVertices` a client sends for `positions` on `grid` (a
/// keyframe; `rest`'s quantized values taken away for a delta): what the
/// tests and the Python client send.
pub fn encode_vertices(
    positions: &[[f32; 3]],
    grid: Grid,
    rest: Option<&[[f32; 3]]>,
) -> Option<pb::BodyVertices> {
    let q = grid.quantize(positions)?;
    let values: Vec<i32> = match rest {
        Some(rest) => {
            let base = grid.quantize(rest)?;
            q.iter()
                .zip(&base)
                .map(|(&a, &b)| a as i32 - b as i32)
                .collect()
        }
        None => q.iter().map(|&a| a as i32).collect(),
    };
    let n = positions.len();
    let v = |a: [f32; 3]| pb::Vec3 {
        x: a[0],
        y: a[1],
        z: a[2],
    };
    Some(pb::BodyVertices {
        kind: if rest.is_some() {
            pb::FrameKind::Delta
        } else {
            pb::FrameKind::Key
        } as i32,
        grid_min: Some(v(grid.min)),
        grid_max: Some(v(grid.max)),
        vertex_count: n as u32,
        data: codec::encode_values(&values, n, n, 1, 6),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refused(pose: pb::pose_body::Pose) -> ApiError {
        let msg = pb::ClientMessage {
            seq: 1,
            command: Some(pb::client_message::Command::PoseBody(pb::PoseBody {
                collider_id: 1,
                pose: Some(pose),
            })),
        };
        crate::api::validate(&msg).unwrap_err()
    }

    #[test]
    fn bad_poses_are_refused_naming_the_field() {
        let grid = Grid {
            min: [0.0; 3],
            max: [1.0; 3],
        };
        let good = encode_vertices(&[[0.5; 3], [0.25; 3]], grid, None).unwrap();
        // A key round trips within half a grid step.
        let msg = pb::ClientMessage {
            seq: 1,
            command: Some(pb::client_message::Command::PoseBody(pb::PoseBody {
                collider_id: 1,
                pose: Some(pb::pose_body::Pose::Vertices(good.clone())),
            })),
        };
        match crate::api::validate(&msg).unwrap() {
            Command::PoseBody(
                1,
                PoseSpec::Vertices {
                    grid: g, values, ..
                },
            ) => {
                let q: Vec<u16> = values.iter().map(|&v| v as u16).collect();
                let back = g.dequantize(&q);
                assert!((back[0][0] - 0.5).abs() < 1e-4 && (back[1][2] - 0.25).abs() < 1e-4);
            }
            other => panic!("{other:?}"),
        }
        use pb::pose_body::Pose;
        let mut torn = good.clone();
        torn.data.truncate(torn.data.len() / 2);
        assert_eq!(
            refused(Pose::Vertices(torn)).field,
            "pose_body.vertices.data"
        );
        let mut unkind = good.clone();
        unkind.kind = 0;
        assert_eq!(
            refused(Pose::Vertices(unkind)).field,
            "pose_body.vertices.kind"
        );
        let mut flat = good.clone();
        flat.grid_max = flat.grid_min;
        assert_eq!(
            refused(Pose::Vertices(flat)).field,
            "pose_body.vertices.grid_max"
        );
        let mut nan = good.clone();
        nan.grid_min = Some(pb::Vec3 {
            x: f32::NAN,
            y: 0.0,
            z: 0.0,
        });
        assert_eq!(
            refused(Pose::Vertices(nan)).field,
            "pose_body.vertices.grid_min"
        );
        let mut none = good;
        none.vertex_count = 0;
        assert_eq!(
            refused(Pose::Vertices(none)).field,
            "pose_body.vertices.vertex_count"
        );
        let joint = |q: pb::Quat| {
            Pose::Joints(pb::JointPose {
                joints: vec![pb::JointRotation {
                    joint: "upper_arm.L".into(),
                    rotation: Some(q),
                }],
            })
        };
        let e = refused(joint(pb::Quat {
            x: f32::NAN,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }));
        assert_eq!(e.field, "pose_body.joints.joints[0].rotation");
        let e = refused(joint(pb::Quat {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 3.0,
        }));
        assert!(e.message.contains("unit"), "{}", e.message);
    }
}
