//! Commanded cuts: which stretch links a blade stroke severs.
//!
//! A cut is a polyline in world space swept along a blade direction `d` (for
//! a stroke drawn on screen: the view ray). It severs a link exactly when the
//! link's segment crosses that swept surface, i.e. when, projected along `d`
//! onto a plane, the link and a polyline segment properly intersect. A point
//! lying exactly on the stroke counts as on its left side, so a cut through a
//! particle severs the links on one side of it only, never both.

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

use crate::error::{CommandError, CommandResult};

/// Most points in one cut polyline.
pub const MAX_CUT_POINTS: usize = 4096;

/// Crossing tests a cut may spend by default: links tested against
/// nearby stroke segments, plus the segments' places in the search grid.
/// 2²³ tests take ~20 ms on one core (`cargo run --release -p twill-sim
/// --example tear_cost`), about one tick; a stroke drawn across a fabric
/// needs far fewer (each link meets only the segments near it), so only
/// a stroke folded on itself thousands of times comes near it.
pub const MAX_CUT_WORK: u64 = 1 << 23;

/// Cells per side of a blade's search grid.
const GRID: usize = 64;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cut {
    /// The stroke, world frame, at least two points.
    pub points: Vec<Vec3>,
    /// Blade direction; `None` uses the fabric's mean normal.
    pub direction: Option<Vec3>,
    /// Most crossing tests this cut may cost ([`MAX_CUT_WORK`] if `None`);
    /// past it the cut is refused with nothing torn.
    #[serde(default)]
    pub max_work: Option<u64>,
}

impl Cut {
    pub fn segment(a: Vec3, b: Vec3) -> Cut {
        Cut {
            points: vec![a, b],
            direction: None,
            max_work: None,
        }
    }

    pub fn validate(&self) -> CommandResult<()> {
        if self.points.len() < 2 {
            return Err(CommandError::CutTooShort);
        }
        if self.points.len() > MAX_CUT_POINTS {
            return Err(CommandError::OutOfRange {
                field: "cut.points",
                message: format!("at most {MAX_CUT_POINTS}"),
            });
        }
        if self.points.iter().any(|p| !p.is_finite()) {
            return Err(CommandError::NotFinite {
                field: "cut.points",
            });
        }
        if let Some(d) = self.direction {
            if !d.is_finite() {
                return Err(CommandError::NotFinite {
                    field: "cut.direction",
                });
            }
            if d.length() < 1e-9 {
                return Err(CommandError::OutOfRange {
                    field: "cut.direction",
                    message: "must not be zero".into(),
                });
            }
        }
        Ok(())
    }
}

/// A cut projected onto the plane across its blade direction, its
/// segments binned in a uniform grid over their bounds so that a link is
/// tested only against the segments near it. Written here because no
/// crate we use offers a segment grid on a projected plane; parry3d's BVH
/// would do it in 3D at more cost per query.
pub struct Blade {
    e1: Vec3,
    e2: Vec3,
    segments: Vec<(Vec2, Vec2)>,
    /// The grid: bounds, cell size, and per cell (row-major) a range of `bins`.
    lo: Vec2,
    hi: Vec2,
    cell: Vec2,
    starts: Vec<u32>,
    bins: Vec<u32>,
    /// Tests spent so far, and the most allowed.
    work: u64,
    max_work: u64,
}

/// A cut that would cost more than its budget.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct OverBudget {
    pub max_work: u64,
}

