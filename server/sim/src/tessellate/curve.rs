//! A run's curve, sampled as a structure of arrays (Catmull–Rom as a 4-tap filter), its frames, tubes and ribbons.

use glam::Vec3;

use super::*;

/// A point on a yarn's centreline.
#[derive(Clone, Copy)]
pub(super) struct Sample {
    pub(super) p: Vec3,
    /// The curve's derivative (not normalized).
    pub(super) d: Vec3,
    /// The link the sample lies on, the tangent where `d` vanishes.
    pub(super) chord: Vec3,
    /// The fabric normal there (not normalized).
    pub(super) normal: Vec3,
}

impl Sample {
    pub(super) fn tangent(&self) -> Vec3 {
        self.d
            .try_normalize()
            .unwrap_or_else(|| self.chord.normalize_or(Vec3::X))
    }
}

/// Three coordinate arrays.
#[derive(Default)]
pub(super) struct Soa {
    pub(super) x: Vec<f32>,
    pub(super) y: Vec<f32>,
    pub(super) z: Vec<f32>,
}

impl Soa {
    pub(super) fn resize(&mut self, len: usize) {
        for c in [&mut self.x, &mut self.y, &mut self.z] {
            c.resize(len, 0.0);
        }
    }

    #[inline(always)]
    pub(super) fn get(&self, l: usize) -> Vec3 {
        Vec3::new(self.x[l], self.y[l], self.z[l])
    }

    #[inline(always)]
    pub(super) fn set(&mut self, l: usize, v: Vec3) {
        (self.x[l], self.y[l], self.z[l]) = (v.x, v.y, v.z);
    }
}

/// Each element of `(x, y, z)` over its length, as glam's `try_normalize`
/// computes it, with `ok[l]` whether that succeeded (a finite, non-zero
/// reciprocal length). Returns whether all did.
#[inline(always)]
pub(super) fn normalize_all(x: &mut [f32], y: &mut [f32], z: &mut [f32], ok: &mut [bool]) -> bool {
    let n = x.len();
    let (y, z, ok) = (&mut y[..n], &mut z[..n], &mut ok[..n]);
    let mut all = true;
    for l in 0..n {
        let r = 1.0 / (x[l] * x[l] + y[l] * y[l] + z[l] * z[l]).sqrt();
        x[l] *= r;
        y[l] *= r;
        z[l] *= r;
        ok[l] = r.is_finite() && r > 0.0;
        all &= ok[l];
    }
    all
}

/// Sample indices `k` along a [`Curve`] in order, with their lanes.
pub(super) struct Order {
    pub(super) links: usize,
    pub(super) per_link: usize,
    pub(super) i: usize,
    pub(super) j: usize,
}

impl Iterator for Order {
    type Item = (usize, usize);

    #[inline(always)]
    fn next(&mut self) -> Option<(usize, usize)> {
        let (i, j) = (self.i, self.j);
        if i > self.links {
            return None;
        }
        if i == self.links {
            // The final sample.
            self.i += 1;
            let end = self.links * self.per_link;
            return Some((end, end));
        }
        self.j += 1;
        if self.j == self.per_link {
            (self.i, self.j) = (i + 1, 0);
        }
        Some((i * self.per_link + j, j * self.links + i))
    }
}

/// One run's curve, sampled as a structure of arrays so that every step is
/// a loop over plain `f32` slices that the compiler vectorizes: the curve
/// is a 4-tap filter over the run's particles (uniform Catmull–Rom at a
/// fixed `u` per sub-sample), the normalizations run in vector lanes.
/// Kept per thread and reused from run to run.
///
/// Layout: sample `k = i·per_link + j` (link `i`, sub-sample `j`) lives at
/// lane `j·links + i`; the run's last particle, the final sample, at lane
/// `per_link·links`.
#[derive(Default)]
pub(super) struct Curve {
    pub(super) links: usize,
    pub(super) per_link: usize,
    /// The run's particles with one control point before and one after:
    /// the yarn's neighbours where it continues past the run (so runs split
    /// at patch borders meet smoothly), mirrored end points where it does not.
    pub(super) q: Soa,
    /// FabricView normals at the run's particles.
    pub(super) n: Soa,
    pub(super) p: Soa,
    /// The curve's derivative.
    pub(super) d: Soa,
    pub(super) normal: Soa,
    /// The unit tangent.
    pub(super) t: Soa,
    /// The frame across the yarn (tubes, fibers), or across and face (ribbons).
    pub(super) up: Soa,
    pub(super) side: Soa,
    pub(super) ok: Vec<bool>,
    pub(super) ok2: Vec<bool>,
}

impl Curve {
    /// Every sample in order along the yarn as (k, lane).
    #[inline(always)]
    pub(super) fn order(&self) -> Order {
        Order {
            links: self.links,
            per_link: self.per_link,
            i: 0,
            j: 0,
        }
    }

