//! Cusick drape (BS 5058, ISO 9073-9): a 30 cm disc of the fabric, clamped
//! between 18 cm discs, settles under its own weight; the drape coefficient
//! is the share of the ring outside the support that its shadow still
//! covers, `DC = (S − A_d)/(A_D − A_d)`: 1 for a sheet that stays flat, 0
//! for one that hangs straight down. The disc is cut from a 32 cm square
//! with the cut tool (a circular stroke severs exactly the links it
//! crosses); what falls outside drops away. The clamp is pins over every
//! weave point within 9 cm of the centre.
//!
//! The shadow's area is the disc's cells projected onto the floor and
//! rasterised at 1 mm; `A_D` and `A_d` are measured the same way on the flat
//! disc and its clamped centre, so the lattice's ragged rim cancels out. The
//! node count is the number of folds: maxima of the shadow's radius around
//! the centre, smoothed over 30°, a centimetre or more above its mean.

use glam::Vec3;

use super::{Case, LabResult, MakeSolver, lab_params};
use crate::cut::Cut;
use crate::error::{SpecError, SpecResult};
use crate::scene::Scene;
use crate::solver::{Particles, Pin};
use crate::spec::{FabricSpec, Placement};

const SPECIMEN_RADIUS_M: f32 = 0.15;
const SUPPORT_RADIUS_M: f32 = 0.09;
const SQUARE_M: f32 = 0.32;
/// Height of the support, m.
const HEIGHT_M: f32 = 0.5;
const SETTLE_S: f32 = 4.0;
/// How far above the mean shadow radius a fold must reach to be a node, m
/// (at least one weave point's spacing).
const NODE_RISE_M: f32 = 0.01;

/// The drape coefficient of `case`'s preset (no yarn direction).
pub fn drape(case: &Case, make: &MakeSolver) -> SpecResult<LabResult> {
    let l = case.spacing_m;
    // An even count puts the centre in the middle of a cell: every point is
    // then at half-integer spacings from it, so none lies exactly on the
    // 15 cm or 9 cm circle (which one ulp of spacing would tip either way,
    // and a hanging skirt amplifies).
    let count = 2 * (0.5 * SQUARE_M / l).round() as usize;
    let half = 0.5 * (count - 1) as f32 * l;
    let centre = Vec3::new(0.0, HEIGHT_M, 0.0);
    // Flat, face up: local x → +x, local y → −z.
    let spec = FabricSpec::panel(case.preset, count, count, l)
        .with_placement(Placement::flat(Vec3::new(-half, HEIGHT_M, half)));
    let params = lab_params(case, Vec3::new(0.0, -9.81, 0.0));
    let mut solver = make(spec, case.model, params)?;
    let rest = solver.particles();
    let radius = |p: Vec3| Vec3::new(p.x - centre.x, 0.0, p.z - centre.z).length();
    let support: Vec<(usize, usize)> = (0..count)
        .flat_map(|t| (0..count).map(move |s| (s, t)))
        .filter(|&(s, t)| radius(rest.point(s, t)) <= SUPPORT_RADIUS_M)
        .collect();
    let ring: Vec<Vec3> = (0..=720)
        .map(|i| {
            let a = i as f32 * std::f32::consts::TAU / 720.0;
            centre + SPECIMEN_RADIUS_M * Vec3::new(a.cos(), 0.0, a.sin())
        })
        .collect();
    let cut = Cut {
        points: ring,
        direction: Some(Vec3::Y),
        max_work: None,
    };
    let command = |e: crate::error::CommandError| SpecError::field("lab.drape", e.to_string());
    solver.cut(&cut).map_err(command)?;
    for &(s, t) in &support {
        solver.pin(Pin::at(s, t)).map_err(command)?;
    }
    let scene = Scene::default();
    for _ in 0..(SETTLE_S * params.rate_hz) as usize {
        solver.tick(&scene);
    }
    let now = solver.particles();
    // The disc's cells: inside the cut, intact, joined to the clamped centre.
    let (labels, _) = solver.connectivity().components();
    let centre_label = labels[(count / 2) * count + count / 2];
    let inside = |s: usize, t: usize, r: f32| {
        [(s, t), (s + 1, t), (s, t + 1), (s + 1, t + 1)]
            .iter()
            .all(|&(s, t)| radius(rest.point(s, t)) < r)
    };
    let conn = solver.connectivity();
    let cells: Vec<(usize, usize)> = (0..count - 1)
        .flat_map(|t| (0..count - 1).map(move |s| (s, t)))
        .filter(|&(s, t)| {
            inside(s, t, SPECIMEN_RADIUS_M)
                && conn.cell_intact(s, t)
                && labels[t * count + s] == centre_label
        })
        .collect();
    let support_cells: Vec<(usize, usize)> = cells
        .iter()
        .copied()
        .filter(|&(s, t)| inside(s, t, SUPPORT_RADIUS_M + 1e-6))
        .collect();
    let a_big = Shadow::of(&rest, &cells, centre).area();
    let a_small = Shadow::of(&rest, &support_cells, centre).area();
    let shadow = Shadow::of(&now, &cells, centre);
    let dc = (shadow.area() - a_small) / (a_big - a_small);
    let outline = shadow.outline(360);
    let nodes = nodes(&outline, NODE_RISE_M.max(l));
    let step = std::f32::consts::TAU / outline.len() as f32;
    Ok(LabResult {
        test: "drape",
        preset: case.preset.name.to_owned(),
        direction: "none",
        spacing_mm: case.spacing_mm(),
        measured: Some(dc),
        target: None,
        unit: "1",
        model: case.model.name(),
        backend: solver.backend(),
        method: solver.params().method.name(),
        note: format!("{nodes} nodes"),
        curve_axes: ["angle (rad)", "shadow radius (m)"],
        curve: outline
            .iter()
            .enumerate()
            .map(|(i, &r)| [i as f32 * step, r])
            .collect(),
        shape: (0..count)
            .map(|s| {
                let q = now.point(s, count / 2);
                [q.x, q.y]
            })
            .filter(|q| radius(Vec3::new(q[0], 0.0, 0.0)) < SPECIMEN_RADIUS_M && q[1] > 0.0)
            .collect(),
    })
}

