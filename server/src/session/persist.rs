//! Saving and restoring a session: the snapshot, and the journal replayed on it.

use std::time::Instant;

use twill_proto::v1 as pb;

use crate::api::{self};
use crate::store::{FabricSnapshot, Record, SNAPSHOT_VERSION, SessionSnapshot};

use super::*;

/// Whether collider `c` is placed body `b`.
fn uses(c: &twill_sim::Collider, b: &std::sync::Arc<twill_sim::Body>) -> bool {
    matches!(&c.shape, twill_sim::Shape::Mesh { body, .. } if std::sync::Arc::ptr_eq(body, b))
}

impl Session {
    /// The whole session as a snapshot.
    pub(super) fn snapshot(&self) -> SessionSnapshot {
        SessionSnapshot {
            version: SNAPSHOT_VERSION,
            name: self.name.clone(),
            viewer_token: self.tokens.0.clone(),
            editor_token: self.tokens.1.clone(),
            tick: self.tick,
            params: self.params,
            paused: self.paused,
            steps_pending: self.steps_pending,
            wind: self.scene.wind,
            colliders: self
                .collider_ids
                .iter()
                .copied()
                .zip(self.scene.colliders.iter().cloned())
                .collect(),
            next_collider: self.next_collider,
            fabrics: self
                .fabrics
                .values()
                .map(|f| FabricSnapshot {
                    id: f.id,
                    name: f.name.clone(),
                    preset: f.preset.clone(),
                    pin_edge: f.pin_edge,
                    state: f.solver.save(),
                })
                .collect(),
            next_fabric: self.next_fabric,
            moved_from: self.moved_from.clone().into_iter().collect(),
            // A collider's body is saved with the collider; only the others
            // here (each saved once, its grid rebuilt once on restore).
            bodies: self
                .bodies
                .values()
                .filter(|b| !self.scene.colliders.iter().any(|c| uses(c, b)))
                .cloned()
                .collect(),
            contact: (self.fabrics.values())
                .filter_map(|f| Some((f.id, f.solver.contact()?)))
                .collect(),
            poses: (self.poses.iter())
                .map(|(id, p)| (*id, p.to_vec()))
                .collect(),
            posed_from: (self.posed_from.iter())
                .map(|(id, p)| (*id, p.to_vec()))
                .collect(),
            skins: (self.skins.iter())
                .map(|(name, s)| (name.clone(), (**s).clone()))
                .collect(),
        }
    }

    /// Writes a snapshot (and empties the journal), if the session is saved.
    pub(super) fn save(&mut self) {
        if self.store.is_none() {
            return;
        }
        let snap = self.snapshot();
        let t0 = Instant::now();
        if let Some(store) = self.store.as_mut() {
            let saved = store.snapshot(&snap);
            match &saved {
                Ok(()) => {
                    tracing::debug!(session = %self.name, tick = self.tick, ms = t0.elapsed().as_secs_f64() * 1e3, "session saved")
                }
                Err(e) => {
                    tracing::error!(session = %self.name, error = %e, "saving the session failed")
                }
            }
            self.save_ok = saved.is_ok();
        }
        self.last_save = Instant::now();
    }