    /// The sample at a lane, for the scalar fallbacks.
    pub(super) fn sample_at(&self, l: usize) -> Sample {
        let i = if l == self.links * self.per_link {
            self.links - 1
        } else {
            l % self.links
        };
        Sample {
            p: self.p.get(l),
            d: self.d.get(l),
            chord: self.q.get(i + 2) - self.q.get(i + 1),
            normal: self.normal.get(l),
        }
    }

    /// Positions, derivatives and interpolated normals of every sample.
    #[inline(always)]
    /// Without `normals` (ribbons) the fabric normals are neither read
    /// nor interpolated.
    pub(super) fn sample(
        &mut self,
        frame: &UnitInputs,
        run: &Run,
        weights: &[([f32; 4], [f32; 4])],
        normals: bool,
    ) {
        let links = run.last - run.first;
        let per_link = weights.len();
        (self.links, self.per_link) = (links, per_link);
        let len = if run.weft {
            frame.fabric.m()
        } else {
            frame.fabric.n()
        };
        self.q.resize(links + 3);
        self.n.resize(links + 1);
        for (i, particle) in (run.first..=run.last).enumerate() {
            self.q.set(i + 1, frame.at(run, particle));
        }
        if normals {
            for (i, particle) in (run.first..=run.last).enumerate() {
                self.n.set(i, frame.normal_at(run, particle));
            }
        }
        let (first, last) = (run.first, run.last);
        let before = if first > 0 && frame.linked(run, first - 1) {
            frame.at(run, first - 1)
        } else {
            2.0 * self.q.get(1) - self.q.get(2)
        };
        let after = if last + 1 < len && frame.linked(run, last) {
            frame.at(run, last + 1)
        } else {
            2.0 * self.q.get(links + 1) - self.q.get(links)
        };
        self.q.set(0, before);
        self.q.set(links + 2, after);
        let lanes = links * per_link + 1;
        for soa in [&mut self.p, &mut self.d, &mut self.normal] {
            soa.resize(lanes);
        }
        self.ok.resize(lanes, false);
        self.ok2.resize(lanes, false);
        for (j, &(w, dw)) in weights.iter().enumerate() {
            let u = j as f32 / per_link as f32;
            let lanes = j * links..(j + 1) * links;
            for (q, n, p, d, normal) in [
                (
                    &self.q.x,
                    &self.n.x,
                    &mut self.p.x,
                    &mut self.d.x,
                    &mut self.normal.x,
                ),
                (
                    &self.q.y,
                    &self.n.y,
                    &mut self.p.y,
                    &mut self.d.y,
                    &mut self.normal.y,
                ),
                (
                    &self.q.z,
                    &self.n.z,
                    &mut self.p.z,
                    &mut self.d.z,
                    &mut self.normal.z,
                ),
            ] {
                let (p, d, normal) = (
                    &mut p[lanes.clone()],
                    &mut d[lanes.clone()],
                    &mut normal[lanes.clone()],
                );
                let (q0, q1, q2, q3) = (
                    &q[0..links],
                    &q[1..links + 1],
                    &q[2..links + 2],
                    &q[3..links + 3],
                );
                let (n1, n2) = (&n[0..links], &n[1..links + 1]);
                for i in 0..links {
                    p[i] = w[0] * q0[i] + w[1] * q1[i] + w[2] * q2[i] + w[3] * q3[i];
                    d[i] = dw[0] * q0[i] + dw[1] * q1[i] + dw[2] * q2[i] + dw[3] * q3[i];
                }
                if normals {
                    for i in 0..links {
                        normal[i] = n1[i] + (n2[i] - n1[i]) * u;
                    }
                }
            }
        }
        // The final sample: the last particle, its tangent along the last link.
        let end = links * per_link;
        self.p.set(end, self.q.get(links + 1));
        self.d.set(end, self.q.get(links + 2) - self.q.get(links));
        self.normal.set(end, self.n.get(links));
    }

    /// `t` the unit tangent, where `d` can be normalized (`ok`).
    #[inline(always)]
    pub(super) fn tangents(&mut self) -> bool {
        let lanes = self.d.x.len();
        for soa in [&mut self.t, &mut self.up, &mut self.side] {
            soa.resize(lanes);
        }
        self.t.x.copy_from_slice(&self.d.x);
        self.t.y.copy_from_slice(&self.d.y);
        self.t.z.copy_from_slice(&self.d.z);
        normalize_all(&mut self.t.x, &mut self.t.y, &mut self.t.z, &mut self.ok)
    }

    /// `side = t × up`, glam's cross product lane by lane.
    #[inline(always)]
    pub(super) fn cross_t_up_into_side(&mut self) {
        let lanes = self.t.x.len();
        let (tx, ty, tz) = (&self.t.x[..lanes], &self.t.y[..lanes], &self.t.z[..lanes]);
        let (ux, uy, uz) = (
            &self.up.x[..lanes],
            &self.up.y[..lanes],
            &self.up.z[..lanes],
        );
        let (sx, sy, sz) = (
            &mut self.side.x[..lanes],
            &mut self.side.y[..lanes],
            &mut self.side.z[..lanes],
        );
        for l in 0..lanes {
            sx[l] = ty[l] * uz[l] - uy[l] * tz[l];
            sy[l] = tz[l] * ux[l] - uz[l] * tx[l];
            sz[l] = tx[l] * uy[l] - ux[l] * ty[l];
        }
    }

