//! The faithful solver's projection ([`Method::Faithful`](crate::Method)):
//! stretch, bending and shear at the material's real stiffness, as
//! compliant constraints (XPBD: Macklin, Müller, Chentanez, "XPBD:
//! Position-Based Simulation of Compliant Constrained Dynamics", 2016; with
//! many small substeps, Macklin et al., "Small Steps in Physics
//! Simulation", 2019), on the positions the force pass predicted.
//!
//! A constraint `C` of stiffness `k` has compliance `α = 1/k`; per substep
//! of length τ, `α̃ = α/τ²`, and each iteration moves its particles by
//! `Δx = W·∇Cᵀ·Δλ` with `(∇C·W·∇Cᵀ + α̃)·Δλ = −C − α̃·λ`, `λ` summed over
//! the substep's iterations. With real cloth stiffness `α̃` is far below
//! the inverse masses (four orders for stretch, one or two for shear and
//! bending at millimetre spacings), and a chain of such constraints solved
//! one by one (Gauss–Seidel) needs about as many iterations as it has links
//! to carry a load along it: the static balance would be set by the
//! iteration count, not by the stiffness. So every family is solved a whole
//! line at a time, directly (as Deul et al. solve rods, "Direct
//! Position-Based Solver for Stiff Rods", 2018), and only the coupling
//! between lines is left to the iterations:
//!
//! - **Stretch, per yarn** (`yarn.rs`): a weft yarn is a row of weft
//!   particles, a warp yarn a column of warp particles (in the pair model
//!   different particles, which is what makes this exact); tridiagonal.
//! - **Bending, per line of weave points** (`hinge.rs`): the vector hinge
//!   `u = p_i − (p_{i−1} + p_{i+1})/2`, linear in the positions and
//!   `|u| ≈ l·θ/2` for a turn θ, with stiffness from B and the spacing
//!   (`coefficients::hinge_k`) so the bending length converges with
//!   refinement; pentadiagonal, the same matrix for x, y and z. (The capped
//!   solver's spring over two links is quadratic in θ: no stiffness at
//!   small bends.)
//! - **Shear, per row of cells** (`shear.rs`): `C = (|d₁|² − |d₂|²)/(4A)`
//!   of a cell's diagonals, the sine of its shear angle, zero for any
//!   rectangle (so it leaves stretch to the yarns); tridiagonal, cell rows
//!   of one parity at a time.
//!
//! In the pair model the weave point is the pair's midpoint, with the
//! pair's mass; a hinge or a cell moves both particles alike, so the crimp
//! is left as it was; the interlace, the pair's own link, is a constraint
//! per pair at its real stiffness (`interlace.rs`).
//!
//! Every pass writes disjoint rows (or columns) per task, in a fixed
//! order, so the result is the same bits for any thread count; nothing is
//! kept between substeps but the positions, so a saved state continues
//! exactly.

mod hinge;
mod interlace;
mod shear;
mod yarn;

use rayon::prelude::*;

use super::*;

/// The faithful projection's constants.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Faithful {
    /// Hinge stiffness along the weft, along the warp, N/m.
    pub hinge_k: [f32; 2],
    /// Shear stiffness of one cell per unit `C` (≈ shear angle), N·m.
    pub cell_k: f32,
    pub iterations: u32,
}

/// What the projection keeps between calls: buffers, and the per-line
/// gains and rest lengths, rebuilt when the statics change.
#[derive(Clone, Debug, Default)]
pub(crate) struct FaithfulScratch {
    version: Option<u64>,
    /// Weave points, row-major `t·m + s`, and their inverse masses.
    pts: Vec<Vec3>,
    orig: Vec<Vec3>,
    w: Vec<f32>,
    /// The same, column-major `s·n + t`.
    pts_t: Vec<Vec3>,
    w_t: Vec<f32>,
    /// Hinge centred at a point is there (1) or not (0): weft row-major,
    /// warp column-major.
    hinge_weft: Vec<f32>,
    hinge_warp: Vec<f32>,
    /// Cell `(s,t)` intact, row-major.
    cells: Vec<f32>,
    /// Weft stretch rest and gain row-major; warp ones column-major.
    weft_rest: Vec<f32>,
    weft_gain: Vec<f32>,
    warp_rest: Vec<f32>,
    warp_gain: Vec<f32>,
    /// One species' warp particles, column-major, and their inverse masses.
    col: [Vec<f32>; 3],
    col_w: Vec<f32>,
    /// Inverse masses augmented by the yarns' geometric stiffness, in
    /// `inv_mass`'s layout (see [`Lattice::augment_masses`]).
    w_aug: Vec<f32>,
    /// Per weave point, the geometric-stiffness mass of its weft link and
    /// of its warp link down (kept to spare an allocation per substep).
    link_mass: Vec<[f32; 2]>,
    /// Accumulated λ of the substep: hinges (weft row-major, warp
    /// column-major), cells, weft and warp yarns.
    lam_hinge: [Vec<Vec3>; 2],
    lam_cell: Vec<f32>,
    lam_yarn: [Vec<f32>; 2],
    /// The interlace's: along (x, y, z) and across (w), per pair.
    lam_interlace: Vec<glam::Vec4>,
}

