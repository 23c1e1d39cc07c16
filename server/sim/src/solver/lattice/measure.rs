//! The last substep's measurements (mirrors `shaders/measure.wgsl`): strains for tearing, kinetic and elastic energy, finiteness.

use glam::Vec3;
use rayon::prelude::*;

use super::*;

impl Lattice {
    /// Strain of every stretch link in `next`; links over their tear strain are
    /// returned (not yet broken). With `stats`, also kinetic energy and finiteness.
    pub fn measure(&self, tau: f32, tear_strain: [f32; 2], stats: bool) -> Vec<RowReport> {
        let dims = self.dims;
        let m = dims.m;
        let stat_row = self.static_row_len();
        let (next, pos, stat, groups) = (&self.next, &self.pos, &self.link_static, &self.groups);
        let half_mass_over_tau2 = 0.5 * self.particle_mass as f64 / (tau as f64 * tau as f64);
        (0..dims.n)
            .into_par_iter()
            .with_min_len(self.min_len())
            .map_init(
                || vec![0.0f32; m],
                |strains, t| {
                    let mut report = RowReport {
                        finite: true,
                        ..RowReport::default()
                    };
                    for (g, group) in groups.iter().enumerate() {
                        let GroupKind::Stretch(dir) = group.kind else {
                            continue;
                        };
                        if !group.has_row(t, dims.n) {
                            continue;
                        }
                        let d = dir as usize;
                        let (s0, s1) = group.s_range(m);
                        let len = s1 - s0;
                        let tt = t + group.dt;
                        let ts0 = (s0 as isize + group.ds) as usize;
                        let st = &stat[t * stat_row + g * 2 * m..][..2 * m];
                        let (rest, gain) = st.split_at(m);
                        let from = [0, 1, 2].map(|c| dims.at(t, group.from, c) + s0);
                        let to = [0, 1, 2].map(|c| dims.at(tt, group.to, c) + ts0);
                        let strains = &mut strains[..len];
                        strain_row_dispatch(
                            xyz(next, from, len),
                            xyz(next, to, len),
                            &rest[s0..s1],
                            &gain[s0..s1],
                            strains,
                        );
                        for (i, &strain) in strains.iter().enumerate() {
                            if strain > report.max_strain[d] {
                                report.max_strain[d] = strain;
                            }
                            if strain > tear_strain[d] {
                                report.broken.push((dir, s0 + i, t));
                            }
                        }
                    }
                    if stats {
                        let mut sum = 0.0f64;
                        let base = t * dims.row_len();
                        let row_next = &next[base..base + dims.row_len()];
                        let row_pos = &pos[base..base + dims.row_len()];
                        for (a, b) in row_next.iter().zip(row_pos) {
                            let v = (a - b) as f64;
                            sum += v * v;
                            if !a.is_finite() {
                                report.finite = false;
                            }
                        }
                        report.kinetic = sum * half_mass_over_tau2;
                        if !sum.is_finite() {
                            report.finite = false;
                        }
                    }
                    report
                },
            )
            .collect()
    }

    /// Elastic energy of every spring, J, in the form Störmer–Verlet
    /// conserves for linear springs: `½·k·e(x_n)·e(x_{n−1})`, the product of
    /// a spring's extensions now and one substep ago (`e²` at rest). With the
    /// half-step kinetic energy it makes a discrete energy that damping can
    /// only lower, where `½·k·e(x_n)²` would oscillate by O(ω·τ).
    pub fn elastic_energy(&self) -> f64 {
        let dims = self.dims;
        let m = dims.m;
        let normals_now = self.interlace_normal_field(&self.pos);
        let normals_then = self.interlace_normal_field(&self.prev);
        // The faithful solver's bend and shear are hinges and diagonals on
        // the weave points, summed by `faithful_energy`; its stretch links
        // and interlaces are springs of the real `k` like any other.
        let mut total = self.faithful_energy();
        for (g, group) in self.groups.iter().enumerate() {
            if group.solved && matches!(group.kind, GroupKind::Bend(_) | GroupKind::Shear) {
                continue;
            }
            for t in 0..dims.n {
                if !group.has_row(t, dims.n) {
                    continue;
                }
                let (s0, s1) = group.s_range(m);
                for s in s0..s1 {
                    let gain = self.gain(g, s, t);
                    if gain == 0.0 {
                        continue;
                    }
                    let rest = self.rest(g, s, t);
                    let ts = (s as isize + group.ds) as usize;
                    let k = (group.coeff.k * gain) as f64;
                    let extension = |buf: &[f32], normals: &[Vec3]| {
                        let a = self.position(buf, s, t, group.from);
                        let b = self.position(buf, ts, t + group.dt, group.to);
                        if group.kind == GroupKind::Interlace {
                            let normal = normals[t * m + s];
                            let d = b - a;
                            let dn = d.dot(normal);
                            (dn - rest, d - normal * dn)
                        } else {
                            ((b - a).length() - rest, Vec3::ZERO)
                        }
                    };
                    let (e_now, t_now) = extension(&self.pos, &normals_now);
                    let (e_then, t_then) = extension(&self.prev, &normals_then);
                    let kk = if e_now < 0.0 {
                        k * group.coeff.compression_ratio as f64
                    } else {
                        k
                    };
                    total += 0.5 * kk * (e_now as f64 * e_then as f64)
                        + 0.5 * k * self.slide as f64 * t_now.dot(t_then) as f64;
                }
            }
        }
        total
    }
}
