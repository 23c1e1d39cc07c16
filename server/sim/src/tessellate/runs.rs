//! Yarn runs: the stretches of a yarn between torn links, and their colours.

use super::*;

/// The drawdown as an RGBA8 texture, one texel per weave point of an
/// `m`×`n` fabric (row-major, `t` rows), coloured by the yarn on top: what a
/// renderer samples with the panel mesh's UVs instead of vertex colours.
pub fn drawdown_texture(draft: &Draft, m: usize, n: usize) -> Vec<u8> {
    let mut texels = Vec::with_capacity(4 * m * n);
    for t in 0..n {
        for s in 0..m {
            let c = if draft.get(s as i64, t as i64) {
                draft.warp_colour(s)
            } else {
                draft.weft_colour(t)
            };
            texels.extend(rgba(c));
        }
    }
    texels
}

/// A yarn's particles over one unbroken run: along a weft yarn `t` (fixed
/// `t`, varying `s`) or a warp yarn `s`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Run {
    pub weft: bool,
    /// Yarn index (`t` for weft, `s` for warp).
    pub yarn: usize,
    /// First and last particle index along the yarn, inclusive.
    pub first: usize,
    pub last: usize,
}

/// The unbroken runs of every yarn whose links start inside `region` (a run
/// may end one particle past the region, so neighbouring patches join).
pub fn runs(fabric: &FabricView, region: Region) -> Vec<Run> {
    let (m, n, c) = (fabric.m(), fabric.n(), fabric.connectivity);
    let mut out = Vec::new();
    let mut collect = |weft: bool,
                       yarn: usize,
                       lo: usize,
                       hi: usize,
                       len: usize,
                       connected: &dyn Fn(usize) -> bool| {
        let mut start = None;
        for i in lo..hi.min(len - 1) {
            if connected(i) {
                start.get_or_insert(i);
            } else if let Some(first) = start.take() {
                out.push(Run {
                    weft,
                    yarn,
                    first,
                    last: i,
                });
            }
        }
        if let Some(first) = start {
            out.push(Run {
                weft,
                yarn,
                first,
                last: hi.min(len - 1),
            });
        }
    };
    for t in region.t0..region.t1 {
        collect(true, t, region.s0, region.s1, m, &|s| c.weft(s, t));
    }
    for s in region.s0..region.s1 {
        collect(false, s, region.t0, region.t1, n, &|t| c.warp(s, t));
    }
    out
}

pub(super) fn run_colour(fabric: &FabricView, run: &Run) -> [u8; 4] {
    rgba(if run.weft {
        fabric.draft.weft_colour(run.yarn)
    } else {
        fabric.draft.warp_colour(run.yarn)
    })
}