impl FaithfulScratch {
    /// Zero impulses for `points` weave points.
    fn zero_impulses(&mut self, points: usize) {
        for lam in self.lam_hinge.iter_mut() {
            lam.clear();
            lam.resize(points, Vec3::ZERO);
        }
        for lam in self.lam_yarn.iter_mut().chain([&mut self.lam_cell]) {
            lam.clear();
            lam.resize(points, 0.0);
        }
        self.lam_interlace.clear();
        self.lam_interlace.resize(points, glam::Vec4::ZERO);
    }
}

impl Lattice {
    fn group_of(&self, kind: GroupKind) -> Option<usize> {
        self.groups.iter().position(|g| g.kind == kind)
    }

    fn cell_group(&self) -> Option<usize> {
        self.groups
            .iter()
            .position(|g| g.kind == GroupKind::Shear && g.ds > 0)
    }

    /// The warp yarns' species (the pair's second, the single model's only).
    fn warp_species(&self) -> usize {
        self.dims.species - 1
    }

    /// Rest area of a cell, m².
    fn cell_area(&self) -> f32 {
        self.rest_spacing[0] * self.rest_spacing[1]
    }

    /// Rebuild the per-line gains and rest lengths if the statics changed.
    fn refresh_faithful_statics(&mut self) {
        let (m, n) = (self.dims.m, self.dims.n);
        if self.faithful_scratch.version == Some(self.statics_version) {
            return;
        }

        let gain = |g: Option<usize>, s: usize, t: usize| g.map_or(0.0, |g| self.gain(g, s, t));
        let rest = |g: Option<usize>, s: usize, t: usize| g.map_or(0.0, |g| self.rest(g, s, t));
        let (bw, br) = (
            self.group_of(GroupKind::Bend(LinkDir::Weft)),
            self.group_of(GroupKind::Bend(LinkDir::Warp)),
        );
        let (sw, sr) = (
            self.group_of(GroupKind::Stretch(LinkDir::Weft)),
            self.group_of(GroupKind::Stretch(LinkDir::Warp)),
        );
        let cell = self.cell_group();
        // The buffers that are not statics refill on use.
        let mut f = FaithfulScratch::default();
        let row_major = |v: &mut Vec<f32>, at: &dyn Fn(usize, usize) -> f32| {
            v.clear();
            v.extend(
                (0..n)
                    .flat_map(|t| (0..m).map(move |s| (s, t)))
                    .map(|(s, t)| at(s, t)),
            );
        };
        let col_major = |v: &mut Vec<f32>, at: &dyn Fn(usize, usize) -> f32| {
            v.clear();
            v.extend(
                (0..m)
                    .flat_map(|s| (0..n).map(move |t| (s, t)))
                    .map(|(s, t)| at(s, t)),
            );
        };
        // A hinge at a point is there while both its yarn links are (the
        // bend group's gain at the link before it says so).
        row_major(&mut f.hinge_weft, &|s, t| {
            if s > 0 && s + 1 < m {
                gain(bw, s - 1, t)
            } else {
                0.0
            }
        });
        col_major(&mut f.hinge_warp, &|s, t| {
            if t > 0 && t + 1 < n {
                gain(br, s, t - 1)
            } else {
                0.0
            }
        });
        row_major(&mut f.cells, &|s, t| {
            if s + 1 < m && t + 1 < n {
                gain(cell, s, t)
            } else {
                0.0
            }
        });
        row_major(&mut f.weft_gain, &|s, t| {
            if s + 1 < m { gain(sw, s, t) } else { 0.0 }
        });
        row_major(&mut f.weft_rest, &|s, t| {
            if s + 1 < m { rest(sw, s, t) } else { 0.0 }
        });
        col_major(&mut f.warp_gain, &|s, t| {
            if t + 1 < n { gain(sr, s, t) } else { 0.0 }
        });
        col_major(&mut f.warp_rest, &|s, t| {
            if t + 1 < n { rest(sr, s, t) } else { 0.0 }
        });
        f.version = Some(self.statics_version);
        self.faithful_scratch = f;
    }

