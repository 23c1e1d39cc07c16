//! Level of detail: patches of weave points and the scale each gets from its distance to the eye, within a vertex budget.

use glam::Vec3;

use super::*;

/// Level-of-detail settings (docs/model.md, "Level of detail").
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Lod {
    /// Patch side in weave points. Default 16.
    pub patch: usize,
    /// Below this `d = distance / mean spacing` a patch shows fibers. Default 40.
    pub d_micro: f32,
    /// Below this it shows yarns, above it panel quads. Default 400.
    pub d_meso: f32,
    /// Most vertices a frame may have; the farthest patches are coarsened
    /// first until it fits. `None`: no limit.
    pub vertex_budget: Option<usize>,
}

impl Default for Lod {
    fn default() -> Self {
        Lod {
            patch: 16,
            d_micro: 40.0,
            d_meso: 400.0,
            vertex_budget: None,
        }
    }
}

/// One patch and the scale chosen for it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Patch {
    pub region: Region,
    pub scale: Scale,
    /// `d` of its nearest particle.
    pub distance: f32,
}

/// Vertices a patch produces at a scale (exact for untorn patches, an upper
/// bound otherwise), for the budget.
pub fn patch_vertices(
    region: Region,
    m: usize,
    n: usize,
    scale: Scale,
    options: &Options,
) -> usize {
    let (w, h) = (region.s1 - region.s0, region.t1 - region.t0);
    // Links starting in the patch along each direction.
    let weft_links = (region.s1.min(m - 1) - region.s0) * h;
    let warp_links = (region.t1.min(n - 1) - region.t0) * w;
    let runs = h + w;
    match scale {
        Scale::Panel => ((region.s1 + 1).min(m) - region.s0) * ((region.t1 + 1).min(n) - region.t0),
        Scale::Yarn => {
            let ring = match options.yarn_style {
                YarnStyle::Tube => options.tube_sides,
                YarnStyle::Ribbon { .. } => 2,
            };
            ((weft_links + warp_links) * options.yarn_samples_per_link + runs) * ring
        }
        Scale::Fiber => {
            ((weft_links + warp_links) * options.fiber_samples_per_link + runs) * options.fibers
        }
    }
}

/// Choose a scale per patch from the eye position: `d = |p − eye| / l`
/// with `l` the mean rest spacing, `p` the patch's nearest particle.
pub fn choose(fabric: &FabricView, eye: Vec3, lod: &Lod, options: &Options) -> Vec<Patch> {
    let (m, n) = (fabric.m(), fabric.n());
    let size = lod.patch.max(1);
    let l = 0.5 * (fabric.spacing_m.0 + fabric.spacing_m.1);
    let mut patches = Vec::new();
    for t0 in (0..n).step_by(size) {
        for s0 in (0..m).step_by(size) {
            let region = Region {
                s0,
                s1: (s0 + size).min(m),
                t0,
                t1: (t0 + size).min(n),
            };
            let mut nearest = f32::INFINITY;
            for t in region.t0..region.t1 {
                for s in region.s0..region.s1 {
                    nearest = nearest.min(fabric.particles.point(s, t).distance(eye));
                }
            }
            let distance = nearest / l;
            let scale = if distance < lod.d_micro {
                Scale::Fiber
            } else if distance < lod.d_meso {
                Scale::Yarn
            } else {
                Scale::Panel
            };
            patches.push(Patch {
                region,
                scale,
                distance,
            });
        }
    }
    if let Some(budget) = lod.vertex_budget {
        let cost = |p: &Patch| patch_vertices(p.region, m, n, p.scale, options);
        let mut total: usize = patches.iter().map(cost).sum();
        // Coarsen the farthest refined patch, one step at a time.
        let mut order: Vec<usize> = (0..patches.len()).collect();
        order.sort_by(|&a, &b| {
            patches[b]
                .distance
                .total_cmp(&patches[a].distance)
                .then(a.cmp(&b))
        });
        'coarsen: while total > budget {
            for &i in &order {
                let coarser = match patches[i].scale {
                    Scale::Fiber => Scale::Yarn,
                    Scale::Yarn => Scale::Panel,
                    Scale::Panel => continue,
                };
                total -= cost(&patches[i]);
                patches[i].scale = coarser;
                total += cost(&patches[i]);
                continue 'coarsen;
            }
            break; // everything is panel quads already
        }
    }
    patches
}
