//! Geometry streaming end to end: the client's camera drives the level of
//! detail on the server; frames carry tessellated buffers; topology goes
//! only with a level-of-detail switch or a tear.

use std::time::Duration;

use anyhow::{Context, Result, bail};
use twill_client::{Body, Client, Command, GeometryView, cmd};
use twill_e2e::*;
use twill_proto::v1 as pb;
use twill_sim::tessellate::{Options, Region, Scale, patch_vertices};

const M: u32 = 32;

/// Reads geometry frames of `fabric` until one with a topology other than
/// `old` arrives (an LOD switch or a tear); returns it.
async fn new_topology(c: &mut Client, fabric: u32, old: u64) -> Result<pb::Topology> {
    for _ in 0..600 {
        if let Some(Body::Geometry(g)) = c.next().await?.body
            && g.fabric_id == fabric
            && g.topology_id != old
        {
            match g.topology {
                Some(t) => return Ok(t),
                None => bail!("topology {} arrived without its buffers", g.topology_id),
            }
        }
    }
    bail!("no new topology in 600 messages")
}

fn scales(t: &pb::Topology) -> Vec<i32> {
    t.patches.iter().map(|p| p.scale).collect()
}

/// Vertices the documented formula gives for a topology's patches, untorn.
fn expected_vertices(t: &pb::Topology) -> (usize, usize) {
    let (mut tri, mut lines) = (0, 0);
    for p in &t.patches {
        let region = Region {
            s0: p.s0 as usize,
            s1: p.s1 as usize,
            t0: p.t0 as usize,
            t1: p.t1 as usize,
        };
        let scale = match pb::Scale::try_from(p.scale).unwrap() {
            pb::Scale::Panel => Scale::Panel,
            pb::Scale::Yarn => Scale::Yarn,
            _ => Scale::Fiber,
        };
        let v = patch_vertices(region, M as usize, M as usize, scale, &Options::default());
        if scale == Scale::Fiber {
            lines += v
        } else {
            tri += v
        }
    }
    (tri, lines)
}

/// Calm air, and a 32×32 curtain, 1 cm weave points, hanging from its
/// top edge at (0, 1.5, 0) down to y ≈ 1.19. Returns its id.
async fn calm_curtain(c: &mut Client) -> Result<u32> {
    c.ok(Command::SetWind(pb::SetWind {
        wind: Some(pb::Wind::default()),
    }))
    .await?;
    let create = pb::CreateFabric {
        spacing_m: 0.01,
        ..cmd::hanging(M, [0.0, 1.5, 0.0])
    };
    let ack = c.ok(Command::CreateFabric(create)).await?;
    Ok(ack.outcome.context("no outcome")?.fabric_id)
}

