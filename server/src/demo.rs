//! The demo: the session the server starts with, its fabric and breeze,
//! and the commands that set it up (`twill demo`, in `cli/demo.rs`, steps
//! the same fabric headless).

use anyhow::Result;
use glam::Vec3;
use twill_proto::v1 as pb;
use twill_sim::{Edge, FabricSpec, Model, Placement, Scene, SimParams, Solver, Wind, preset};

use crate::api::vec3_to_proto;
use crate::backend::Backend;

/// The session created at start.
pub const DEMO_SESSION: &str = "demo";

/// The demo fabric: a `size`² cotton plain-weave curtain hung by its top
/// edge, and the gusting breeze it hangs in.
pub fn demo_fabric(backend: &Backend, size: usize) -> Result<(Box<dyn Solver>, Scene)> {
    let cotton = preset("cotton-plain").ok_or_else(|| anyhow::anyhow!("cotton preset missing"))?;
    let spec = FabricSpec::panel(&cotton, size, size, 5e-3)
        .with_placement(Placement::hanging(Vec3::new(-0.16, 1.5, 0.0)));
    let mut solver = backend.solver(spec, Model::Pair, SimParams::default(), false)?;
    // Hung along its top edge, like a curtain on a rod.
    solver.pin_edge(Edge::First)?;
    let scene = Scene {
        wind: Wind::demo_breeze(),
        colliders: Vec::new(),
        motions: Vec::new(),
    };
    Ok((solver, scene))
}

/// The demo session's setup, as the API commands a client would send: a
/// `size`² cotton plain-weave curtain (5 mm weave points) hung by its top edge
/// in a gusting 1.5 m/s breeze, over a floor at y = 0 (where the viewer draws
/// its ground grid) that catches pieces cut loose.
pub fn demo_commands(size: u32) -> Vec<pb::ClientMessage> {
    use pb::client_message::Command as C;
    let spacing = 5e-3;
    let half_width = (size.max(1) - 1) as f32 * spacing / 2.0;
    vec![
        pb::ClientMessage {
            seq: 1,
            command: Some(C::CreateFabric(pb::CreateFabric {
                name: "demo curtain".into(),
                warp_count: size,
                weft_count: size,
                preset: "cotton-plain".into(),
                spacing_m: spacing,
                placement: Some(pb::Placement {
                    kind: pb::PlacementKind::Hanging as i32,
                    origin: Some(vec3_to_proto(Vec3::new(-half_width, 1.5, 0.0))),
                    rotation: None,
                }),
                model: pb::Model::Pair as i32,
                pin_edge: pb::Edge::Top as i32,
                ..Default::default()
            })),
        },
        pb::ClientMessage {
            seq: 2,
            command: Some(C::SetWind(pb::SetWind {
                wind: Some(crate::api::wind_to_proto(&Wind::demo_breeze())),
            })),
        },
        pb::ClientMessage {
            seq: 3,
            command: Some(C::AddCollider(pb::AddCollider {
                collider: Some(floor()),
            })),
        },
    ]
}

/// The demo's floor: the plane y = 0.
pub fn floor() -> pb::Collider {
    pb::Collider {
        shape: Some(pb::collider::Shape::Plane(pb::Plane {
            point: Some(vec3_to_proto(Vec3::ZERO)),
            normal: Some(vec3_to_proto(Vec3::Y)),
        })),
        thickness_m: 0.001,
        friction: 0.6,
    }
}