impl Blade {
    pub fn new(points: &[Vec3], direction: Vec3, max_work: u64) -> Result<Blade, OverBudget> {
        let d = direction.normalize_or(Vec3::Z);
        let e1 = d.any_orthonormal_vector();
        let e2 = d.cross(e1);
        let project = |p: Vec3| Vec2::new(p.dot(e1), p.dot(e2));
        let segments: Vec<(Vec2, Vec2)> = points
            .windows(2)
            .map(|w| (project(w[0]), project(w[1])))
            .collect();
        let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
        for &(a, b) in &segments {
            lo = lo.min(a.min(b));
            hi = hi.max(a.max(b));
        }
        let cell = ((hi - lo) / GRID as f32).max(Vec2::splat(1e-9));
        let mut blade = Blade {
            e1,
            e2,
            segments,
            lo,
            hi,
            cell,
            starts: vec![0; GRID * GRID + 1],
            bins: Vec::new(),
            work: 0,
            max_work,
        };
        // Count each segment's cells first: the budget bounds the grid too,
        // and a stroke over it is refused before any cell is visited.
        let mut placed = 0u64;
        for &(a, b) in &blade.segments {
            let (c0, c1) = blade.cells(a.min(b), a.max(b));
            placed += ((c1.0 - c0.0 + 1) * (c1.1 - c0.1 + 1)) as u64;
        }
        blade.spend(placed)?;
        for &(a, b) in &blade.segments {
            let (c0, c1) = blade.cells(a.min(b), a.max(b));
            for y in c0.1..=c1.1 {
                for x in c0.0..=c1.0 {
                    blade.starts[y * GRID + x + 1] += 1;
                }
            }
        }
        for i in 0..GRID * GRID {
            blade.starts[i + 1] += blade.starts[i];
        }
        let mut fill = blade.starts.clone();
        blade.bins = vec![0; placed as usize];
        for (i, &(a, b)) in blade.segments.iter().enumerate() {
            let (c0, c1) = blade.cells(a.min(b), a.max(b));
            for y in c0.1..=c1.1 {
                for x in c0.0..=c1.0 {
                    let at = &mut fill[y * GRID + x];
                    blade.bins[*at as usize] = i as u32;
                    *at += 1;
                }
            }
        }
        Ok(blade)
    }

    /// The grid cells (x, y) from `lo` to `hi`, clamped to the grid.
    fn cells(&self, lo: Vec2, hi: Vec2) -> ((usize, usize), (usize, usize)) {
        let at = |p: Vec2| {
            let c = ((p - self.lo) / self.cell).floor();
            let clamp = |v: f32| (v.max(0.0) as usize).min(GRID - 1);
            (clamp(c.x), clamp(c.y))
        };
        (at(lo), at(hi))
    }

    fn spend(&mut self, n: u64) -> Result<(), OverBudget> {
        self.work += n;
        if self.work > self.max_work {
            Err(OverBudget {
                max_work: self.max_work,
            })
        } else {
            Ok(())
        }
    }

    /// Crossing tests spent so far.
    pub fn work(&self) -> u64 {
        self.work
    }

    fn project(&self, p: Vec3) -> Vec2 {
        Vec2::new(p.dot(self.e1), p.dot(self.e2))
    }

    /// Does the link `p`–`q` cross the swept stroke? `Err` once the cut has
    /// spent its budget.
    pub fn severs(&mut self, p: Vec3, q: Vec3) -> Result<bool, OverBudget> {
        let (p, q) = (self.project(p), self.project(q));
        let (lo, hi) = (p.min(q), p.max(q));
        if hi.x < self.lo.x || lo.x > self.hi.x || hi.y < self.lo.y || lo.y > self.hi.y {
            return Ok(false);
        }
        let (c0, c1) = self.cells(lo, hi);
        for y in c0.1..=c1.1 {
            for x in c0.0..=c1.0 {
                let range =
                    self.starts[y * GRID + x] as usize..self.starts[y * GRID + x + 1] as usize;
                self.spend(range.len() as u64)?;
                for &i in &self.bins[range] {
                    let (a, b) = self.segments[i as usize];
                    if crosses(a, b, p, q) {
                        return Ok(true);
                    }
                }
            }
        }
        Ok(false)
    }
}

/// Side of `p` relative to the directed line `a → b`: true for left or on it.
#[inline]
fn left_or_on(a: Vec2, b: Vec2, p: Vec2) -> bool {
    (b - a).perp_dot(p - a) >= 0.0
}