    /// Per sample the unit tangent `t` and the [`frame`] across it in `up`
    /// and `side`; samples the vector path cannot normalize take the scalar
    /// one with its fallbacks.
    #[inline(always)]
    pub(super) fn frames(&mut self) {
        let tangents = self.tangents();
        let lanes = self.t.x.len();
        {
            let (tx, ty, tz) = (&self.t.x[..lanes], &self.t.y[..lanes], &self.t.z[..lanes]);
            let (nx, ny, nz) = (
                &self.normal.x[..lanes],
                &self.normal.y[..lanes],
                &self.normal.z[..lanes],
            );
            let (ux, uy, uz) = (
                &mut self.up.x[..lanes],
                &mut self.up.y[..lanes],
                &mut self.up.z[..lanes],
            );
            for l in 0..lanes {
                // The normal made perpendicular to the tangent.
                let along = nx[l] * tx[l] + ny[l] * ty[l] + nz[l] * tz[l];
                ux[l] = nx[l] - tx[l] * along;
                uy[l] = ny[l] - ty[l] * along;
                uz[l] = nz[l] - tz[l] * along;
            }
        }
        let ups = normalize_all(
            &mut self.up.x,
            &mut self.up.y,
            &mut self.up.z,
            &mut self.ok2,
        );
        self.cross_t_up_into_side();
        if tangents && ups {
            return;
        }
        for l in 0..lanes {
            if !(self.ok[l] && self.ok2[l]) {
                let q = self.sample_at(l);
                let t = q.tangent();
                let (up, side) = basis_across(t, q.normal);
                self.t.set(l, t);
                self.up.set(l, up);
                self.side.set(l, side);
            }
        }
    }

    /// Per sample a ribbon's direction across in `up` (across the yarn and
    /// the view ray to `eye`, so its face turns to the eye) and its unit
    /// face normal in `side`.
    #[inline(always)]
    pub(super) fn ribbons(&mut self, eye: Vec3) {
        let tangents = self.tangents();
        let lanes = self.t.x.len();
        {
            // t × (eye − p), glam's cross product.
            let (tx, ty, tz) = (&self.t.x[..lanes], &self.t.y[..lanes], &self.t.z[..lanes]);
            let (px, py, pz) = (&self.p.x[..lanes], &self.p.y[..lanes], &self.p.z[..lanes]);
            let (ax, ay, az) = (
                &mut self.up.x[..lanes],
                &mut self.up.y[..lanes],
                &mut self.up.z[..lanes],
            );
            for l in 0..lanes {
                let (ex, ey, ez) = (eye.x - px[l], eye.y - py[l], eye.z - pz[l]);
                ax[l] = ty[l] * ez - ey * tz[l];
                ay[l] = tz[l] * ex - ez * tx[l];
                az[l] = tx[l] * ey - ex * ty[l];
            }
        }
        let acrosses = normalize_all(
            &mut self.up.x,
            &mut self.up.y,
            &mut self.up.z,
            &mut self.ok2,
        );
        {
            // face = across × t; unit, since across is perpendicular to the unit t.
            let (tx, ty, tz) = (&self.t.x[..lanes], &self.t.y[..lanes], &self.t.z[..lanes]);
            let (ax, ay, az) = (
                &self.up.x[..lanes],
                &self.up.y[..lanes],
                &self.up.z[..lanes],
            );
            let (fx, fy, fz) = (
                &mut self.side.x[..lanes],
                &mut self.side.y[..lanes],
                &mut self.side.z[..lanes],
            );
            for l in 0..lanes {
                fx[l] = ay[l] * tz[l] - ty[l] * az[l];
                fy[l] = az[l] * tx[l] - tz[l] * ax[l];
                fz[l] = ax[l] * ty[l] - tx[l] * ay[l];
            }
        }
        if tangents && acrosses {
            return;
        }
        for l in 0..lanes {
            if !(self.ok[l] && self.ok2[l]) {
                let q = self.sample_at(l);
                let t = q.tangent();
                // Seen along the yarn, any direction across will do.
                let across = t
                    .cross(eye - q.p)
                    .try_normalize()
                    .unwrap_or_else(|| t.any_orthonormal_vector());
                self.up.set(l, across);
                self.side.set(l, across.cross(t));
            }
        }
    }
}

/// An orthonormal frame across the unit `tangent`: `up` along the fabric
/// normal (any length) made perpendicular to it, `side` across.
pub(super) fn basis_across(tangent: Vec3, normal: Vec3) -> (Vec3, Vec3) {
    let up = (normal - tangent * normal.dot(tangent))
        .try_normalize()
        .unwrap_or_else(|| tangent.any_orthonormal_vector());
    (up, tangent.cross(up))
}
