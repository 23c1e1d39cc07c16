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
        poses: Vec::new(),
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

/// Commands the server sends a session itself: the message (journaled)
/// and the command it validated to.
pub type Setup = Vec<(pb::ClientMessage, crate::api::Command)>;

/// A scenario as the demo session's setup: its bodies as `AddBody`
/// commands (the repaired mesh as GLB, so a saved demo journals them),
/// then its commands due before the first tick; and the later commands
/// with their times, s.
pub fn scenario_setup(path: &std::path::Path) -> Result<(Setup, Vec<(f64, Setup)>)> {
    use crate::api::{BodyUpload, Command, validate};
    let scenario = crate::scenario::Scenario::load(path)?;
    let mut setup = Setup::new();
    for (body, skin) in scenario.load_bodies()? {
        // Journaled as the GLB a client would upload, its skin in it.
        let data = match &skin {
            Some(s) => crate::gltf_out::skinned_body_glb(body.mesh(), s)?,
            None => crate::gltf_out::body_glb(body.mesh())?,
        };
        let msg = pb::ClientMessage {
            seq: 0,
            command: Some(pb::client_message::Command::AddBody(pb::AddBody {
                name: body.name.clone(),
                data,
                cell_m: body.wanted_cell(),
            })),
        };
        let body = std::sync::Arc::new(body);
        let cmd = Command::AddBody(BodyUpload {
            body,
            skin: skin.map(std::sync::Arc::new),
            warnings: Vec::new(),
        });
        setup.push((msg, cmd));
    }
    let mut later: Vec<(f64, Setup)> = Vec::new();
    for tick in 0..scenario.ticks() {
        let due = scenario
            .due(tick)
            .map(|(i, c)| {
                let cmd = validate(&c.message)
                    .map_err(|e| anyhow::anyhow!("{}: command[{i}]: {e}", path.display()))?;
                Ok((c.message.clone(), cmd))
            })
            .collect::<Result<Setup>>()?;
        match tick {
            0 => setup.extend(due),
            _ if !due.is_empty() => later.push((tick as f64 / scenario.tick_rate_hz as f64, due)),
            _ => {}
        }
    }
    Ok((setup, later))
}