    /// Rebuilds a saved session: its snapshot, then every journaled edit
    /// replayed at its tick (the solver is deterministic).
    pub(super) fn restore(
        &mut self,
        snap: SessionSnapshot,
        records: Vec<Record>,
    ) -> Result<(), String> {
        self.tick = snap.tick;
        self.params = snap.params;
        self.paused = snap.paused;
        self.steps_pending = snap.steps_pending;
        self.scene.wind = snap.wind;
        self.collider_ids = snap.colliders.iter().map(|c| c.0).collect();
        self.scene.colliders = snap.colliders.iter().map(|c| c.1.clone()).collect();
        self.moved_from = snap.moved_from.into_iter().collect();
        self.poses = (snap.poses.into_iter())
            .map(|(id, p)| (id, p.into()))
            .collect();
        self.posed_from = (snap.posed_from.into_iter())
            .map(|(id, p)| (id, p.into()))
            .collect();
        self.publish_poses(None);
        self.skins = (snap.skins.into_iter())
            .map(|(name, s)| (name, Arc::new(s)))
            .collect();
        let placed = self.scene.colliders.iter().filter_map(|c| match &c.shape {
            twill_sim::Shape::Mesh { body, .. } => Some(body.clone()),
            _ => None,
        });
        self.bodies = snap
            .bodies
            .into_iter()
            .chain(placed)
            .map(|b| (b.name.clone(), b))
            .collect();
        self.publish_bodies();
        self.next_collider = snap.next_collider;
        self.next_fabric = snap.next_fabric;
        self.time_s = snap
            .fabrics
            .first()
            .map_or(snap.tick as f64 * snap.params.tick_s() as f64, |f| {
                f.state.time_s
            });
        let with_bodies = self.places_bodies();
        let contact: BTreeMap<u32, twill_sim::Contact> = snap.contact.into_iter().collect();
        for f in snap.fabrics {
            let touches = contact.get(&f.id).copied();
            let mut solver = self
                .ctx
                .backend
                .solver(
                    f.state.spec.clone(),
                    f.state.model,
                    f.state.params,
                    with_bodies || touches.is_some(),
                )
                .map_err(|e| format!("fabric {}: {e}", f.id))?;
            solver
                .load(&f.state)
                .map_err(|e| format!("fabric {}: {e}", f.id))?;
            solver
                .set_contact(touches)
                .map_err(|e| format!("fabric {}: {e}", f.id))?;
            let budget =
                ParticleBudget::restored(&self.ctx, particle_count(solver.spec(), solver.model()));
            self.fabrics.insert(
                f.id,
                SessionFabric {
                    id: f.id,
                    name: f.name,
                    preset: f.preset,
                    solver,
                    pin_edge: f.pin_edge,
                    budget,
                    keyframe: None,
                    next_keyframe: 1,
                    stats: pb::TickStats::default(),
                    topology: 0,
                },
            );
        }
        for r in records {
            while self.tick < r.tick {
                if self.paused {
                    self.steps_pending = self.steps_pending.saturating_sub(1);
                }
                self.step();
            }
            match api::validate(&r.msg) {
                Ok(cmd) => {
                    if let Err(e) = self.apply(r.client, cmd) {
                        tracing::warn!(session = %self.name, error = %e, "a journaled edit no longer applies");
                    }
                }
                Err(e) => {
                    tracing::warn!(session = %self.name, error = %e, "a journaled edit no longer validates")
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::sync::mpsc::channel;

    use twill_proto::v1 as pb;

    use super::*;
    use crate::backend::Backend;
    use crate::config::Config;

    fn session(dir: &std::path::Path) -> Session {
        session_with(Config {
            state_dir: Some(dir.to_owned()),
            ..Config::default()
        })
    }

    fn session_with(config: Config) -> Session {
        let ctx = ServerCtx::with_backend(config, Backend::cpu()).unwrap();
        // The inbox's sender is dropped: these sessions are driven by hand.
        let (_, rx) = channel();
        Session::new("replay", rx, ctx)
    }

    fn command(s: &mut Session, command: pb::client_message::Command) {
        let msg = pb::ClientMessage {
            seq: 1,
            command: Some(command),
        };
        let cmd = crate::api::validate(&msg).unwrap();
        s.handle(Inbound::Command {
            bytes: 0,
            client: SERVER_CLIENT,
            msg: Box::new(msg),
            cmd,
            reply: None,
        });
    }

    fn bits(s: &Session) -> Vec<Vec<u32>> {
        s.fabrics
            .values()
            .map(|f| {
                let p = f.solver.particles();
                p.weft
                    .iter()
                    .chain(&p.warp)
                    .flat_map(|v| v.to_array())
                    .map(f32::to_bits)
                    .collect()
            })
            .collect()
    }

    /// A saved session in a fresh directory (named `name`) holding the
    /// 24² demo, stepped `ticks` times.
    fn saved_demo(name: &str, ticks: usize) -> (std::path::PathBuf, Session) {
        let dir = std::env::temp_dir().join(format!("twill-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut ran = session(&dir);
        ran.store = Some(Store::open(&dir, "replay", "test").unwrap());
        ran.save();
        for c in crate::demo::demo_commands(24) {
            command(&mut ran, c.command.unwrap());
        }
        for _ in 0..ticks {
            ran.step();
        }
        (dir, ran)
    }

    /// A session restored from its snapshot and journal is, bit for bit,
    /// the one that ran on: not only the same edits, the same positions.
    #[test]
    fn a_restored_session_has_the_positions_of_the_one_that_ran_on() {
        let (dir, mut ran) = saved_demo("replay", 0);
        use pb::client_message::Command as C;
        for _ in 0..20 {
            ran.step();
        }
        command(&mut ran, twill_client_pin(1, 3, 12));
        for _ in 0..7 {
            ran.step();
        }
        command(
            &mut ran,
            C::Tear(pb::Tear {
                fabric_id: 1,
                how: Some(pb::tear::How::Links(pb::Links {
                    weft: vec![5, 6, 7],
                    warp: vec![],
                    seam: vec![],
                })),
            }),
        );
        for _ in 0..30 {
            ran.step();
        }
        let mut restored = session(&dir);
        ran.store = None; // lets go of the session's directory
        let mut store = Store::open(&dir, "replay", "test").unwrap();
        let (snap, records) = store.load().unwrap().saved.unwrap();
        assert_eq!(records.len(), 5, "three setup commands, a pin, a tear");
        restored.restore(snap, records).unwrap();
        while restored.tick < ran.tick {
            restored.step();
        }
        assert_eq!(restored.tick, ran.tick);
        assert_eq!(bits(&restored), bits(&ran));
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A collider moved just before a snapshot moves during the tick after
    /// it in the restored session too: its tick-start shape is saved. (A
    /// running session snapshots after its tick, when nothing is in motion;
    /// this is the case it saves all the same. The sweep pushes the curtain
    /// the breeze billows.)
    #[test]
    fn a_collider_in_motion_at_the_snapshot_moves_alike_after_restore() {
        let (dir, mut ran) = saved_demo("motion", 10);
        use pb::client_message::Command as C;
        let sphere = |z: f32| pb::Collider {
            shape: Some(pb::collider::Shape::Sphere(pb::Sphere {
                center: Some(pb::Vec3 { x: 0.0, y: 1.44, z }),
                radius: 0.04,
            })),
            thickness_m: 1e-3,
            friction: 0.8,
        };
        command(
            &mut ran,
            C::AddCollider(pb::AddCollider {
                collider: Some(sphere(0.1)),
            }),
        );
        let id = *ran.collider_ids.last().unwrap();
        // Swept through the curtain, 1 cm a tick; saved once mid-sweep,
        // between a move and its tick.
        let mut closest = f32::INFINITY;
        for k in 1..=15 {
            command(
                &mut ran,
                C::MoveCollider(pb::MoveCollider {
                    collider_id: id,
                    collider: Some(sphere(0.1 - 0.01 * k as f32)),
                }),
            );
            if k == 9 {
                ran.save();
                assert!(!ran.moved_from.is_empty());
            }
            ran.step();
            // How close the curtain came to the sphere's surface.
            let centre = glam::Vec3::new(0.0, 1.44, 0.1 - 0.01 * k as f32);
            let p = ran.fabrics.values().next().unwrap().solver.particles();
            let gap = p
                .weft
                .iter()
                .map(|q| q.distance(centre) - 0.04)
                .fold(f32::INFINITY, f32::min);
            closest = closest.min(gap);
        }
        for _ in 0..10 {
            ran.step();
        }
        // It pushed the billowing curtain (in contact, not passing by).
        assert!(
            closest < 3e-3,
            "the sphere never touched the curtain: {closest} m"
        );
        let mut restored = session(&dir);
        ran.store = None;
        let mut store = Store::open(&dir, "replay", "test").unwrap();
        let (snap, records) = store.load().unwrap().saved.unwrap();
        assert_eq!(snap.moved_from.len(), 1, "the sphere's tick-start shape");
        restored.restore(snap, records).unwrap();
        while restored.tick < ran.tick {
            restored.step();
        }
        assert_eq!(bits(&restored), bits(&ran));
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A body is placed by name, an unknown name refused with the ones the
    /// session has; the body and its collider survive a save and restore.
    #[test]
    fn bodies_are_placed_by_name_and_saved_with_the_session() {
        let (dir, mut ran) = saved_demo("bodies", 0);
        let place = |name: &str| {
            let msg = pb::ClientMessage {
                seq: 1,
                command: Some(pb::client_message::Command::AddCollider(pb::AddCollider {
                    collider: Some(pb::Collider {
                        shape: Some(pb::collider::Shape::Mesh(pb::BodyPlacement {
                            body: name.into(),
                            translation: Some(pb::Vec3 {
                                x: 0.0,
                                y: 0.0,
                                z: -1.0,
                            }),
                            rotation: None,
                        })),
                        thickness_m: 1e-3,
                        friction: 0.5,
                    }),
                })),
            };
            crate::api::validate(&msg).unwrap()
        };
        let err = ran.apply(SERVER_CLIENT, place("mannequin")).unwrap_err();
        assert_eq!(err.field, "add_collider.collider.mesh.body");
        assert!(
            err.message.contains("no body \"mannequin\""),
            "{}",
            err.message
        );
        let mesh = twill_sim::body::mannequin::mesh(20e-3).unwrap();
        ran.add_body(Arc::new(
            twill_sim::Body::new("mannequin", mesh, 10e-3).unwrap(),
        ))
        .unwrap();
        ran.apply(SERVER_CLIENT, place("mannequin")).unwrap();
        // In use: not replaced under its collider.
        let again = twill_sim::Body::new(
            "mannequin",
            twill_sim::body::mannequin::mesh(12e-3).unwrap(),
            10e-3,
        )
        .unwrap();
        assert!(ran.add_body(Arc::new(again)).is_err());
        ran.save();
        for _ in 0..5 {
            ran.step();
        }
        let mut restored = session(&dir);
        ran.store = None;
        let mut store = Store::open(&dir, "replay", "test").unwrap();
        let (snap, records) = store.load().unwrap().saved.unwrap();
        restored.restore(snap, records).unwrap();
        assert_eq!(restored.bodies.keys().collect::<Vec<_>>(), ["mannequin"]);
        assert_eq!(restored.scene.colliders, ran.scene.colliders);
        while restored.tick < ran.tick {
            restored.step();
        }
        assert_eq!(bits(&restored), bits(&ran));
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Two fabrics with contact, one dropped on the other on the demo's
    /// floor: it rests on top, and a restore from a save mid-fall (contact
    /// in the snapshot, the rest replayed) gives the same bits.
    #[test]
    fn fabrics_in_contact_stack_and_restore_to_the_bit() {
        use pb::client_message::Command as C;
        let dir = std::env::temp_dir().join(format!("twill-contact-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut ran = session(&dir);
        ran.store = Some(Store::open(&dir, "replay", "test").unwrap());
        ran.save();
        command(
            &mut ran,
            C::AddCollider(pb::AddCollider {
                collider: Some(crate::demo::floor()),
            }),
        );
        let contact = pb::ContactSettings {
            enabled: true,
            self_contact: true,
            ..Default::default()
        };
        for (y, n) in [(0.01, 20), (0.03, 14)] {
            command(
                &mut ran,
                C::CreateFabric(pb::CreateFabric {
                    warp_count: n,
                    weft_count: n,
                    spacing_m: 8e-3,
                    placement: Some(pb::Placement {
                        kind: pb::PlacementKind::Flat as i32,
                        origin: Some(crate::api::vec3_to_proto(glam::Vec3::new(-0.07, y, 0.07))),
                        rotation: None,
                    }),
                    contact: Some(contact),
                    ..Default::default()
                }),
            );
        }
        assert_eq!(ran.fabrics.len(), 2);
        let mut at_save = Vec::new();
        let mut after_save = Vec::new();
        for tick in 0..90 {
            if tick == 30 {
                ran.save();
                at_save = bits(&ran);
            }
            ran.step();
            if tick == 30 {
                after_save = bits(&ran);
            }
        }
        let lowest = |s: &Session, id: u32| {
            let p = s.fabrics[&id].solver.particles();
            (0..p.m * p.n)
                .map(|i| p.point(i % p.m, i / p.m).y)
                .fold(f32::INFINITY, f32::min)
        };
        let highest = |s: &Session, id: u32| {
            let p = s.fabrics[&id].solver.particles();
            (0..p.m * p.n)
                .map(|i| p.point(i % p.m, i / p.m).y)
                .fold(f32::NEG_INFINITY, f32::max)
        };
        let ids: Vec<u32> = ran.fabrics.keys().copied().collect();
        let thickness = ran.fabrics[&ids[1]].solver.contact().unwrap().thickness_m;
        assert!(
            lowest(&ran, ids[1]) > highest(&ran, ids[0]) + 0.5 * thickness,
            "the upper one rests on the lower: {} over {}",
            lowest(&ran, ids[1]),
            highest(&ran, ids[0])
        );
        let mut restored = session(&dir);
        ran.store = None;
        let mut store = Store::open(&dir, "replay", "test").unwrap();
        let (snap, records) = store.load().unwrap().saved.unwrap();
        assert_eq!(snap.contact.len(), 2);
        restored.restore(snap, records).unwrap();
        assert!(bits(&restored) == at_save, "restored as saved");

        restored.step();
        assert!(bits(&restored) == after_save, "the tick after the save");
        while restored.tick < ran.tick {
            restored.step();
        }
        assert!(
            bits(&restored) == bits(&ran),
            "restored and ran agree to the bit"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    fn twill_client_pin(fabric: u32, s: u32, t: u32) -> pb::client_message::Command {
        pb::client_message::Command::Pin(pb::Pin {
            fabric_id: fabric,
            s,
            t,
            ..Default::default()
        })
    }

    /// A body posed by streamed vertices (deltas from its rest) sweeps a
    /// cube into the demo curtain and pushes it, no weave point entering
    /// it; a save mid-sweep (the tick-start pose in the snapshot, the poses
    /// after it journaled) restores to the same bits. Poses that cannot
    /// apply are refused, naming the field.
    #[test]
    fn a_posed_body_pushes_the_curtain_and_restores_to_the_bit() {
        use pb::client_message::Command as C;
        let (dir, mut ran) = saved_demo("pose", 10);
        let (h, start) = (0.04, glam::Vec3::new(0.0, 1.44, -0.1));
        let reach = glam::Vec3::splat(h);
        let mesh = twill_sim::body::BodyMesh::cuboid(start - reach, start + reach).unwrap();
        let rest: Vec<[f32; 3]> = mesh.positions.iter().map(|p| p.to_array()).collect();
        ran.add_body(Arc::new(twill_sim::Body::new("cube", mesh, 10e-3).unwrap()))
            .unwrap();
        command(
            &mut ran,
            C::AddCollider(pb::AddCollider {
                collider: Some(pb::Collider {
                    shape: Some(pb::collider::Shape::Mesh(pb::BodyPlacement {
                        body: "cube".into(),
                        translation: None,
                        rotation: None,
                    })),
                    thickness_m: 1e-3,
                    friction: 0.8,
                }),
            }),
        );
        let id = *ran.collider_ids.last().unwrap();
        ran.save();
        let grid = twill_proto::codec::Grid {
            min: [-0.5, 1.0, -0.5],
            max: [0.5, 2.0, 0.5],
        };
        let pose = |dz: f32| {
            let moved: Vec<[f32; 3]> = rest.iter().map(|p| [p[0], p[1], p[2] + dz]).collect();
            let v = crate::api::encode_vertices(&moved, grid, Some(&rest)).unwrap();
            pb::PoseBody {
                collider_id: id,
                pose: Some(pb::pose_body::Pose::Vertices(v)),
            }
        };
        // Swept 1 cm a tick along +z, through where the curtain hangs.
        let (mut closest, mut deepest) = (f32::INFINITY, 0.0f32);
        for k in 1..=15 {
            let dz = 0.01 * k as f32;
            command(&mut ran, C::PoseBody(pose(dz)));
            if k == 9 {
                ran.save();
                assert!(!ran.posed_from.is_empty());
            }
            ran.step();
            // Each weave point's (pair midpoint's) signed distance to the
            // cube where it now is.
            let centre = start + glam::Vec3::Z * dz;
            let p = ran.fabrics.values().next().unwrap().solver.particles();
            let points = (0..p.n).flat_map(|t| (0..p.m).map(move |s| (s, t)));
            for q in points.map(|(s, t)| p.point(s, t)) {
                let e = (q - centre).abs() - glam::Vec3::splat(h);
                let d = e.max(glam::Vec3::ZERO).length() + e.max_element().min(0.0);
                closest = closest.min(d);
                deepest = deepest.max(-d);
            }
        }
        // It touched the curtain and no weave point went into it.
        let (near, depth) = (closest < 3e-3, deepest < 1e-3);
        assert!(near && depth, "closest {closest} m, deepest {deepest} m in");
        // Refusals: a collider that places no body, a pose of the wrong
        // size, joints for a body without a skin.
        let refused = |s: &mut Session, c: pb::PoseBody| {
            let msg = pb::ClientMessage {
                seq: 1,
                command: Some(C::PoseBody(c)),
            };
            s.apply(SERVER_CLIENT, crate::api::validate(&msg).unwrap())
                .unwrap_err()
        };
        let floor = ran.collider_ids[0];
        let e = refused(
            &mut ran,
            pb::PoseBody {
                collider_id: floor,
                ..pose(0.0)
            },
        );
        assert!(e.message.contains("places no body"), "{}", e.message);
        let mut short = pose(0.0);
        if let Some(pb::pose_body::Pose::Vertices(v)) = &mut short.pose {
            *v = crate::api::encode_vertices(&rest[..7], grid, None).unwrap();
        }
        let e = refused(&mut ran, short);
        assert_eq!(e.field, "pose_body.vertices.vertex_count", "{}", e.message);
        let joints = pb::PoseBody {
            collider_id: id,
            pose: Some(pb::pose_body::Pose::Joints(pb::JointPose {
                joints: vec![pb::JointRotation {
                    joint: "elbow".into(),
                    rotation: None,
                }],
            })),
        };
        let e = refused(&mut ran, joints);
        assert!(e.message.contains("no skin"), "{}", e.message);
        for _ in 0..5 {
            ran.step();
        }
        let mut restored = session(&dir);
        ran.store = None;
        let mut store = Store::open(&dir, "replay", "test").unwrap();
        let (snap, records) = store.load().unwrap().saved.unwrap();
        assert_eq!(snap.posed_from.len(), 1, "the cube's tick-start pose");
        assert_eq!(snap.poses.len(), 1);
        restored.restore(snap, records).unwrap();
        while restored.tick < ran.tick {
            restored.step();
        }
        assert_eq!(restored.poses, ran.poses);
        // The frames' pose tags too, so a viewer's cached pose still holds.
        assert_eq!(restored.collider_states(), ran.collider_states());
        assert!(ran.collider_states().iter().any(|c| c.pose != 0));
        assert_eq!(bits(&restored), bits(&ran));
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A client streaming whole-body poses (every vertex moved, 200 a
    /// second allowed) cannot grow the journal without bound: past
    /// `journal_snapshot_bytes` the session snapshots at the tick's end,
    /// and what it acknowledged restores to the same poses and bits.
    #[test]
    fn a_journal_past_its_size_snapshots_early() {
        use pb::client_message::Command as C;
        let dir = std::env::temp_dir().join(format!("twill-journal-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let cap = 1 << 16;
        let config = Config {
            state_dir: Some(dir.clone()),
            journal_snapshot_bytes: cap,
            ..Config::default()
        };
        let mut ran = session_with(config.clone());
        ran.store = Some(Store::open(&dir, "replay", "test").unwrap());
        for c in crate::demo::demo_commands(16) {
            command(&mut ran, c.command.unwrap());
        }
        let mesh = twill_sim::body::mannequin::mesh(0.04).unwrap();
        let rest: Vec<[f32; 3]> = mesh.positions.iter().map(|p| p.to_array()).collect();
        ran.add_body(Arc::new(twill_sim::Body::new("m", mesh, 0.04).unwrap()))
            .unwrap();
        command(
            &mut ran,
            C::AddCollider(pb::AddCollider {
                collider: Some(pb::Collider {
                    shape: Some(pb::collider::Shape::Mesh(pb::BodyPlacement {
                        body: "m".into(),
                        translation: Some(pb::Vec3 {
                            x: 0.0,
                            y: 0.0,
                            z: -1.0,
                        }),
                        rotation: None,
                    })),
                    thickness_m: 1e-3,
                    friction: 0.5,
                }),
            }),
        );
        let id = *ran.collider_ids.last().unwrap();
        ran.save();
        let grid = twill_proto::codec::Grid {
            min: [-1.0, -0.5, -1.0],
            max: [1.0, 2.5, 1.0],
        };
        // Every vertex jittered by up to 5 mm: a key pose that barely codes.
        let mut seed = 1u32;
        let (mut largest, mut early) = (0u64, 0);
        for k in 0..40 {
            let jittered: Vec<[f32; 3]> = (rest.iter())
                .map(|p| {
                    p.map(|c| {
                        seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                        c + 5e-3 * ((seed >> 8) as f32 / (1 << 24) as f32 - 0.5)
                    })
                })
                .collect();
            let v = crate::api::encode_vertices(&jittered, grid, None).unwrap();
            command(
                &mut ran,
                C::PoseBody(pb::PoseBody {
                    collider_id: id,
                    pose: Some(pb::pose_body::Pose::Vertices(v)),
                }),
            );
            let before = ran.store.as_ref().unwrap().journal_bytes();
            largest = largest.max(before);
            ran.tick_once(&mut Vec::new());
            let after = ran.store.as_ref().unwrap().journal_bytes();
            if before >= cap {
                assert_eq!(
                    after, 0,
                    "pose {k}: a {before}-byte journal was not snapshotted"
                );
                early += 1;
            }
        }
        assert!(
            early >= 3,
            "{early} early snapshots (largest journal {largest} bytes)"
        );
        assert!(largest < 2 * cap, "the journal reached {largest} bytes");
        let mut restored = session_with(config);
        ran.store = None;
        let mut store = Store::open(&dir, "replay", "test").unwrap();
        let (snap, records) = store.load().unwrap().saved.unwrap();
        restored.restore(snap, records).unwrap();
        assert_eq!(restored.tick, ran.tick);
        assert_eq!(restored.poses, ran.poses);
        assert_eq!(bits(&restored), bits(&ran));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