    /// The faithful projection of one substep, on `next` (after the pins),
    /// with a garment's seams (`sewing`) in each iteration; without the
    /// faithful solver, the seams once.
    pub fn project_faithful(
        &mut self,
        tau: f32,
        gravity: Vec3,
        mut sewing: Option<&mut super::seams::Sewing>,
    ) {
        let Some(fa) = self.faithful else {
            if let Some(sewing) = sewing {
                self.sew(sewing);
            }
            return;
        };
        self.refresh_faithful_statics();
        let (m, n) = (self.dims.m, self.dims.n);
        let mut f = std::mem::take(&mut self.faithful_scratch);
        f.zero_impulses(m * n);
        let inv_tau2 = 1.0 / (tau * tau);
        let stretch_k = |dir| {
            self.group_of(GroupKind::Stretch(dir))
                .map_or(f32::INFINITY, |g| self.groups[g].coeff.k)
        };
        let (k_weft, k_warp) = (stretch_k(LinkDir::Weft), stretch_k(LinkDir::Warp));
        let k_interlace = self
            .group_of(GroupKind::Interlace)
            .map_or(f32::INFINITY, |g| self.groups[g].coeff.k);
        let min_len = self.min_len();
        self.augment_masses(&mut f, [inv_tau2 / k_weft, inv_tau2 / k_warp]);
        self.reweigh_gravity(&f, tau * tau * gravity);
        let cells = shear::CellRows {
            m,
            area: self.cell_area(),
            alpha: inv_tau2 / fa.cell_k,
        };
        for _ in 0..fa.iterations {
            // A garment's seams in every iteration, first, so stitches and
            // cloth share what the iterations leave unsolved.
            if let Some(sewing) = sewing.as_deref_mut() {
                self.sew(sewing);
            }
            self.points_from_next(&mut f);
            let FaithfulScratch {
                pts,
                w,
                pts_t,
                w_t,
                hinge_weft,
                hinge_warp,
                cells: present,
                lam_hinge: [l_weft, l_warp],
                lam_cell,
                ..
            } = &mut f;
            let weft = hinge::Lines {
                len: m,
                alpha: inv_tau2 / fa.hinge_k[0],
                present: hinge_weft,
            };
            weft.solve(pts, w, l_weft, min_len);
            transpose_into(pts, m, n, pts_t);
            let warp = hinge::Lines {
                len: n,
                alpha: inv_tau2 / fa.hinge_k[1],
                present: hinge_warp,
            };
            warp.solve(pts_t, w_t, l_warp, min_len);
            transpose_into(pts_t, n, m, pts);
            for parity in [0, 1] {
                cells.solve(pts, w, present, lam_cell, parity, min_len);
            }
            self.points_to_next(&f);
            self.weft_yarns(&mut f, inv_tau2 / k_weft);
            self.warp_yarns(&mut f, inv_tau2 / k_warp);
            self.interlace_constraints(&mut f, inv_tau2 / k_interlace, self.slide);
        }
        self.faithful_scratch = f;
    }

