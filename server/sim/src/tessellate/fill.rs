//! Filling a unit's positions and normals: panel rows, yarn tubes and ribbons, fibers.

use glam::Vec3;

use super::*;

/// What every unit reads in one frame.
pub(super) struct UnitInputs<'a> {
    pub(super) fabric: &'a FabricView<'a>,
    pub(super) field: &'a Field,
    pub(super) options: &'a Options,
    pub(super) plan: &'a Plan,
    pub(super) yarn_weights: Vec<([f32; 4], [f32; 4])>,
    pub(super) fiber_weights: Vec<([f32; 4], [f32; 4])>,
    /// Tube ring offsets and normals in (up, side) coordinates.
    pub(super) ring: Vec<(f32, f32, f32, f32)>,
}

impl<'a> UnitInputs<'a> {
    pub(super) fn new(
        fabric: &'a FabricView<'a>,
        field: &'a Field,
        options: &'a Options,
        plan: &'a Plan,
    ) -> Self {
        let sides = plan.tube_sides;
        let width = 0.5 * fabric.yarn_diameter_m;
        let height = width * options.tube_flatness;
        let ring = (0..sides)
            .map(|j| {
                let (sin, cos) = (std::f32::consts::TAU * j as f32 / sides as f32).sin_cos();
                // The normal of an ellipse x = a·cos, y = b·sin is ∝ (cos/a, sin/b).
                let (nu, ns) = (cos / height.max(1e-12), sin / width.max(1e-12));
                let len = (nu * nu + ns * ns).sqrt();
                (height * cos, width * sin, nu / len, ns / len)
            })
            .collect();
        UnitInputs {
            fabric,
            field,
            options,
            plan,
            yarn_weights: catmull_rom_weights(plan.yarn_samples_per_link),
            fiber_weights: catmull_rom_weights(plan.fiber_samples_per_link),
            ring,
        }
    }

    /// Particle `i` along a run's yarn.
    pub(super) fn at(&self, run: &Run, i: usize) -> Vec3 {
        if run.weft {
            self.fabric.weft(i, run.yarn)
        } else {
            self.fabric.warp(run.yarn, i)
        }
    }

    /// Does the link from particle `i` to `i + 1` of the run's yarn hold?
    pub(super) fn linked(&self, run: &Run, i: usize) -> bool {
        if run.weft {
            self.fabric.connectivity.weft(i, run.yarn)
        } else {
            self.fabric.connectivity.warp(run.yarn, i)
        }
    }

    pub(super) fn normal_at(&self, run: &Run, i: usize) -> Vec3 {
        let m = self.fabric.m();
        if run.weft {
            self.field.normals[run.yarn * m + i]
        } else {
            self.field.normals[i * m + run.yarn]
        }
    }

    /// Positions (and normals) of one triangle unit.
    #[inline(always)]
    pub(super) fn fill_triangles(
        &self,
        curve: &mut Curve,
        unit: &Unit,
        positions: &mut [[f32; 3]],
        normals: &mut [[f32; 3]],
    ) {
        let m = self.fabric.m();
        match unit.kind {
            UnitKind::PanelRow { s0, s1, t, .. } => {
                let row = t * m;
                for (i, s) in (s0..s1).enumerate() {
                    positions[i] = self.field.mids[row + s].to_array();
                    normals[i] = self.field.normals[row + s].to_array();
                }
            }
            UnitKind::Yarn(run) => {
                let width = 0.5 * self.fabric.yarn_diameter_m;
                let ribbon = matches!(self.options.yarn_style, YarnStyle::Ribbon { .. });
                curve.sample(self, &run, &self.yarn_weights, !ribbon);
                match self.options.yarn_style {
                    YarnStyle::Tube => {
                        curve.frames();
                        let ring = &self.ring;
                        let sides = ring.len();
                        for (k, l) in curve.order() {
                            let (p, up, side) =
                                (curve.p.get(l), curve.up.get(l), curve.side.get(l));
                            let at = k * sides;
                            for (j, &(ou, os, nu, ns)) in ring.iter().enumerate() {
                                positions[at + j] = (p + up * ou + side * os).to_array();
                                normals[at + j] = (up * nu + side * ns).to_array();
                            }
                        }
                    }
                    YarnStyle::Ribbon { eye } => {
                        curve.ribbons(eye);
                        // `up` holds the direction across, `side` the face normal.
                        for (k, l) in curve.order() {
                            let (p, across, face) =
                                (curve.p.get(l), curve.up.get(l), curve.side.get(l));
                            positions[2 * k] = (p - across * width).to_array();
                            positions[2 * k + 1] = (p + across * width).to_array();
                            normals[2 * k] = face.to_array();
                            normals[2 * k + 1] = face.to_array();
                        }
                    }
                }
            }
            UnitKind::Fibers { .. } => unreachable!("fibers are line units"),
        }
    }