/// Segments `a–b` and `p–q` cross: `p` and `q` on different sides of line
/// `ab` and `a`, `b` on different sides of line `pq` (points on a line count
/// as left, which makes the test half-open and consistent).
fn crosses(a: Vec2, b: Vec2, p: Vec2, q: Vec2) -> bool {
    left_or_on(a, b, p) != left_or_on(a, b, q) && left_or_on(p, q, a) != left_or_on(p, q, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crossing_is_exact_and_half_open() {
        let mut blade = Blade::new(
            &[Vec3::new(0.5, -1.0, 0.0), Vec3::new(0.5, 1.0, 0.0)],
            Vec3::Z,
            MAX_CUT_WORK,
        )
        .unwrap();
        assert!(blade.severs(Vec3::ZERO, Vec3::X).unwrap());
        assert!(!blade.severs(Vec3::ZERO, Vec3::new(0.4, 0.0, 0.0)).unwrap());
        assert!(
            !blade
                .severs(Vec3::new(0.0, 2.0, 0.0), Vec3::new(1.0, 2.0, 0.0))
                .unwrap(),
            "beyond the stroke's end"
        );
        // Heights along the blade direction do not matter.
        assert!(
            blade
                .severs(Vec3::new(0.0, 0.0, 5.0), Vec3::new(1.0, 0.0, -5.0))
                .unwrap()
        );
        // A stroke through a particle severs exactly one of its two links.
        let mut through = Blade::new(
            &[Vec3::new(1.0, -1.0, 0.0), Vec3::new(1.0, 1.0, 0.0)],
            Vec3::Z,
            MAX_CUT_WORK,
        )
        .unwrap();
        let left = through.severs(Vec3::ZERO, Vec3::X).unwrap();
        let right = through.severs(Vec3::X, Vec3::new(2.0, 0.0, 0.0)).unwrap();
        assert!(left != right);
    }

    #[test]
    fn bad_cuts_are_refused() {
        assert_eq!(
            Cut {
                points: vec![Vec3::ZERO],
                direction: None,
                max_work: None,
            }
            .validate(),
            Err(CommandError::CutTooShort)
        );
        assert!(Cut::segment(Vec3::ZERO, Vec3::NAN).validate().is_err());
        assert!(
            Cut {
                points: vec![Vec3::ZERO, Vec3::X],
                direction: Some(Vec3::ZERO),
                max_work: None,
            }
            .validate()
            .is_err()
        );
    }

    /// The grid finds exactly the crossings the plain all-segments test
    /// finds, on a wandering stroke over a lattice of links.
    #[test]
    fn grid_agrees_with_every_segment() {
        let stroke: Vec<Vec3> = (0..300)
            .map(|i| {
                let a = i as f32 * 0.37;
                Vec3::new(a.cos() * (0.2 + 0.002 * i as f32), a.sin() * 0.7, 0.0)
            })
            .collect();
        let mut blade = Blade::new(&stroke, Vec3::Z, MAX_CUT_WORK).unwrap();
        let (e1, e2) = (blade.e1, blade.e2);
        let plain = |p: Vec3, q: Vec3| {
            stroke.windows(2).any(|w| {
                let f = |v: Vec3| Vec2::new(v.dot(e1), v.dot(e2));
                crosses(f(w[0]), f(w[1]), f(p), f(q))
            })
        };
        let (mut hits, n) = (0, 80);
        for i in 0..n {
            for j in 0..n {
                let p = Vec3::new(
                    i as f32 / n as f32 * 2.0 - 1.0,
                    j as f32 / n as f32 * 2.0 - 1.0,
                    0.0,
                );
                for q in [p + Vec3::X * 0.025, p + Vec3::Y * 0.025] {
                    let want = plain(p, q);
                    assert_eq!(blade.severs(p, q).unwrap(), want, "{p} {q}");
                    hits += want as u32;
                }
            }
        }
        assert!(hits > 100, "the stroke crosses the lattice: {hits}");
        assert!(
            blade.work() < 300 * (2 * n * n) as u64 / 10,
            "the grid skips most tests: {}",
            blade.work()
        );
    }

    #[test]
    fn a_cut_past_its_budget_is_refused() {
        // A stroke folded on itself: every segment covers the same cells.
        let zigzag: Vec<Vec3> = (0..2000)
            .map(|i| Vec3::new(if i % 2 == 0 { -1.0 } else { 1.0 }, 0.0, 0.0))
            .collect();
        let mut blade = Blade::new(&zigzag, Vec3::Z, 200_000).unwrap();
        let mut refused = false;
        for i in 0..1000 {
            let x = i as f32 / 500.0 - 1.0;
            match blade.severs(Vec3::new(x, -0.5, 0.0), Vec3::new(x, 0.5, 0.0)) {
                Ok(_) => {}
                Err(e) => {
                    assert_eq!(e.max_work, 200_000);
                    refused = true;
                    break;
                }
            }
        }
        assert!(refused, "work {}", blade.work());
        assert_eq!(
            Blade::new(&zigzag, Vec3::Z, 1000).err(),
            Some(OverBudget { max_work: 1000 }),
            "the grid itself counts"
        );
    }
}