    /// Every particle's inverse mass with the geometric stiffness of its
    /// yarn links added to its mass (Andrews, Teichmann, Kry, "Geometric
    /// Stiffness for Real-time Constrained Multibody Dynamics", 2017), for
    /// every block of the substep alike (Gauss–Seidel over blocks that
    /// weigh the particles differently does not converge). A yarn under
    /// tension `T` is stiff across itself by `T/l`, which the linearised
    /// solves treat explicitly: a taut yarn (a tensile test, a garment over
    /// a body) zigzags and goes chaotic once `T·τ²/(l·m)` passes about 1.
    /// The mass becomes `max(m, Σ τ²·T/l)` over the particle's yarn links
    /// (`T·τ² = |C|/α̃`, from the extension at the start of the substep, so
    /// nothing is kept for it): left alone below that, and the ratio held
    /// near 1 above. The heavier mass must weigh the loads too, or a balance
    /// under them would move ([`Lattice::reweigh_gravity`]).
    fn augment_masses(&self, f: &mut FaithfulScratch, alpha: [f32; 2]) {
        let d = self.dims;
        let (m, n) = (d.m, d.n);
        let warp_sp = self.warp_species();
        let g = |sp: usize, (s, t): (usize, usize), (s2, t2): (usize, usize), rest: f32, a: f32| {
            let len = (self.position(&self.pos, s2, t2, sp) - self.position(&self.pos, s, t, sp))
                .length();
            (len - rest).abs() / (a * rest.max(1e-9))
        };
        // Per link, row by row in parallel: the weft link from (s,t) and the
        // warp link from (s,t) down to (s,t+1).
        let FaithfulScratch {
            link_mass: links,
            w_aug,
            weft_gain,
            weft_rest,
            warp_gain,
            warp_rest,
            ..
        } = f;
        links.clear();
        links.resize(m * n, [0.0; 2]);
        links
            .par_chunks_mut(m)
            .enumerate()
            .with_min_len(self.min_len())
            .for_each(|(t, row)| {
                for (s, l) in row.iter_mut().enumerate() {
                    let (i, j) = (t * m + s, s * n + t);
                    if s + 1 < m && weft_gain[i] > 0.0 {
                        l[0] = g(0, (s, t), (s + 1, t), weft_rest[i], alpha[0]);
                    }
                    if t + 1 < n && warp_gain[j] > 0.0 {
                        l[1] = g(warp_sp, (s, t), (s, t + 1), warp_rest[j], alpha[1]);
                    }
                }
            });
        w_aug.clone_from(&self.inv_mass);
        let links = &*links;
        let min_len = self.min_len();
        w_aug
            .par_chunks_mut(d.species * m)
            .enumerate()
            .with_min_len(min_len)
            .for_each(|(t, row)| {
                for s in 0..m {
                    let at = |s: usize, t: usize| links[t * m + s];
                    // Weft links ending and starting here (weft species);
                    // warp ones above and below (the warp species).
                    let weft = at(s, t)[0] + if s > 0 { at(s - 1, t)[0] } else { 0.0 };
                    let warp = at(s, t)[1] + if t > 0 { at(s, t - 1)[1] } else { 0.0 };
                    for sp in 0..d.species {
                        let extra = if d.species == 1 {
                            weft + warp
                        } else if sp == 0 {
                            weft
                        } else {
                            warp
                        };
                        let w = &mut row[sp * m + s];
                        if *w > 0.0 {
                            *w = 1.0 / (1.0 / *w).max(extra);
                        }
                    }
                }
            });
    }

    /// The force pass moved each free particle by `τ²·g` for its weight;
    /// under an augmented mass `m̃` the same weight moves it by `τ²·g·m/m̃`
    /// (with the constraints solved in the same metric, a static balance is
    /// then the true one: `C = f/k` whatever `m̃`). Gravity is the load a
    /// hanging fabric holds still; wind and the interlace keep the plain
    /// mass.
    fn reweigh_gravity(&mut self, f: &FaithfulScratch, fall: Vec3) {
        if fall == Vec3::ZERO {
            return;
        }
        let d = self.dims;
        for t in 0..d.n {
            for sp in 0..d.species {
                for s in 0..d.m {
                    let i = d.scalar(s, t, sp);
                    let (w, wa) = (self.inv_mass[i], f.w_aug[i]);
                    if w > 0.0 && wa < w {
                        let p = self.position(&self.next, s, t, sp) - fall * (1.0 - wa / w);
                        Lattice::set_position(&mut self.next, d, s, t, sp, p);
                    }
                }
            }
        }
    }

    /// Weave points (pair midpoints) of `next` and their inverse masses
    /// (0 where any particle of the point is pinned), row- and column-major.
    fn points_from_next(&self, f: &mut FaithfulScratch) {
        let d = self.dims;
        let (m, n) = (d.m, d.n);
        f.pts.resize(m * n, Vec3::ZERO);
        f.w.resize(m * n, 0.0);
        f.pts
            .par_chunks_mut(m)
            .zip(f.w.par_chunks_mut(m))
            .enumerate()
            .with_min_len(self.min_len())
            .for_each(|(t, (pts, ws))| {
                for s in 0..m {
                    let (mut p, mut mass, mut pinned) = (Vec3::ZERO, 0.0, false);
                    for sp in 0..d.species {
                        p += self.position(&self.next, s, t, sp);
                        let w = f.w_aug[d.scalar(s, t, sp)];
                        pinned |= w == 0.0;
                        mass += if w > 0.0 { 1.0 / w } else { 0.0 };
                    }
                    pts[s] = p / d.species as f32;
                    ws[s] = if pinned { 0.0 } else { 1.0 / mass };
                }
            });
        f.orig.clone_from(&f.pts);
        transpose_into(&f.w, m, n, &mut f.w_t);
        f.pts_t.resize(m * n, Vec3::ZERO);
    }