    /// Positions of one line unit: its fibers wound around the yarn's
    /// centreline at 0.3 of its diameter with `twist_per_m` turns per metre
    /// of yarn (S or Z), the twist continuous across patch borders (arc
    /// length counts from the yarn's first particle).
    #[inline(always)]
    pub(super) fn fill_lines(&self, curve: &mut Curve, unit: &Unit, positions: &mut [[f32; 3]]) {
        let UnitKind::Fibers {
            run,
            samples: count_along,
        } = unit.kind
        else {
            unreachable!("only fibers are line units");
        };
        let m = self.fabric.m();
        let radius = 0.3 * self.fabric.yarn_diameter_m;
        let turn = match self.options.twist {
            Twist::Z => 1.0,
            Twist::S => -1.0,
        } * std::f32::consts::TAU
            * self.options.twist_per_m;
        let count = self.plan.fibers;
        // Each fiber's phase as a rotation, so a sample needs one sin_cos.
        let phases: Vec<(f32, f32)> = (0..count)
            .map(|f| (std::f32::consts::TAU * f as f32 / count as f32).sin_cos())
            .collect();
        let mut length = if run.weft {
            self.field.weft_arc[run.yarn * m + run.first]
        } else {
            self.field.warp_arc[run.first * m + run.yarn]
        };
        curve.sample(self, &run, &self.fiber_weights, true);
        curve.frames();
        let mut previous: Option<Vec3> = None;
        // In order along the yarn: the arc length accumulates.
        for (k, l) in curve.order() {
            let p = curve.p.get(l);
            if let Some(before) = previous {
                length += p.distance(before);
            }
            previous = Some(p);
            let (up, side) = (curve.up.get(l), curve.side.get(l));
            let (sin, cos) = (turn * length).sin_cos();
            for (f, &(ps, pc)) in phases.iter().enumerate() {
                // cos and sin of (phase + twist angle).
                let (c, s) = (pc * cos - ps * sin, ps * cos + pc * sin);
                positions[f * count_along + k] = (p + (up * c + side * s) * radius).to_array();
            }
        }
    }
}

simd_dispatch! {
    /// [`UnitInputs::fill_triangles`], vectorized 16 or 8 lanes wide where the CPU can.
    pub(super) fn fill_triangles => fill_triangles_in(frame: &UnitInputs, curve: &mut Curve, unit: &Unit, positions: &mut [[f32; 3]], normals: &mut [[f32; 3]])
}

simd_dispatch! {
    pub(super) fn fill_lines => fill_lines_in(frame: &UnitInputs, curve: &mut Curve, unit: &Unit, positions: &mut [[f32; 3]])
}

#[inline(always)]
pub(super) fn fill_triangles_in(
    frame: &UnitInputs,
    curve: &mut Curve,
    unit: &Unit,
    positions: &mut [[f32; 3]],
    normals: &mut [[f32; 3]],
) {
    frame.fill_triangles(curve, unit, positions, normals)
}

#[inline(always)]
pub(super) fn fill_lines_in(
    frame: &UnitInputs,
    curve: &mut Curve,
    unit: &Unit,
    positions: &mut [[f32; 3]],
) {
    frame.fill_lines(curve, unit, positions)
}