/// A geometry subscription to `id`: 16² patches, yarns from 15 to 400.
fn geometry(id: u32, vertex_budget: u32, ribbons: bool) -> Command {
    Command::Subscribe(pb::Subscribe {
        fabric_ids: vec![id],
        rate_hz: 0.0,
        kind: pb::StreamKind::Geometry as i32,
        geometry: Some(pb::GeometryOptions {
            patch: 16,
            vertex_budget,
            d_micro: 15.0,
            d_meso: 400.0,
            ribbons,
        }),
        fit_map: false,
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_camera_drives_level_of_detail_and_topology_goes_only_on_change() -> Result<()> {
    tokio::time::timeout(Duration::from_secs(120), async {
        let server = start(config()).await?;
        let mut c = editor(&server, "g").await?;
        let id = calm_curtain(&mut c).await?;
        let geometry = |budget: u32| geometry(id, budget, false);
        c.ok(geometry(0)).await?;

        let first = panel_quads_without_a_camera(&mut c, id).await?;
        let near = the_camera_refines_near_patches(&mut c, id, first).await?;

        // A tear changes the topology too.
        let y = 1.5 - 0.155;
        c.ok(cmd::cut(id, &[[-0.1, y, 0.0], [0.5, y, 0.0]])).await?;
        let t = new_topology(&mut c, id, near).await?;
        let (tri, lines) = expected_vertices(&t);
        assert!(
            (t.triangle_vertices as usize) < tri || (t.line_vertices as usize) < lines,
            "a torn fabric has fewer vertices than the untorn formula"
        );

        // A vertex budget coarsens the farthest patches first.
        // (A new subscription sends its topology with its first frame.)
        let torn = c.geometry[&id].topology_id;
        c.ok(geometry(4000)).await?;
        let t = loop {
            if let Some(Body::Geometry(g)) = c.next().await?.body {
                if let Some(t) = g.topology {
                    break t;
                }
                assert_eq!(
                    g.topology_id, torn,
                    "frames between carry the known topology"
                );
            }
        };
        assert!(
            t.triangle_vertices + t.line_vertices <= 4000,
            "{} vertices",
            t.triangle_vertices + t.line_vertices
        );
        assert_eq!(c.undecodable_frames, 0);
        server.shutdown().await
    })
    .await?
}

/// No camera: four patches of panel quads with the formula's counts, then
/// frames of positions only under the same topology, the vertices moving
/// with the curtain. Returns the topology id.
async fn panel_quads_without_a_camera(c: &mut Client, id: u32) -> Result<u64> {
    // No camera: four patches of panel quads, with the formula's counts.
    let t = new_topology(c, id, 0).await?;
    assert_eq!(scales(&t), vec![pb::Scale::Panel as i32; 4]);
    assert_eq!(
        (t.triangle_vertices as usize, t.line_vertices as usize),
        expected_vertices(&t)
    );
    assert_eq!(t.line_vertices, 0);
    let first = c.geometry[&id].topology_id;
    let start_positions = c.geometry[&id].positions.clone();
    // Later frames: positions only, same topology, indices in range.
    let before = c.geometry[&id].topologies;
    for _ in 0..20 {
        if let Some(Body::Geometry(g)) = c.next().await?.body {
            assert_eq!(g.topology_id, first);
            assert!(g.topology.is_none(), "topology is sent once");
        }
    }
    let v = &c.geometry[&id];
    assert_eq!(v.topologies, before);
    assert!(v.frames >= 20);
    // The server refreshes its kept tessellation: the curtain moves in
    // the wind, and so do the vertices.
    let moved = v
        .positions
        .iter()
        .zip(&start_positions)
        .map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0f32, f32::max))
        .fold(0.0f32, f32::max);
    assert!(moved > 1e-4, "vertices moved {moved} m in 20 frames");
    assert!(v.indices.iter().all(|&i| (i as usize) < v.positions.len()));
    assert_eq!(v.normals.len(), t.triangle_vertices as usize);
    assert!(
        v.normals
            .iter()
            .all(|n| ((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt() - 1.0).abs() < 0.03)
    );
    // The panel vertices lie on the curtain.
    assert!(
        v.positions
            .iter()
            .all(|p| p[1] > 1.1 && p[1] < 1.51 && p[0] > -0.05 && p[0] < 0.37),
        "positions on the fabric"
    );
    Ok(first)
}

/// A camera 1.5 m away gives yarn tubes everywhere; 5 cm from a corner,
/// that patch's fibers. Returns the last topology id.
async fn the_camera_refines_near_patches(c: &mut Client, id: u32, first: u64) -> Result<u64> {
    // A camera 1.5 m away (d = 150): yarn tubes everywhere.
    c.ok(Command::Camera(pb::Camera {
        eye: cmd::v3(0.15, 1.35, -1.5),
        target: cmd::v3(0.15, 1.35, 0.0),
        fov_y_rad: 0.8,
    }))
    .await?;
    let t = new_topology(c, id, first).await?;
    assert_eq!(scales(&t), vec![pb::Scale::Yarn as i32; 4]);
    assert_eq!(
        (t.triangle_vertices as usize, t.line_vertices as usize),
        expected_vertices(&t)
    );
    let yarn = c.geometry[&id].topology_id;

    // 5 cm from the top-left corner (d = 5 there, d_micro = 15): that
    // patch shows fibers as line strips, the farther ones yarns.
    c.ok(Command::Camera(pb::Camera {
        eye: cmd::v3(0.0, 1.5, -0.05),
        target: cmd::v3(0.0, 1.5, 0.0),
        fov_y_rad: 0.8,
    }))
    .await?;
    let t = new_topology(c, id, yarn).await?;
    assert_eq!(
        t.patches[0].scale,
        pb::Scale::Fiber as i32,
        "{:?}",
        scales(&t)
    );
    assert!(
        t.patches.iter().any(|p| p.scale != pb::Scale::Fiber as i32),
        "{:?}",
        scales(&t)
    );
    assert_eq!(
        (t.triangle_vertices as usize, t.line_vertices as usize),
        expected_vertices(&t)
    );
    assert_eq!(*t.strip_offsets.last().unwrap(), t.line_vertices);
    let near = c.geometry[&id].topology_id;
    Ok(near)
}

/// The eye of a camera 1.5 m in front of (`side` = −1) or behind (+1) the
/// 32×32 curtain, at its middle: yarns everywhere (d = 150).
fn camera_at(side: f32) -> ([f32; 3], Command) {
    let eye = [0.155, 1.345, 1.5 * side];
    let camera = Command::Camera(pb::Camera {
        eye: cmd::v3(eye[0], eye[1], eye[2]),
        target: cmd::v3(0.155, 1.345, 0.0),
        fov_y_rad: 0.8,
    });
    (eye, camera)
}

/// Reads geometry frames of `fabric` until one of a tick after `tick`.
async fn geometry_after(c: &mut Client, fabric: u32, tick: u64) -> Result<()> {
    for _ in 0..600 {
        if let Some(Body::Geometry(g)) = c.next().await?.body
            && g.fabric_id == fabric
            && g.tick > tick
        {
            return Ok(());
        }
    }
    bail!("no geometry frame after tick {tick} in 600 messages")
}

/// Of the triangle vertices, the share whose normal faces `eye`.
fn facing(v: &GeometryView, eye: [f32; 3]) -> f64 {
    let faces = v
        .normals
        .iter()
        .zip(&v.positions)
        .filter(|(n, p)| (0..3).map(|k| n[k] * (eye[k] - p[k])).sum::<f32>() > 0.0)
        .count();
    faces as f64 / v.normals.len() as f64
}

/// `ribbons`: each yarn sample gets 2 vertices instead of a tube's 6
/// (`Options::default().tube_sides`), so the same yarn patches have a
/// third of the tubes' triangle vertices; every ribbon faces the eye
/// (its normal is the part of the view ray across the yarn), and turns
/// when the eye goes round to the other side. Tubes, the reference, face
/// every way: about half their normals face any eye.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ribbons_take_a_third_of_the_vertices_and_face_the_eye() -> Result<()> {
    tokio::time::timeout(Duration::from_secs(120), async {
        let server = start(config()).await?;
        let mut c = editor(&server, "ribbons").await?;
        let id = calm_curtain(&mut c).await?;
        let geometry = |ribbons: bool| geometry(id, 0, ribbons);
        let (front, camera) = camera_at(-1.0);
        c.ok(camera).await?;
        c.ok(geometry(false)).await?;
        let tubes = new_topology(&mut c, id, 0).await?;
        assert_eq!(scales(&tubes), vec![pb::Scale::Yarn as i32; 4]);
        let tube_facing = facing(&c.geometry[&id], front);
        assert!(
            (0.3..0.7).contains(&tube_facing),
            "{tube_facing} of the tubes' normals face the eye"
        );

        c.ok(geometry(true)).await?;
        let tube_topology = c.geometry[&id].topology_id;
        let ribbons = new_topology(&mut c, id, tube_topology).await?;
        assert_eq!(scales(&ribbons), vec![pb::Scale::Yarn as i32; 4]);
        assert_eq!(3 * ribbons.triangle_vertices, tubes.triangle_vertices);
        assert_eq!(ribbons.line_vertices, 0);
        let v = &c.geometry[&id];
        assert_eq!(v.normals.len(), ribbons.triangle_vertices as usize);
        assert_eq!(facing(v, front), 1.0, "ribbons facing the eye in front");

        // The eye goes round behind the curtain: same patches, and every
        // ribbon turns to the new eye.
        let (back, camera) = camera_at(1.0);
        let ack = c.ok(camera).await?;
        geometry_after(&mut c, id, ack.tick).await?;
        let v = &c.geometry[&id];
        assert_eq!(v.normals.len(), ribbons.triangle_vertices as usize);
        assert_eq!(facing(v, back), 1.0, "ribbons facing the eye behind");
        assert_eq!(c.undecodable_frames, 0);
        server.shutdown().await
    })
    .await?
}