    /// Move every particle of a point by the point's move.
    fn points_to_next(&mut self, f: &FaithfulScratch) {
        let d = self.dims;
        let m = d.m;
        let min_len = self.min_len();
        self.next
            .par_chunks_mut(d.row_len())
            .enumerate()
            .with_min_len(min_len)
            .for_each(|(t, row)| {
                for s in 0..m {
                    let i = t * m + s;
                    let delta = f.pts[i] - f.orig[i];
                    if delta == Vec3::ZERO {
                        continue;
                    }
                    for sp in 0..d.species {
                        for (c, dc) in delta.to_array().into_iter().enumerate() {
                            row[(sp * 3 + c) * m + s] += dc;
                        }
                    }
                }
            });
    }

    /// Elastic energy the faithful constraints store in `pos`, J: hinges
    /// and cells on the weave points (the stretch links are in
    /// [`Lattice::elastic_energy`]'s spring sum).
    pub fn faithful_energy(&self) -> f64 {
        let Some(fa) = self.faithful else { return 0.0 };
        let d = self.dims;
        let (m, n) = (d.m, d.n);
        let point = |s: usize, t: usize| {
            (0..d.species)
                .map(|sp| self.position(&self.pos, s, t, sp))
                .sum::<Vec3>()
                / d.species as f32
        };
        let gain = |kind, s, t| self.group_of(kind).map_or(0.0, |g| self.gain(g, s, t));
        let cell = self.cell_group();
        let area = self.cell_area();
        let mut e = 0.0f64;
        for t in 0..n {
            for s in 0..m {
                let p = point(s, t);
                if s + 2 < m && gain(GroupKind::Bend(LinkDir::Weft), s, t) > 0.0 {
                    let u = point(s + 1, t) - 0.5 * (p + point(s + 2, t));
                    e += 0.5 * (fa.hinge_k[0] * u.length_squared()) as f64;
                }
                if t + 2 < n && gain(GroupKind::Bend(LinkDir::Warp), s, t) > 0.0 {
                    let u = point(s, t + 1) - 0.5 * (p + point(s, t + 2));
                    e += 0.5 * (fa.hinge_k[1] * u.length_squared()) as f64;
                }
                if s + 1 < m && t + 1 < n && cell.is_some_and(|g| self.gain(g, s, t) > 0.0) {
                    let d1 = point(s + 1, t + 1) - p;
                    let d2 = point(s, t + 1) - point(s + 1, t);
                    let c = (d1.length_squared() - d2.length_squared()) / (4.0 * area);
                    e += 0.5 * (fa.cell_k * c * c) as f64;
                }
            }
        }
        e
    }
}

/// `dst[j·rows + i] = src[i·cols + j]` for a `rows × cols` row-major `src`.
fn transpose_into<T: Copy + Default>(src: &[T], cols: usize, rows: usize, dst: &mut Vec<T>) {
    dst.resize(rows * cols, T::default());
    for i in 0..rows {
        for j in 0..cols {
            dst[j * rows + i] = src[i * cols + j];
        }
    }
}

/// Where a row of [`solve_tridiagonal`]'s scratch keeps its diagonal, its
/// coupling to the next row, its right-hand side (the solution on return)
/// and, from `sweep`, two floats for the forward sweep.
struct Slots {
    diag: usize,
    off: usize,
    rhs: usize,
    sweep: usize,
}

/// The Thomas algorithm on `rows` rows of `stride` floats each: forward
/// elimination (`c'ᵢ = eᵢ/den`, `b'ᵢ = (rᵢ − eᵢ₋₁·b'ᵢ₋₁)/den`), then back
/// substitution into the right-hand side slots. For the symmetric positive
/// definite systems of the yarns and the cell rows it needs no pivoting.
fn solve_tridiagonal(sc: &mut [f32], stride: usize, rows: usize, at: Slots) {
    let (mut c_prev, mut b_prev, mut e_prev) = (0.0f32, 0.0f32, 0.0f32);
    for i in 0..rows {
        let o = i * stride;
        let den = sc[o + at.diag] - e_prev * c_prev;
        let c = sc[o + at.off] / den;
        let b = (sc[o + at.rhs] - e_prev * b_prev) / den;
        sc[o + at.sweep] = c;
        sc[o + at.sweep + 1] = b;
        (c_prev, b_prev, e_prev) = (c, b, sc[o + at.off]);
    }
    let mut next = 0.0f32;
    for i in (0..rows).rev() {
        let o = i * stride;
        let x = sc[o + at.sweep + 1] - sc[o + at.sweep] * next;
        sc[o + at.rhs] = x;
        next = x;
    }
}
