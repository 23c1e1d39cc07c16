//! Bodies uploaded by clients, through the real binary: `PUT
//! /v1/sessions/{s}/bodies/{name}` with the editor token, placed by a
//! collider, served back as GLB, and still there after `kill -9`; bad
//! bodies refused with an error naming the problem while the session goes
//! on; small bodies by `AddBody` over the WebSocket.

mod support;

use support::*;

use anyhow::{Context, Result};
use twill_client::{Body, Client, Command as Cmd, cmd, session_url};
use twill_proto::v1 as pb;
use twill_sim::body::mannequin;

fn put(addr: &str, token: &str, name: &str, bytes: usize) -> String {
    format!(
        "PUT /v1/sessions/demo/bodies/{name} HTTP/1.0\r\nHost: {addr}\r\nAuthorization: Bearer {token}\r\nContent-Length: {bytes}"
    )
}

fn json(body: &[u8]) -> Result<serde_json::Value> {
    serde_json::from_slice(body)
        .with_context(|| format!("not JSON: {}", String::from_utf8_lossy(body)))
}

fn place(body: &str) -> Cmd {
    Cmd::AddCollider(pb::AddCollider {
        collider: Some(pb::Collider {
            shape: Some(pb::collider::Shape::Mesh(pb::BodyPlacement {
                body: body.into(),
                translation: cmd::v3(0.0, 0.0, -1.0),
                rotation: None,
            })),
            thickness_m: 1e-3,
            friction: 0.5,
        }),
    })
}

