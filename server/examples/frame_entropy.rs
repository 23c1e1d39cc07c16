//! How far the particle frame coding is from what its residuals allow:
//! `cargo run --release -p twill-server --example frame_entropy -- [size]`.
//!
//! Runs the demo fabric (2 s to settle), keyframes it on the server's grid,
//! then codes a second of deltas against that keyframe as the server does,
//! and prints bytes per particle under predictor 4 (the server's) and 3 (the
//! planar guess alone), coded as the server codes them (deflate searching
//! runs only, which no zlib level changes), beside the order-0 entropy of
//! the residuals each leaves: no coder of those residuals that takes them
//! one at a time does better than that.
//! For comparison, the same entropy under other predictors: median edge
//! (LOCO-I), gradient along the row, and planar on the warp plane minus
//! the weft plane (a pair moves together).

use std::collections::HashMap;

use twill_proto::codec::{self, Grid};
use twill_server::backend::Backend;
use twill_server::demo;

fn main() -> anyhow::Result<()> {
    let size: usize = std::env::args().nth(1).map_or(Ok(128), |s| s.parse())?;
    let (mut solver, scene) = demo::demo_fabric(&Backend::cpu(), size)?;
    for _ in 0..120 {
        solver.tick(&scene);
    }
    let points = |s: &dyn twill_sim::Solver| -> Vec<[f32; 3]> {
        let p = s.particles();
        p.weft.iter().chain(&p.warp).map(|v| v.to_array()).collect()
    };
    let n = size * size;
    let particles = points(&*solver).len();
    let key_points = points(&*solver);
    let grid = Grid::around(&key_points, 0.05);
    let key = grid
        .quantize(&key_points)
        .ok_or_else(|| anyhow::anyhow!("the keyframe does not quantize"))?;
    let (mut coded, mut planar_coded, mut frames) = (0usize, 0usize, 0usize);
    // planar (predictor 3), median edge, gradient, planar of warp − weft,
    // planar plus the diagonal guess (predictor 4)
    let mut histograms: Vec<HashMap<i32, f64>> = vec![HashMap::new(); 5];
    for _ in 0..59 {
        solver.tick(&scene);
        let Some(q) = grid.quantize(&points(&*solver)) else {
            break; // left the keyframe's box: the server would keyframe again
        };
        coded += codec::encode_delta(&q, &key, n, size, 1).len();
        frames += 1;
        let delta: Vec<i32> = q
            .iter()
            .zip(&key)
            .map(|(&a, &b)| a as i32 - b as i32)
            .collect();
        planar_coded += codec::encode_values(&delta, n, size, 3, 1).len();
        let mut pair_difference = delta.clone();
        for axis in 0..3 {
            for i in 0..n {
                pair_difference[(2 * axis + 1) * n + i] -= delta[2 * axis * n + i];
            }
        }
        for (plane, paired) in delta.chunks(n).zip(pair_difference.chunks(n)) {
            let planar_residual =
                |j: usize| plane[j] - (plane[j - 1] + plane[j - size] - plane[j - size - 1]);
            for t in 1..size {
                for s in 1..size {
                    let j = t * size + s;
                    // Predictor 4 inside the plane (its edge rules aside).
                    let diagonal = if t >= 2 && s >= 2 && s + 1 < size {
                        planar_residual(j)
                            - ((planar_residual(j - size - 1) + planar_residual(j - size + 1)) >> 1)
                    } else {
                        planar_residual(j)
                    };
                    let (a, b, c) = (plane[j - 1], plane[j - size], plane[j - size - 1]);
                    let planar = a + b - c;
                    let median = if c >= a.max(b) {
                        a.min(b)
                    } else if c <= a.min(b) {
                        a.max(b)
                    } else {
                        planar
                    };
                    let gradient = if s + 1 < size {
                        a + (plane[j - size + 1] - c) / 2
                    } else {
                        planar
                    };
                    let paired_planar =
                        paired[j] - (paired[j - 1] + paired[j - size] - paired[j - size - 1]);
                    for (h, residual) in histograms.iter_mut().zip([
                        plane[j] - planar,
                        plane[j] - median,
                        plane[j] - gradient,
                        paired_planar,
                        diagonal,
                    ]) {
                        *h.entry(residual).or_default() += 1.0;
                    }
                }
            }
        }
    }
    let entropy = |h: &HashMap<i32, f64>| {
        let total: f64 = h.values().sum();
        h.values()
            .map(|&c| -(c / total) * (c / total).log2())
            .sum::<f64>()
    };
    let (bits, diagonal_bits) = (entropy(&histograms[0]), entropy(&histograms[4]));
    let per = |bytes: usize| bytes as f64 / (frames * particles) as f64;
    println!(
        "{size}² demo fabric, {frames} deltas on a {:.1} µm grid step:",
        1e6 * grid.error_bound().iter().fold(0.0f32, |a, &b| a.max(b)) * 2.0
    );
    println!(
        "  predictor 4 (the server's): {:.2} B/particle coded; residual entropy {diagonal_bits:.2} bits per coordinate = {:.2} B/particle",
        per(coded),
        3.0 * diagonal_bits / 8.0
    );
    println!(
        "  predictor 3 (planar):       {:.2} B/particle coded; residual entropy {bits:.2} bits per coordinate = {:.2} B/particle",
        per(planar_coded),
        3.0 * bits / 8.0
    );
    println!(
        "  other predictors, bits per coordinate: median edge {:.2}, gradient {:.2}, warp predicted from weft {:.2}",
        entropy(&histograms[1]),
        entropy(&histograms[2]),
        entropy(&histograms[3])
    );
    Ok(())
}