/// Pixel side of the shadow's raster, m.
const PIXEL_M: f32 = 1e-3;
/// Pixels per side: the square the specimen can cover, and a margin.
const PIXELS: usize = (2.0 * (SPECIMEN_RADIUS_M + 0.01) / PIXEL_M) as usize;

/// The floor shadow of a set of cells: each cell's two triangles projected
/// straight down and rasterised on a 1 mm grid centred on the support
/// (folds over one another count once, as a shadow does).
struct Shadow {
    covered: Vec<bool>,
}

impl Shadow {
    fn of(p: &Particles, cells: &[(usize, usize)], centre: Vec3) -> Shadow {
        let mut covered = vec![false; PIXELS * PIXELS];
        let half = 0.5 * PIXELS as f32 * PIXEL_M;
        let floor = |s: usize, t: usize| {
            let q = p.point(s, t) - centre;
            [(q.x + half) / PIXEL_M, (q.z + half) / PIXEL_M]
        };
        for &(s, t) in cells {
            let (a, b, c, d) = (
                floor(s, t),
                floor(s + 1, t),
                floor(s + 1, t + 1),
                floor(s, t + 1),
            );
            for tri in [[a, b, c], [a, c, d]] {
                fill(&mut covered, tri);
            }
        }
        Shadow { covered }
    }

    fn area(&self) -> f32 {
        self.covered.iter().filter(|&&c| c).count() as f32 * PIXEL_M * PIXEL_M
    }

    /// The farthest covered radius in each of `bins` angular bins, m.
    fn outline(&self, bins: usize) -> Vec<f32> {
        let mut r = vec![0.0f32; bins];
        let c = 0.5 * PIXELS as f32;
        for (i, _) in self.covered.iter().enumerate().filter(|(_, c)| **c) {
            let (x, z) = ((i % PIXELS) as f32 + 0.5 - c, (i / PIXELS) as f32 + 0.5 - c);
            let a = z.atan2(x).rem_euclid(std::f32::consts::TAU);
            let b = ((a / std::f32::consts::TAU * bins as f32) as usize).min(bins - 1);
            r[b] = r[b].max((x * x + z * z).sqrt() * PIXEL_M);
        }
        r
    }
}

/// Marks the pixels whose centres lie in triangle `tri` (pixel units).
fn fill(covered: &mut [bool], tri: [[f32; 2]; 3]) {
    let [a, b, c] = tri;
    let edge = |p: [f32; 2], q: [f32; 2], x: f32, y: f32| {
        (q[0] - p[0]) * (y - p[1]) - (q[1] - p[1]) * (x - p[0])
    };
    let area = edge(a, b, c[0], c[1]);
    if area == 0.0 || !area.is_finite() {
        return;
    }
    let lo = |i: usize| a[i].min(b[i]).min(c[i]).floor().max(0.0) as usize;
    let hi = |i: usize| (a[i].max(b[i]).max(c[i]).ceil().max(0.0) as usize).min(PIXELS);
    for y in lo(1)..hi(1) {
        for x in lo(0)..hi(0) {
            let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
            let (w0, w1, w2) = (edge(b, c, px, py), edge(c, a, px, py), edge(a, b, px, py));
            let inside = if area > 0.0 {
                w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0
            } else {
                w0 <= 0.0 && w1 <= 0.0 && w2 <= 0.0
            };
            if inside {
                covered[y * PIXELS + x] = true;
            }
        }
    }
}

/// Folds of the shadow: local maxima of its radius, smoothed over 30°,
/// at least `rise` above the mean (so a flat disc's ragged rim has none).
fn nodes(r: &[f32], rise: f32) -> usize {
    let n = r.len();
    let w = (n / 12).max(1) / 2;
    let smooth: Vec<f32> = (0..n)
        .map(|i| (0..=2 * w).map(|k| r[(i + n + k - w) % n]).sum::<f32>() / (2 * w + 1) as f32)
        .collect();
    let mean = smooth.iter().sum::<f32>() / n as f32;
    (0..n)
        .filter(|&i| {
            let (a, b, c) = (smooth[(i + n - 1) % n], smooth[i], smooth[(i + 1) % n]);
            b > mean + rise && b > a && b >= c
        })
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rasterised_square_has_its_area_and_a_ripple_its_folds() {
        let mut covered = vec![false; PIXELS * PIXELS];
        // A 100 × 100 pixel square as two triangles, either winding.
        let (a, b, c, d) = ([10.0, 10.0], [110.0, 10.0], [110.0, 110.0], [10.0, 110.0]);
        fill(&mut covered, [a, b, c]);
        fill(&mut covered, [a, d, c]);
        assert_eq!(covered.iter().filter(|&&c| c).count(), 100 * 100);
        let flat = vec![0.15; 360];
        assert_eq!(nodes(&flat, 0.01), 0);
        // Six folds: a radius rising and falling six times around.
        let folds: Vec<f32> = (0..360)
            .map(|i| 0.12 + 0.02 * (6.0 * (i as f32).to_radians()).cos())
            .collect();
        assert_eq!(nodes(&folds, 0.01), 6);
    }
}
