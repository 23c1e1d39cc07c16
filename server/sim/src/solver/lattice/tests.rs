//! Unit tests of the lattice's layout helpers: the lane transposition and tether runs.

use super::tethers::{TetherRun, tether_runs_of};
use super::*;

fn run(end: u32, first: u32, step: u32) -> TetherRun {
    TetherRun { end, first, step }
}

/// Expand runs back into one anchor per point.
fn ids_of(runs: &[TetherRun]) -> Vec<u32> {
    let mut ids = Vec::new();
    for r in runs {
        let start = ids.len() as u32;
        ids.extend((0..r.end - start).map(|k| r.first + r.step * k));
    }
    ids
}

#[test]
fn the_transposition_moves_every_float_to_its_lane_and_back() {
    // 21 columns: two full 8-column tiles and a scalar remainder.
    let m = 21;
    for count in [SWEEP_ROWS, 5] {
        let value = |k: usize, i: usize| (k * 1000 + i) as f32;
        let mut storage: Vec<Vec<f32>> = (0..count)
            .map(|k| (0..3 * m).map(|i| value(k, i)).collect())
            .collect();
        let mut rows: Vec<&mut [f32]> = storage.iter_mut().map(|r| &mut r[..]).collect();
        let mut lanes = Lanes::new(m);
        transpose_in(&rows, &mut lanes, m);
        for k in 0..count {
            for s in 0..m {
                assert_eq!(lanes.x[s][k], value(k, s));
                assert_eq!(lanes.y[s][k], value(k, m + s));
                assert_eq!(lanes.z[s][k], value(k, 2 * m + s));
            }
        }
        for lane in lanes.x.iter_mut().chain(&mut lanes.y).chain(&mut lanes.z) {
            for v in lane.iter_mut() {
                *v = -*v;
            }
        }
        transpose_out(&mut rows, &lanes, m);
        for (k, row) in rows.iter().enumerate() {
            for (i, v) in row.iter().enumerate() {
                assert_eq!(*v, -value(k, i), "row {k}, float {i}");
            }
        }
    }
}

#[test]
fn tether_runs_cover_a_row_exactly() {
    // Two corner pins: each half of the row has one nearest pin.
    let corners = [0, 0, 0, 1, 1, 1];
    assert_eq!(tether_runs_of(&corners), [run(3, 0, 0), run(6, 1, 0)]);
    // A pinned edge: slot 1 of column 0 is pin 1, then s − 1 for s ≥ 1.
    let edge = [1, 0, 1, 2, 3];
    assert_eq!(tether_runs_of(&edge), [run(1, 1, 0), run(5, 0, 1)]);
    let mixed = [5, 6, 7, 7, 7, 2, 9, 4, 4];
    let runs = tether_runs_of(&mixed);
    assert_eq!(ids_of(&runs), mixed);
    assert_eq!(
        runs,
        [
            run(3, 5, 1),
            run(5, 7, 0),
            run(6, 2, 0),
            run(7, 9, 0),
            run(9, 4, 0)
        ]
    );
    assert!(tether_runs_of(&[]).is_empty());
}
