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

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cut {
    /// The stroke, world frame, at least two points.
    pub points: Vec<Vec3>,
    /// Blade direction; `None` uses the fabric's mean normal.
    pub direction: Option<Vec3>,
}

impl Cut {
    pub fn segment(a: Vec3, b: Vec3) -> Cut {
        Cut {
            points: vec![a, b],
            direction: None,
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

/// A cut projected onto the plane across its blade direction, ready to test links.
pub struct Blade {
    e1: Vec3,
    e2: Vec3,
    segments: Vec<(Vec2, Vec2, Vec2, Vec2)>, // a, b, bounding min, bounding max
}

impl Blade {
    pub fn new(points: &[Vec3], direction: Vec3) -> Blade {
        let d = direction.normalize_or(Vec3::Z);
        let e1 = d.any_orthonormal_vector();
        let e2 = d.cross(e1);
        let project = |p: Vec3| Vec2::new(p.dot(e1), p.dot(e2));
        let segments = points
            .windows(2)
            .map(|w| {
                let (a, b) = (project(w[0]), project(w[1]));
                (a, b, a.min(b), a.max(b))
            })
            .collect();
        Blade { e1, e2, segments }
    }

    fn project(&self, p: Vec3) -> Vec2 {
        Vec2::new(p.dot(self.e1), p.dot(self.e2))
    }

    /// Does the link `p`–`q` cross the swept stroke?
    pub fn severs(&self, p: Vec3, q: Vec3) -> bool {
        let (p, q) = (self.project(p), self.project(q));
        let (lo, hi) = (p.min(q), p.max(q));
        self.segments.iter().any(|&(a, b, smin, smax)| {
            if hi.x < smin.x || lo.x > smax.x || hi.y < smin.y || lo.y > smax.y {
                return false;
            }
            crosses(a, b, p, q)
        })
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
        let blade = Blade::new(
            &[Vec3::new(0.5, -1.0, 0.0), Vec3::new(0.5, 1.0, 0.0)],
            Vec3::Z,
        );
        assert!(blade.severs(Vec3::ZERO, Vec3::X));
        assert!(!blade.severs(Vec3::ZERO, Vec3::new(0.4, 0.0, 0.0)));
        assert!(
            !blade.severs(Vec3::new(0.0, 2.0, 0.0), Vec3::new(1.0, 2.0, 0.0)),
            "beyond the stroke's end"
        );
        // Heights along the blade direction do not matter.
        assert!(blade.severs(Vec3::new(0.0, 0.0, 5.0), Vec3::new(1.0, 0.0, -5.0)));
        // A stroke through a particle severs exactly one of its two links.
        let through = Blade::new(
            &[Vec3::new(1.0, -1.0, 0.0), Vec3::new(1.0, 1.0, 0.0)],
            Vec3::Z,
        );
        let left = through.severs(Vec3::ZERO, Vec3::X);
        let right = through.severs(Vec3::X, Vec3::new(2.0, 0.0, 0.0));
        assert!(left != right);
    }

    #[test]
    fn bad_cuts_are_refused() {
        assert_eq!(
            Cut {
                points: vec![Vec3::ZERO],
                direction: None
            }
            .validate(),
            Err(CommandError::CutTooShort)
        );
        assert!(Cut::segment(Vec3::ZERO, Vec3::NAN).validate().is_err());
        assert!(
            Cut {
                points: vec![Vec3::ZERO, Vec3::X],
                direction: Some(Vec3::ZERO)
            }
            .validate()
            .is_err()
        );
    }
}
