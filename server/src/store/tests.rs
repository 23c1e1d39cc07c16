//! The store's file formats and rules, on real files in a temporary
//! directory (the crash tests through the real binary are in
//! `server/tests/persistence.rs`).

use super::*;

fn root(name: &str) -> PathBuf {
    let root = std::env::temp_dir().join(format!("twill-store-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    root
}

fn snapshot(tick: u64) -> SessionSnapshot {
    SessionSnapshot {
        moved_from: Vec::new(),
        contact: Vec::new(),
        poses: Vec::new(),
        posed_from: Vec::new(),
        skins: Vec::new(),
        bodies: Vec::new(),
        version: SNAPSHOT_VERSION,
        name: "s".into(),
        viewer_token: "v".into(),
        editor_token: "e".into(),
        tick,
        params: SimParams::default(),
        paused: false,
        steps_pending: 0,
        wind: Wind::default(),
        colliders: vec![],
        next_collider: 1,
        fabrics: vec![],
        next_fabric: 1,
    }
}

fn pause(seq: u32) -> pb::ClientMessage {
    pb::ClientMessage {
        seq,
        command: Some(pb::client_message::Command::Pause(pb::Pause {})),
    }
}

fn seqs(loaded: &Loaded) -> Vec<u32> {
    let (_, records) = loaded.saved.as_ref().expect("a saved session");
    records.iter().map(|r| r.msg.seq).collect()
}

fn journal_bytes(root: &Path) -> Vec<u8> {
    std::fs::read(root.join("s/journal.bin")).unwrap()
}

#[test]
fn records_round_trip_and_a_snapshot_empties_the_journal() {
    let root = root("round");
    let mut store = Store::open(&root, "s", "test").unwrap();
    store.snapshot(&snapshot(7)).unwrap();
    store.append(9, 2, &pause(3)).unwrap();
    store.append(11, 2, &pause(4)).unwrap();
    drop(store);
    let mut again = Store::open(&root, "s", "test").unwrap();
    let loaded = again.load().unwrap();
    let (snap, records) = loaded.saved.as_ref().unwrap();
    assert_eq!(snap.tick, 7);
    assert_eq!(
        records,
        &vec![
            Record {
                tick: 9,
                client: 2,
                msg: pause(3)
            },
            Record {
                tick: 11,
                client: 2,
                msg: pause(4)
            }
        ]
    );
    assert_eq!((loaded.cut_bytes, loaded.quarantined.len()), (0, 0));
    again.snapshot(&snapshot(12)).unwrap();
    drop(again);
    assert!(seqs(&Store::open(&root, "s", "test").unwrap().load().unwrap()).is_empty());
}

/// Regression: a torn last record was kept and the next records appended
/// behind it, where restore never read them (20 of 20 acked edits lost
/// after a second crash).
#[test]
fn a_torn_tail_is_cut_before_anything_is_appended() {
    let root = root("torn");
    let mut store = Store::open(&root, "s", "test").unwrap();
    store.snapshot(&snapshot(1)).unwrap();
    store.append(2, 1, &pause(1)).unwrap();
    let whole = journal_bytes(&root).len();
    // A record the crash cut short: its length says 40, 6 bytes follow.
    let mut f = OpenOptions::new()
        .append(true)
        .open(root.join("s/journal.bin"))
        .unwrap();
    f.write_all(&[40, 0, 0, 0, 1, 2, 3, 4, 5, 6]).unwrap();
    drop(f);
    drop(store);
    let mut restarted = Store::open(&root, "s", "test").unwrap();
    let loaded = restarted.load().unwrap();
    assert_eq!(seqs(&loaded), vec![1]);
    assert_eq!(loaded.cut_bytes, 10);
    assert!(
        loaded.quarantined.is_empty(),
        "a torn tail is no corruption"
    );
    assert_eq!(journal_bytes(&root).len(), whole);
    restarted.append(3, 1, &pause(2)).unwrap();
    drop(restarted);
    let loaded = Store::open(&root, "s", "test").unwrap().load().unwrap();
    assert_eq!(
        seqs(&loaded),
        vec![1, 2],
        "the edit after the restart reads"
    );
}

#[test]
fn a_record_that_fails_its_checksum_ends_the_journal_and_is_set_aside() {
    let root = root("crc");
    let mut store = Store::open(&root, "s", "test").unwrap();
    store.snapshot(&snapshot(1)).unwrap();
    store.append(2, 1, &pause(1)).unwrap();
    let first = journal_bytes(&root).len();
    store.append(3, 1, &pause(2)).unwrap();
    store.append(4, 1, &pause(3)).unwrap();
    let mut raw = journal_bytes(&root);
    raw[first + 12] ^= 0x40; // a bit of the second record's body
    std::fs::write(root.join("s/journal.bin"), &raw).unwrap();
    drop(store);
    let loaded = Store::open(&root, "s", "test").unwrap().load().unwrap();
    assert_eq!(seqs(&loaded), vec![1]);
    assert_eq!(loaded.quarantined.len(), 1, "{:?}", loaded.quarantined);
    let (aside, why) = &loaded.quarantined[0];
    assert!(why.contains("checksum"), "{why}");
    assert_eq!(
        std::fs::read(aside).unwrap(),
        raw,
        "the whole file is kept aside"
    );
    assert_eq!(journal_bytes(&root).len(), first);
}

/// Regression: a crash between the snapshot's rename and the journal's
/// truncation replayed the journal on a snapshot that already held it
/// (fabrics, colliders and pins doubled).
#[test]
fn records_of_an_older_generation_are_not_replayed() {
    let root = root("gen");
    let mut store = Store::open(&root, "s", "test").unwrap();
    store.snapshot(&snapshot(1)).unwrap();
    store.append(2, 1, &pause(1)).unwrap();
    let before = journal_bytes(&root);
    store.snapshot(&snapshot(3)).unwrap();
    // As if the process died after the rename, before the truncation.
    std::fs::write(root.join("s/journal.bin"), &before).unwrap();
    drop(store);
    let mut restarted = Store::open(&root, "s", "test").unwrap();
    let loaded = restarted.load().unwrap();
    assert_eq!(loaded.saved.as_ref().unwrap().0.tick, 3);
    assert!(seqs(&loaded).is_empty(), "the snapshot already holds them");
    restarted.append(4, 1, &pause(2)).unwrap();
    drop(restarted);
    assert_eq!(
        seqs(&Store::open(&root, "s", "test").unwrap().load().unwrap()),
        vec![2]
    );
}

#[test]
fn a_refused_edit_is_not_replayed() {
    let root = root("refused");
    let mut store = Store::open(&root, "s", "test").unwrap();
    store.snapshot(&snapshot(1)).unwrap();
    store.append(2, 1, &pause(1)).unwrap();
    store.append(2, 1, &pause(2)).unwrap();
    store.refused(2, 1).unwrap();
    store.append(3, 1, &pause(3)).unwrap();
    drop(store);
    assert_eq!(
        seqs(&Store::open(&root, "s", "test").unwrap().load().unwrap()),
        vec![1, 3]
    );
}

/// Regression: a corrupt snapshot of the demo session stopped the whole
/// server from starting.
#[test]
fn a_snapshot_that_does_not_read_is_set_aside_with_its_journal() {
    let root = root("badsnap");
    let mut store = Store::open(&root, "s", "test").unwrap();
    store.snapshot(&snapshot(1)).unwrap();
    store.append(2, 1, &pause(1)).unwrap();
    let path = root.join("s/snapshot.bin");
    let mut raw = std::fs::read(&path).unwrap();
    raw[3] ^= 0xff;
    std::fs::write(&path, &raw).unwrap();
    drop(store);
    let mut restarted = Store::open(&root, "s", "test").unwrap();
    let loaded = restarted.load().unwrap();
    assert!(loaded.saved.is_none());
    assert_eq!(loaded.quarantined.len(), 2);
    assert!(loaded.quarantined[0].1.contains("checksum"));
    assert_eq!(std::fs::read(&loaded.quarantined[0].0).unwrap(), raw);
    assert!(!path.exists(), "the session starts anew");
    assert!(journal_bytes(&root).is_empty());
}

#[test]
fn an_earlier_builds_files_still_read() {
    let root = root("legacy");
    std::fs::create_dir_all(root.join("s")).unwrap();
    std::fs::write(
        root.join("s/snapshot.bin"),
        postcard::to_allocvec(&snapshot(5)).unwrap(),
    )
    .unwrap();
    let body = pause(9).encode_to_vec();
    let mut rec = Vec::new();
    rec.extend_from_slice(&((12 + body.len()) as u32).to_le_bytes());
    rec.extend_from_slice(&6u64.to_le_bytes());
    rec.extend_from_slice(&1u32.to_le_bytes());
    rec.extend_from_slice(&body);
    std::fs::write(root.join("s/journal.bin"), &rec).unwrap();
    let loaded = Store::open(&root, "s", "test").unwrap().load().unwrap();
    assert!(loaded.legacy_journal);
    assert_eq!(loaded.saved.as_ref().unwrap().0.tick, 5);
    assert_eq!(seqs(&loaded), vec![9]);
}

#[test]
fn one_owner_at_a_time_and_the_next_has_the_next_epoch() {
    let root = root("owner");
    let mut store = Store::open(&root, "s", "a").unwrap();
    store.snapshot(&snapshot(1)).unwrap();
    let refused = match Store::open(&root, "s", "b") {
        Err(e) => e,
        Ok(_) => panic!("a second owner while the first holds it"),
    };
    assert_eq!(refused.kind(), io::ErrorKind::WouldBlock);
    assert!(refused.to_string().contains("instance a"), "{refused}");
    assert_eq!(
        Store::tokens(&root, "s").unwrap(),
        Some(("v".into(), "e".into())),
        "the tokens read without taking the session"
    );
    drop(store);
    let _b = Store::open(&root, "s", "b").unwrap();
    let lock = std::fs::read_to_string(root.join("s/owner.lock")).unwrap();
    assert!(
        lock.starts_with("instance b") && lock.contains("epoch 2"),
        "{lock}"
    );
    use std::os::unix::fs::PermissionsExt;
    for name in ["snapshot.bin", "journal.bin", "access", "owner.lock"] {
        let mode = std::fs::metadata(root.join("s").join(name))
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o077, 0, "{name} is private: {mode:o}");
    }
}

/// A snapshot written by a build before the faithful solver (format 1: no
/// `method` or `iterations` in the parameters) still restores, on the
/// capped solver, with its fabric's state bit for bit. The old body is
/// written here field by field as postcard lays a struct out (a tuple of
/// the same fields in the same order encodes the same bytes).
#[test]
fn a_version_1_snapshot_restores_on_the_capped_solver() {
    use twill_sim::{CpuSolver, FabricSpec, Model, Solver, preset};
    let cotton = preset("cotton-plain").unwrap();
    let mut solver = CpuSolver::new(
        FabricSpec::panel(&cotton, 6, 5, 0.01),
        Model::Pair,
        SimParams::default(),
    )
    .unwrap();
    solver.tick(&twill_sim::Scene::default());
    let st = solver.save();
    let p = SimParams::default();
    let old_params = (
        (p.rate_hz, p.substeps, p.gravity, p.damping, p.strain_limit),
        (
            p.strain_iterations,
            p.strain_relaxation,
            p.air_density_kg_m3,
        ),
        (
            p.drag_coefficient,
            p.lift_coefficient,
            p.cap_stretch,
            p.cap_shear,
        ),
        (p.cap_bend, p.cap_interlace),
    );
    // The spec as it was before outlines.
    let s = &st.spec;
    let old_spec = (
        (
            s.warp_count,
            s.weft_count,
            s.warp_spacing_m,
            s.weft_spacing_m,
        ),
        (s.yarn_diameter_m, &s.material, &s.draft, &s.placement),
    );
    let old_state = (
        (1u32, st.model, old_spec, old_params, st.tick, st.time_s),
        (
            &st.positions,
            &st.previous,
            old_conn(&st.connectivity),
            &st.pins,
        ),
        (st.next_pin_id, &st.overloaded),
    );
    let fabric = (3u32, "curtain", "cotton-plain", None::<Edge>, old_state);
    let session = (
        (1u32, "s", "v", "e", 42u64, old_params, false, 0u32),
        (Wind::default(), Vec::<(u32, Collider)>::new(), 1u32),
        (vec![fabric], 4u32),
    );
    let bytes = signed(postcard::to_allocvec(&session).unwrap(), 5);
    let (snap, generation) = read_snapshot(&bytes).unwrap();
    assert_eq!(
        (snap.version, snap.tick, generation),
        (SNAPSHOT_VERSION, 42, 5)
    );
    assert_eq!(snap.params, SimParams::default());
    let f = &snap.fabrics[0];
    assert_eq!((f.id, f.name.as_str(), snap.next_fabric), (3, "curtain", 4));
    assert_eq!(f.state, st, "the fabric's state, converted");
    let mut again = CpuSolver::new(st.spec.clone(), Model::Pair, SimParams::default()).unwrap();
    again.load(&f.state).unwrap();
    assert_eq!(again.save(), st);
}

#[test]
fn a_version_2_snapshot_restores_with_no_collider_in_motion() {
    // Format 2 is format 4 without the trailing `moved_from`, `bodies` and
    // `contact` (an empty list is one zero byte in postcard).
    let mut snap = snapshot(42);
    snap.version = 2;
    snap.colliders = vec![(
        7,
        Collider::new(twill_sim::Shape::Sphere {
            center: glam::Vec3::Y,
            radius: 0.2,
        }),
    )];
    let mut bytes = postcard::to_allocvec(&snap).unwrap();
    for _ in 0..3 {
        assert_eq!(bytes.pop(), Some(0));
    }
    let bytes = signed(bytes, 5);
    let (read, generation) = read_snapshot(&bytes).unwrap();
    assert_eq!(
        (read.version, read.tick, generation),
        (SNAPSHOT_VERSION, 42, 5)
    );
    assert_eq!(read.colliders, snap.colliders);
    assert!(read.moved_from.is_empty());
    // And format 3 reads its own, motion included.
    let mut now = snapshot(43);
    now.moved_from = vec![(7, snap.colliders[0].1.shape.clone())];
    let bytes = signed(postcard::to_allocvec(&now).unwrap(), 6);
    let (read, _) = read_snapshot(&bytes).unwrap();
    assert_eq!(read.moved_from, now.moved_from);
}

#[test]
fn a_version_3_snapshot_restores_with_no_fabric_in_contact() {
    // Format 3 is format 4 without the trailing `contact`.
    let mut snap = snapshot(42);
    snap.version = 3;
    snap.moved_from = vec![(
        7,
        twill_sim::Shape::Sphere {
            center: glam::Vec3::Y,
            radius: 0.2,
        },
    )];
    let mut bytes = postcard::to_allocvec(&snap).unwrap();
    assert_eq!(bytes.pop(), Some(0));
    let (read, _) = read_snapshot(&signed(bytes, 5)).unwrap();
    assert_eq!(read.version, SNAPSHOT_VERSION);
    assert_eq!(read.moved_from, snap.moved_from);
    assert!(read.contact.is_empty());
    // And format 4 reads its own contact.
    let mut now = snapshot(43);
    now.contact = vec![(3, twill_sim::Contact::for_fabric(2.5e-4, 4e-3, true))];
    let (read, _) = read_snapshot(&signed(postcard::to_allocvec(&now).unwrap(), 6)).unwrap();
    assert_eq!(read.contact, now.contact);
}

#[test]
fn a_version_5_snapshot_restores_its_fabrics_as_whole_rectangles() {
    // Format 5 is format 6 without each fabric spec's `outline` (its `None`
    // one zero byte at the end of the spec).
    use twill_sim::Solver;
    let spec = twill_sim::FabricSpec::panel(&twill_sim::preset("denim-twill").unwrap(), 8, 6, 5e-3);
    let solver =
        twill_sim::CpuSolver::new(spec.clone(), twill_sim::Model::Pair, SimParams::default())
            .unwrap();
    let mut snap = snapshot(42);
    snap.fabrics = vec![FabricSnapshot {
        id: 3,
        name: "swatch".into(),
        preset: "denim-twill".into(),
        pin_edge: None,
        state: solver.save(),
    }];
    let bytes = older(&snap, 5);
    let (read, _) = read_snapshot(&signed(bytes, 5)).unwrap();
    assert_eq!(read.version, SNAPSHOT_VERSION);
    assert_eq!(read.fabrics[0].state, snap.fabrics[0].state);
    // And format 6 reads a panel's outline.
    let outline = vec![[0.0, 0.0], [0.03, 0.0], [0.0, 0.02]];
    snap.fabrics[0].state.spec.outline = Some(outline.clone());
    let (read, _) = read_snapshot(&signed(older(&snap, 6), 6)).unwrap();
    assert_eq!(read.fabrics[0].state.spec.outline, Some(outline));
    assert_eq!(read.fabrics[0].state, snap.fabrics[0].state);
}

/// `snap` (of fabrics that are no garments) as format `version` (5 or 6)
/// wrote it: format 6 is format 7 without each spec's `garment` (its `None`
/// the spec's last byte), each connectivity's stitches (two empty lists,
/// its last two bytes) and each state's `sewing_from_s` (its last eight);
/// format 5 also lacks the spec's `outline` (the byte before).
fn older(snap: &SessionSnapshot, version: u32) -> Vec<u8> {
    let mut bytes = postcard::to_allocvec(snap).unwrap();
    let end_of = |bytes: &[u8], part: &[u8]| {
        (bytes.windows(part.len()))
            .position(|w| w == part)
            .expect("the part in the snapshot")
            + part.len()
    };
    // Where each part to cut ends (one past), and how many bytes before go.
    let mut cuts = Vec::new();
    for f in &snap.fabrics {
        let st = &f.state;
        assert!(st.spec.garment.is_none() && st.sewing_from_s == 0.0);
        let spec = postcard::to_allocvec(&st.spec).unwrap();
        let conn = postcard::to_allocvec(&st.connectivity).unwrap();
        let state = postcard::to_allocvec(st).unwrap();
        assert_eq!(spec.last(), Some(&0), "garment: None");
        assert_eq!(&conn[conn.len() - 2..], &[0, 0], "no stitches");
        let state_end = end_of(&bytes, &state);
        let start = state_end - state.len();
        cuts.push((state_end, 8));
        cuts.push((start + end_of(&state, &conn), 2));
        cuts.push((
            start + end_of(&state, &spec),
            if version == 5 { 2 } else { 1 },
        ));
    }
    cuts.sort();
    for &(end, n) in cuts.iter().rev() {
        bytes.drain(end - n..end);
    }
    bytes[0] = version as u8;
    bytes
}

/// A snapshot body as the store writes it: generation, checksum, tag.
fn signed(mut bytes: Vec<u8>, generation: u64) -> Vec<u8> {
    bytes.extend_from_slice(&generation.to_le_bytes());
    let crc = crc32fast::hash(&bytes);
    bytes.extend_from_slice(&crc.to_le_bytes());
    bytes.extend_from_slice(SNAPSHOT_TAG);
    bytes
}

/// A connectivity as formats 1 to 6 wrote it: its matrices, no stitches.
fn old_conn(c: &twill_sim::Connectivity) -> (usize, usize, Vec<u8>, Vec<u8>) {
    assert_eq!(c.seam_count(), 0);
    let v = serde_json::to_value(c).unwrap();
    let field = |k: &str| v[k].clone();
    (
        serde_json::from_value(field("m")).unwrap(),
        serde_json::from_value(field("n")).unwrap(),
        serde_json::from_value(field("weft")).unwrap(),
        serde_json::from_value(field("warp")).unwrap(),
    )
}