/// The GLB the server answers for `name`, read back as a body.
fn fetched(addr: &str, name: &str, token: &str) -> Result<twill_sim::body::BodyMesh> {
    let (code, glb) = request(
        addr,
        &format!("GET /v1/sessions/demo/bodies/{name}?token={token} HTTP/1.0\r\nHost: {addr}"),
        &[],
    )?;
    assert_eq!(code, 200, "{}", String::from_utf8_lossy(&glb));
    let (mesh, _, _) = twill_server::body::read_body(&glb)?;
    Ok(mesh)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_uploaded_body_is_placed_served_and_survives_kill_9() -> Result<()> {
    let dir = state_dir("body-kill");
    let s = serve(&dir)?;
    let mesh = mannequin::mesh(mannequin::CELL_M)?;
    let glb = twill_server::gltf_out::body_glb(&mesh)?;
    // Past a WebSocket message: what the upload route is for.
    assert!(glb.len() > 1 << 20, "{} bytes", glb.len());
    let mut watcher = Client::connect(&session_url(&s.addr, "demo", "vi", "watcher")).await?;

    let (code, body) = request(&s.addr, &put(&s.addr, "vi", "mannequin", glb.len()), &glb)?;
    assert_eq!(code, 403);
    assert_eq!(json(&body)?["code"], "PERMISSION_DENIED");
    let (code, body) = request(&s.addr, &put(&s.addr, "ed", "mannequin", glb.len()), &glb)?;
    assert_eq!(code, 201, "{}", String::from_utf8_lossy(&body));
    let info = json(&body)?;
    assert_eq!(info["name"], "mannequin");
    assert_eq!(info["triangles"], mesh.triangles.len());
    assert!(info["grid_bytes"].as_u64().unwrap() > 1 << 20, "{info}");

    // Others hear of it, without the file.
    let heard = loop {
        if let Some(Body::Event(e)) = watcher.next().await?.body
            && let Some(pb::event::What::Command(m)) = e.what
            && let Some(Cmd::AddBody(b)) = m.command
        {
            break b;
        }
    };
    assert_eq!(heard.name, "mannequin");
    assert!(heard.data.is_empty(), "{} bytes echoed", heard.data.len());

    let mut c = Client::connect(&session_url(&s.addr, "demo", "ed", "placer")).await?;
    assert_eq!(c.welcome.bodies.len(), 1);
    let placed = c.ok(place("mannequin")).await?;
    let served = fetched(&s.addr, "mannequin", "vi")?;
    assert_eq!(served.triangles, mesh.triangles);
    assert_eq!(served.positions, mesh.positions);
    kill(s)?;

    let s2 = serve(&dir)?;
    let c2 = Client::connect(&session_url(&s2.addr, "demo", "ed", "after")).await?;
    let w = &c2.welcome;
    assert_eq!(w.bodies.len(), 1, "{:?}", w.bodies);
    assert_eq!(w.bodies[0].triangles as usize, mesh.triangles.len());
    let id = placed.outcome.context("collider id")?.collider_id;
    let collider = w
        .colliders
        .iter()
        .find(|c| c.collider_id == id)
        .context("the placed collider after the restart")?;
    assert!(
        matches!(&collider.collider.as_ref().unwrap().shape, Some(pb::collider::Shape::Mesh(m)) if m.body == "mannequin")
    );
    assert_eq!(
        fetched(&s2.addr, "mannequin", "ed")?.triangles,
        mesh.triangles
    );
    kill(s2)?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// A unit cube as OBJ, with `faces` of its 12 triangles and vertex 1 as
/// given.
fn cube(first: &str, faces: usize, extra: &str) -> Vec<u8> {
    let v = [
        first, "1 0 0", "1 1 0", "0 1 0", "0 0 1", "1 0 1", "1 1 1", "0 1 1",
    ];
    let f = [
        "1 3 2", "1 4 3", "5 6 7", "5 7 8", "1 2 6", "1 6 5", "2 3 7", "2 7 6", "3 4 8", "3 8 7",
        "4 1 5", "4 5 8",
    ];
    let mut out = String::new();
    for p in v {
        out += &format!("v {p}\n");
    }
    for t in &f[..faces] {
        out += &format!("f {t}\n");
    }
    out += extra;
    out.into_bytes()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_bodies_are_refused_by_name_and_the_session_goes_on() -> Result<()> {
    let dir = state_dir("body-bad");
    std::fs::create_dir_all(&dir)?;
    let config = dir.join("twill.toml");
    std::fs::write(&config, "[limits]\nmax_body_bytes = 100000\n")?;
    let config = config.to_str().unwrap().to_owned();
    let s = serve_with(&dir, &[&DEMO_ARGS[..], &["--config", &config]].concat())?;
    let mut c = Client::connect(&session_url(&s.addr, "demo", "ed", "editor")).await?;
    let demo = c.welcome.fabrics[0].fabric_id;
    let refused = |file: &[u8], name: &str| -> Result<(u16, serde_json::Value)> {
        let (code, body) = request(&s.addr, &put(&s.addr, "ed", name, file.len()), file)?;
        Ok((code, json(&body)?))
    };
    let cases: [(&str, Vec<u8>, &str); 5] = [
        ("glTF", b"glTF\x02\0\0\0garbage".to_vec(), "glTF"),
        ("NaN", cube("nan 0 0", 12, ""), "not finite"),
        ("index", cube("0 0 0", 12, "f 1 2 99\n"), "vertex"),
        ("open", cube("0 0 0", 10, ""), "not closed"),
        ("empty OBJ", b"# nothing\n".to_vec(), "no faces"),
    ];
    for (what, file, says) in cases {
        let (code, e) = refused(&file, "bad")?;
        assert_eq!(code, 400, "{what}: {e}");
        assert_eq!(e["field"], "add_body.data", "{what}: {e}");
        let message = e["message"].as_str().unwrap();
        assert!(message.contains(says), "{what}: {message}");
    }
    // Over the limit, told by its length before anything is read.
    let (code, e) = refused(&vec![b' '; 100_001], "big")?;
    assert_eq!((code, e["code"].as_str()), (413, Some("TOO_LARGE")), "{e}");
    assert!(
        e["message"]
            .as_str()
            .unwrap()
            .contains("limits.max_body_bytes = 100000")
    );
    let (code, e) = refused(&cube("0 0 0", 12, ""), ".hidden")?;
    assert_eq!(code, 400, "{e}");
    let (code, _) = request(
        &s.addr,
        &format!(
            "PUT /v1/sessions/nosuch/bodies/x HTTP/1.0\r\nHost: {}\r\nAuthorization: Bearer ed\r\nContent-Length: 1",
            s.addr
        ),
        b" ",
    )?;
    assert_eq!(code, 404);

    // A small body by AddBody on the WebSocket: repaired and acked.
    let mut split = cube("0 0 0", 12, "");
    split.extend_from_slice(b"v 1 1 1\n");
    let ack = c
        .ok(Cmd::AddBody(pb::AddBody {
            name: "cube".into(),
            data: split,
            cell_m: 0.02,
        }))
        .await?;
    let info = ack.outcome.context("outcome")?.body.context("body info")?;
    assert_eq!((info.name.as_str(), info.triangles), ("cube", 12));
    let placed = c.ok(place("cube")).await?.outcome.unwrap().collider_id;
    let in_use = c
        .request(Cmd::RemoveBody(pb::RemoveBody {
            name: "cube".into(),
        }))
        .await?
        .unwrap_err();
    assert_eq!(in_use.code, pb::ErrorCode::FailedPrecondition as i32);
    assert!(
        in_use.message.contains("remove it first"),
        "{}",
        in_use.message
    );
    let missing = c
        .request(Cmd::RemoveBody(pb::RemoveBody {
            name: "nope".into(),
        }))
        .await?
        .unwrap_err();
    assert_eq!(missing.code, pb::ErrorCode::NotFound as i32);
    assert!(missing.message.contains("\"cube\""), "{}", missing.message);
    c.ok(Cmd::RemoveCollider(pb::RemoveCollider {
        collider_id: placed,
    }))
    .await?;
    c.ok(Cmd::RemoveBody(pb::RemoveBody {
        name: "cube".into(),
    }))
    .await?;

    // The session went on through all of it.
    c.ok(cmd::subscribe_all(60.0)).await?;
    let first = c.next_frame(demo).await?;
    assert!(c.frame_at(demo, first + 10).await? >= first + 10);
    kill(s)?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// `--demo-scenario`: the demo session runs the try-on scenario (the
/// mannequin dressed in a skirt and a T-shirt), its body added and placed
/// and its garments created before the first tick (its solver is taken from it:
/// `config.rs`'s tests).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_demo_session_runs_a_try_on_scenario() -> Result<()> {
    let dir = state_dir("body-demo");
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/tryon.toml");
    let s = serve_with(&dir, &["--editor-token", "ed", "--demo-scenario", scenario])?;
    let c = Client::connect(&session_url(&s.addr, "demo", "ed", "fitter")).await?;
    let w = &c.welcome;
    assert_eq!(w.bodies.len(), 1, "{:?}", w.bodies);
    assert_eq!(w.bodies[0].name, "mannequin");
    // The skirt and the T-shirt, each one fabric with its panels.
    let panels: Vec<Vec<&str>> = (w.fabrics.iter())
        .map(|f| {
            let g = f.garment.as_ref().expect("a garment");
            g.panels.iter().map(|p| p.name.as_str()).collect()
        })
        .collect();
    assert_eq!(
        panels,
        [
            vec!["front", "back"],
            vec![
                "front",
                "back",
                "sleeve_front_left",
                "sleeve_back_left",
                "sleeve_front_right",
                "sleeve_back_right"
            ]
        ]
    );
    assert!(
        w.colliders.iter().any(|c| matches!(
            &c.collider.as_ref().unwrap().shape,
            Some(pb::collider::Shape::Mesh(m)) if m.body == "mannequin"
        )),
        "{:?}",
        w.colliders
    );
    kill(s)?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// A skinned body (the mannequin's GLB with its skin, as `twill body
/// --mannequin --out` writes it) uploaded, placed and posed over a real
/// WebSocket: its joints in the Welcome, a raised arm by joint rotation,
/// a pose by streamed vertices; bad poses refused naming the field while
/// the session goes on.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_skinned_body_is_posed_by_joints_and_by_vertices() -> Result<()> {
    let dir = state_dir("body-pose");
    let s = serve(&dir)?;
    let mesh = mannequin::mesh(12e-3)?;
    let skin = mannequin::skin(&mesh)?;
    let glb = twill_server::gltf_out::skinned_body_glb(&mesh, &skin)?;
    let (code, body) = request(&s.addr, &put(&s.addr, "ed", "mannequin", glb.len()), &glb)?;
    assert_eq!(code, 201, "{}", String::from_utf8_lossy(&body));
    assert_eq!(json(&body)?["joints"].as_array().map(Vec::len), Some(17));
    let mut c = Client::connect(&session_url(&s.addr, "demo", "ed", "poser")).await?;
    let info = &c.welcome.bodies[0];
    assert!(info.joints.iter().any(|j| j == "upper_arm.L"), "{info:?}");
    let id = c
        .ok(place("mannequin"))
        .await?
        .outcome
        .context("id")?
        .collider_id;
    let joints = |name: &str, q: glam::Quat| {
        Cmd::PoseBody(pb::PoseBody {
            collider_id: id,
            pose: Some(pb::pose_body::Pose::Joints(pb::JointPose {
                joints: vec![pb::JointRotation {
                    joint: name.into(),
                    rotation: Some(pb::Quat {
                        x: q.x,
                        y: q.y,
                        z: q.z,
                        w: q.w,
                    }),
                }],
            })),
        })
    };
    for k in 1..=10 {
        let q = glam::Quat::from_rotation_z(0.157 * k as f32);
        c.ok(joints("upper_arm.L", q)).await?;
    }
    // Streamed: every vertex 1 cm up, as a delta from rest.
    let rest: Vec<[f32; 3]> = mesh.positions.iter().map(|p| p.to_array()).collect();
    let up: Vec<[f32; 3]> = rest.iter().map(|p| [p[0], p[1] + 0.01, p[2]]).collect();
    let grid = twill_proto::codec::Grid {
        min: [-0.5, -0.1, -0.5],
        max: [0.5, 1.9, 0.5],
    };
    let vertices = twill_server::api::encode_vertices(&up, grid, Some(&rest)).unwrap();
    let bytes = vertices.data.len();
    assert!(bytes < rest.len(), "a uniform lift coded in {bytes} bytes");
    let streamed = |v: pb::BodyVertices| {
        Cmd::PoseBody(pb::PoseBody {
            collider_id: id,
            pose: Some(pb::pose_body::Pose::Vertices(v)),
        })
    };
    c.ok(streamed(vertices.clone())).await?;
    // What a viewer fetches to draw the pose: the vertices as posed.
    let get_pose = format!(
        "GET /v1/sessions/demo/colliders/{id}/pose?token=vi HTTP/1.0\r\nHost: {}",
        s.addr
    );
    let (code, bytes) = request(&s.addr, &get_pose, &[])?;
    assert_eq!(code, 200, "{}", String::from_utf8_lossy(&bytes));
    let served: Vec<f32> = (bytes.chunks_exact(4))
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    assert_eq!(served.len(), 3 * up.len());
    let off = (served.iter().zip(up.iter().flatten()))
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    assert!(off < 1e-4, "served pose {off} m from the one sent");
    let back = Cmd::PoseBody(pb::PoseBody {
        collider_id: id,
        pose: Some(pb::pose_body::Pose::Rest(true)),
    });
    c.ok(back).await?;
    let (code, bytes) = request(&s.addr, &get_pose, &[])?;
    assert_eq!(code, 404, "at rest: {}", String::from_utf8_lossy(&bytes));
    assert_eq!(json(&bytes)?["field"], "id");
    // Refused, naming the field: an unknown joint, a pose of the wrong
    // size, a collider that is not there.
    let e = c
        .request(joints("tail", glam::Quat::IDENTITY))
        .await?
        .unwrap_err();
    assert_eq!(e.field, "pose_body.joints.joints[0].joint", "{e:?}");
    let short = twill_server::api::encode_vertices(&up[..10], grid, None).unwrap();
    let e = c.request(streamed(short)).await?.unwrap_err();
    assert_eq!(e.field, "pose_body.vertices.vertex_count", "{e:?}");
    let mut lost = vertices;
    lost.data.truncate(8);
    let e = c.request(streamed(lost)).await?.unwrap_err();
    assert_eq!(e.field, "pose_body.vertices.data", "{e:?}");
    // The session went on: the fabric still ticks and answers.
    let fabric = c.welcome.fabrics[0].fabric_id;
    c.ok(Cmd::Reset(pb::Reset { fabric_id: fabric })).await?;
    kill(s)?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
