//! The two connectivity matrices of the seed: `Cw` for weft links
//! `w(s,t)`–`w(s+1,t)` and `Cr` for warp links `r(s,t)`–`r(s,t+1)`.

use serde::{Deserialize, Serialize};

use crate::error::{CommandError, CommandResult};

/// A link's yarn direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum LinkDir {
    /// Along a weft yarn: `(s,t)`–`(s+1,t)`, matrix `Cw`, `(m−1)×n`.
    Weft = 0,
    /// Along a warp yarn: `(s,t)`–`(s,t+1)`, matrix `Cr`, `m×(n−1)`.
    Warp = 1,
    /// A garment's stitch ([`crate::garment`]), `s` its number, `t` 0.
    Seam = 2,
}

/// One stretch link, named by its direction and its lower weave point.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct LinkId {
    pub dir: LinkDir,
    pub s: u32,
    pub t: u32,
}

impl LinkId {
    pub fn weft(s: usize, t: usize) -> LinkId {
        LinkId {
            dir: LinkDir::Weft,
            s: s as u32,
            t: t as u32,
        }
    }

    pub fn warp(s: usize, t: usize) -> LinkId {
        LinkId {
            dir: LinkDir::Warp,
            s: s as u32,
            t: t as u32,
        }
    }

    pub fn seam(k: usize) -> LinkId {
        LinkId {
            dir: LinkDir::Seam,
            s: k as u32,
            t: 0,
        }
    }
}

impl std::fmt::Display for LinkId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}({},{})", self.dir, self.s, self.t)
    }
}

/// Both matrices, stored `m×n` each (the last column of `Cw` and the last row
/// of `Cr` are unused and always 0), and a garment's stitches: the weave
/// points each joins (row-major) and whether it holds.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Connectivity {
    m: usize,
    n: usize,
    weft: Vec<u8>,
    warp: Vec<u8>,
    seam_ends: Vec<[u32; 2]>,
    seam: Vec<u8>,
}

impl Connectivity {
    /// Everything connected.
    pub fn new(m: usize, n: usize) -> Connectivity {
        let mut c = Connectivity {
            m,
            n,
            weft: vec![0; m * n],
            warp: vec![0; m * n],
            seam_ends: Vec::new(),
            seam: Vec::new(),
        };
        for t in 0..n {
            for s in 0..m {
                c.weft[t * m + s] = u8::from(s + 1 < m);
                c.warp[t * m + s] = u8::from(t + 1 < n);
            }
        }
        c
    }

    /// Everything connected, with these stitches ([`crate::Garment::stitches`]).
    pub fn with_seams(m: usize, n: usize, stitches: Vec<[u32; 2]>) -> Connectivity {
        Connectivity {
            seam: vec![1; stitches.len()],
            seam_ends: stitches,
            ..Connectivity::new(m, n)
        }
    }

    /// Matrices of `m×n` without stitches, as snapshots made before
    /// garments hold them.
    pub fn from_matrices(m: usize, n: usize, weft: Vec<u8>, warp: Vec<u8>) -> Connectivity {
        Connectivity {
            m,
            n,
            weft,
            warp,
            seam_ends: Vec::new(),
            seam: Vec::new(),
        }
    }

    pub fn size(&self) -> (usize, usize) {
        (self.m, self.n)
    }

    /// Number of stitches (seam links).
    pub fn seam_count(&self) -> usize {
        self.seam.len()
    }

    /// Stitch `k` holds; false past the last.
    #[inline]
    pub fn seam(&self, k: usize) -> bool {
        self.seam.get(k).is_some_and(|&c| c != 0)
    }

    /// The weave points (row-major) stitch `k` joins.
    pub fn seam_ends(&self) -> &[[u32; 2]] {
        &self.seam_ends
    }

    /// The two weave points a link joins (it must be [`Self::contains`]ed).
    pub fn ends(&self, link: LinkId) -> ((usize, usize), (usize, usize)) {
        let (s, t) = (link.s as usize, link.t as usize);
        let at = |i: u32| (i as usize % self.m, i as usize / self.m);
        match link.dir {
            LinkDir::Weft => ((s, t), (s + 1, t)),
            LinkDir::Warp => ((s, t), (s, t + 1)),
            LinkDir::Seam => {
                let [a, b] = self.seam_ends[s];
                (at(a), at(b))
            }
        }
    }

    /// `cw(s,t)`; false outside the matrix.
    #[inline]
    pub fn weft(&self, s: usize, t: usize) -> bool {
        s + 1 < self.m && t < self.n && self.weft[t * self.m + s] != 0
    }

    /// `cr(s,t)`; false outside the matrix.
    #[inline]
    pub fn warp(&self, s: usize, t: usize) -> bool {
        s < self.m && t + 1 < self.n && self.warp[t * self.m + s] != 0
    }

    pub fn get(&self, link: LinkId) -> bool {
        match link.dir {
            LinkDir::Weft => self.weft(link.s as usize, link.t as usize),
            LinkDir::Warp => self.warp(link.s as usize, link.t as usize),
            LinkDir::Seam => link.t == 0 && self.seam(link.s as usize),
        }
    }

    /// Does the link exist in a fabric of this size (torn or not)?
    pub fn contains(&self, link: LinkId) -> bool {
        let (s, t) = (link.s as usize, link.t as usize);
        match link.dir {
            LinkDir::Weft => s + 1 < self.m && t < self.n,
            LinkDir::Warp => s < self.m && t + 1 < self.n,
            LinkDir::Seam => s < self.seam.len() && t == 0,
        }
    }

    pub fn check(&self, link: LinkId) -> CommandResult<()> {
        if self.contains(link) {
            Ok(())
        } else {
            Err(CommandError::LinkOutOfRange {
                link: link.to_string(),
            })
        }
    }

    /// Set a link; returns whether it changed.
    pub fn set(&mut self, link: LinkId, connected: bool) -> bool {
        if !self.contains(link) {
            return false;
        }
        let i = link.t as usize * self.m + link.s as usize;
        let cell = match link.dir {
            LinkDir::Weft => &mut self.weft[i],
            LinkDir::Warp => &mut self.warp[i],
            LinkDir::Seam => &mut self.seam[link.s as usize],
        };
        let old = *cell != 0;
        *cell = u8::from(connected);
        old != connected
    }

    /// A cell `(s,t)`–`(s+1,t+1)` is intact while all four of its stretch
    /// links are: its shear springs and its share of the wind need the whole cell.
    #[inline]
    pub fn cell_intact(&self, s: usize, t: usize) -> bool {
        self.weft(s, t) && self.weft(s, t + 1) && self.warp(s, t) && self.warp(s + 1, t)
    }

    /// Every torn link, weft first, each in row-major order, then the torn
    /// stitches.
    pub fn broken(&self) -> Vec<LinkId> {
        let mut out = Vec::new();
        for t in 0..self.n {
            for s in 0..self.m.saturating_sub(1) {
                if !self.weft(s, t) {
                    out.push(LinkId::weft(s, t));
                }
            }
        }
        for t in 0..self.n.saturating_sub(1) {
            for s in 0..self.m {
                if !self.warp(s, t) {
                    out.push(LinkId::warp(s, t));
                }
            }
        }
        out.extend(
            (0..self.seam.len())
                .filter(|&k| !self.seam(k))
                .map(LinkId::seam),
        );
        out
    }

    /// Connected components of weave points joined by intact links and
    /// stitches, as a
    /// label per point (row-major), labels numbered from 0 in order of first
    /// appearance. A pair's two particles always share a component (the
    /// interlace never tears).
    pub fn components(&self) -> (Vec<u32>, usize) {
        let (m, n) = (self.m, self.n);
        let mut label = vec![u32::MAX; m * n];
        let mut count = 0u32;
        let mut stack = Vec::new();
        // Each point's holding stitches' other ends.
        let mut sewn: Vec<Vec<usize>> = Vec::new();
        if !self.seam.is_empty() {
            sewn = vec![Vec::new(); m * n];
            for (k, &[a, b]) in self.seam_ends.iter().enumerate() {
                if self.seam(k) {
                    sewn[a as usize].push(b as usize);
                    sewn[b as usize].push(a as usize);
                }
            }
        }
        for start in 0..m * n {
            if label[start] != u32::MAX {
                continue;
            }
            label[start] = count;
            stack.push(start);
            while let Some(i) = stack.pop() {
                let (s, t) = (i % m, i / m);
                let mut visit = |j: usize| {
                    if label[j] == u32::MAX {
                        label[j] = count;
                        stack.push(j);
                    }
                };
                if self.weft(s, t) {
                    visit(i + 1);
                }
                if s > 0 && self.weft(s - 1, t) {
                    visit(i - 1);
                }
                if self.warp(s, t) {
                    visit(i + m);
                }
                if t > 0 && self.warp(s, t - 1) {
                    visit(i - m);
                }
                for &j in sewn.get(i).into_iter().flatten() {
                    visit(j);
                }
            }
            count += 1;
        }
        (label, count as usize)
    }
}

/// Most (pins × weave points) for which nearest pins are found by brute
/// force on an untorn fabric (a few milliseconds); beyond, and on torn
/// fabrics, by Dijkstra.
const BRUTE_FORCE_LIMIT: usize = 1 << 26;

/// Tethers per weave point: to its nearest pins through the fabric.
pub const TETHERS_PER_POINT: usize = 2;

/// Geodesic tethers (long-range attachments, Kim, Chentanez & Müller 2012;
/// NvCloth's "tethers"): every weave point is tied to its
/// [`TETHERS_PER_POINT`] nearest pins *through the intact fabric*, with its
/// rest distance to each. Local strain limiting cannot hold a long hanging
/// chain (a correction crawls a link per iteration, so a uniform stretch
/// only diffuses away from the pinned end); a tether bounds each point's
/// distance from its pins directly, so a curtain hangs without stretching,
/// and a torn-off piece, with no path to any pin, is free to fall. Several
/// pins, not one: a fabric hung by two corners must feel both, or each half
/// swings below its own corner and pulls the middle apart; and the nearest
/// ones, not a spread-out sample: a long tether at 8 % stretch lets a point
/// sag far sideways of it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tethers {
    /// Per weave point (row-major), per slot: pin index or `u32::MAX`.
    pub anchor: Vec<[u32; TETHERS_PER_POINT]>,
    /// Per weave point, per slot: rest distance along the fabric, m.
    pub length: Vec<[f32; TETHERS_PER_POINT]>,
}

impl Tethers {
    /// Tethers to the given pinned points (in the caller's pin order), by a
    /// k-nearest-sources Dijkstra over intact stretch links, diagonals of
    /// intact cells and "knight" moves (±1,±2)/(±2,±1) across two intact
    /// cells. That 16-neighbour metric overestimates straight rest distances
    /// by at most ~2.7 % (8 neighbours would be 8 %), which only loosens
    /// tethers. Where the fabric is untorn the geodesic *is* the straight
    /// rest distance, and that is used instead.
    pub fn compute(conn: &Connectivity, spacing: (f32, f32), pins: &[(usize, usize)]) -> Tethers {
        let (m, n) = conn.size();
        if conn.broken().is_empty() && pins.len() * m * n <= BRUTE_FORCE_LIMIT {
            return Tethers::straight(m, n, spacing, pins);
        }
        Tethers::geodesic(conn, spacing, pins)
    }

    /// Untorn fabric: the nearest pins by straight rest distance, which is
    /// the geodesic there.
    fn straight(m: usize, n: usize, (ls, lt): (f32, f32), pins: &[(usize, usize)]) -> Tethers {
        const K: usize = TETHERS_PER_POINT;
        let at = |s: usize, t: usize| glam::Vec2::new(s as f32 * ls, t as f32 * lt);
        let pins_rest: Vec<glam::Vec2> = pins.iter().map(|&(s, t)| at(s, t)).collect();
        let mut tethers = Tethers {
            anchor: vec![[u32::MAX; K]; m * n],
            length: vec![[f32::INFINITY; K]; m * n],
        };
        for (i, (anchor, length)) in tethers
            .anchor
            .iter_mut()
            .zip(&mut tethers.length)
            .enumerate()
        {
            let here = at(i % m, i / m);
            for (pin, p) in pins_rest.iter().enumerate() {
                let d = here.distance(*p);
                // Insertion into the sorted K best; ties keep the earlier pin.
                if d < length[K - 1] {
                    let mut k = K - 1;
                    while k > 0 && length[k - 1] > d {
                        length[k] = length[k - 1];
                        anchor[k] = anchor[k - 1];
                        k -= 1;
                    }
                    length[k] = d;
                    anchor[k] = pin as u32;
                }
            }
        }
        tethers
    }

    fn geodesic(conn: &Connectivity, spacing: (f32, f32), pins: &[(usize, usize)]) -> Tethers {
        use std::cmp::Reverse;
        use std::collections::BinaryHeap;
        const K: usize = TETHERS_PER_POINT;
        let (m, n) = conn.size();
        let (ls, lt) = spacing;
        let mut tethers = Tethers {
            anchor: vec![[u32::MAX; K]; m * n],
            length: vec![[f32::INFINITY; K]; m * n],
        };
        let mut settled = vec![0u8; m * n];
        // The K best tentative (distance, pin) per node, sorted.
        let mut tentative = vec![[(f32::INFINITY, u32::MAX); K]; m * n];
        // Non-negative f32s order like their bit patterns; ties break by node, then pin.
        let mut heap = BinaryHeap::new();
        for (pin, &(s, t)) in pins.iter().enumerate() {
            if improves(&mut tentative[t * m + s], pin as u32, 0.0) {
                heap.push(Reverse((0u32, t * m + s, pin as u32)));
            }
        }
        let cell =
            |cs: isize, ct: isize| cs >= 0 && ct >= 0 && conn.cell_intact(cs as usize, ct as usize);
        while let Some(Reverse((bits, i, pin))) = heap.pop() {
            let k = settled[i] as usize;
            if k == K || tethers.anchor[i][..k].contains(&pin) {
                continue;
            }
            let d = f32::from_bits(bits);
            tethers.anchor[i][k] = pin;
            tethers.length[i][k] = d;
            settled[i] += 1;
            let (s, t) = ((i % m) as isize, (i / m) as isize);
            for (ds, dt) in [
                (1isize, 0isize),
                (-1, 0),
                (0, 1),
                (0, -1),
                (1, 1),
                (1, -1),
                (-1, 1),
                (-1, -1),
                (1, 2),
                (2, 1),
                (1, -2),
                (2, -1),
                (-1, 2),
                (-2, 1),
                (-1, -2),
                (-2, -1),
            ] {
                let (s2, t2) = (s + ds, t + dt);
                if s2 < 0 || t2 < 0 || s2 >= m as isize || t2 >= n as isize {
                    continue;
                }
                let (cs, ct) = (s.min(s2), t.min(t2));
                let ok = match (ds.abs(), dt.abs()) {
                    (1, 0) => conn.weft(cs as usize, t as usize),
                    (0, 1) => conn.warp(s as usize, ct as usize),
                    (1, 1) => cell(cs, ct),
                    (1, 2) => cell(cs, ct) && cell(cs, ct + 1),
                    _ => cell(cs, ct) && cell(cs + 1, ct),
                };
                let j = s2 as usize + t2 as usize * m;
                if ok && (settled[j] as usize) < K {
                    let w = ((ds as f32 * ls).powi(2) + (dt as f32 * lt).powi(2)).sqrt();
                    let nd = d + w;
                    // Push only what can still be among the node's K best:
                    // without this every pin's wave floods every node.
                    if improves(&mut tentative[j], pin, nd) {
                        heap.push(Reverse((nd.to_bits(), j, pin)));
                    }
                }
            }
        }
        tethers
    }
}

/// Offer `(d, pin)` to a node's sorted K best tentative distances; true if
/// it entered (as a new pin or a shorter distance for a pin already there).
fn improves(best: &mut [(f32, u32); TETHERS_PER_POINT], pin: u32, d: f32) -> bool {
    if let Some(k) = best.iter().position(|&(_, p)| p == pin) {
        if best[k].0 <= d {
            return false;
        }
        best[k].0 = d;
    } else if d < best[TETHERS_PER_POINT - 1].0 {
        best[TETHERS_PER_POINT - 1] = (d, pin);
    } else {
        return false;
    }
    best.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    const L: f32 = 1.0;

    #[test]
    fn geodesic_tethers_match_straight_distances_on_whole_cloth() {
        let conn = Connectivity::new(20, 15);
        let pins = [(0, 0), (19, 0), (7, 3)];
        let straight = Tethers::straight(20, 15, (L, L), &pins);
        let geodesic = Tethers::geodesic(&conn, (L, L), &pins);
        for i in 0..20 * 15 {
            for k in 0..TETHERS_PER_POINT {
                let (a, b) = (straight.length[i][k], geodesic.length[i][k]);
                // The 16-neighbour metric overestimates by at most ~2.7%.
                assert!(
                    b >= a - 1e-4 && b <= a * 1.03 + 1e-4,
                    "point {i} slot {k}: straight {a}, geodesic {b}"
                );
            }
        }
    }

    #[test]
    fn a_slit_lengthens_tethers_and_a_cut_off_piece_has_none() {
        // Pin the top edge; slit the warp links under columns 5..15 at row 4.
        let mut conn = Connectivity::new(20, 12);
        let pins: Vec<(usize, usize)> = (0..20).map(|s| (s, 0)).collect();
        for s in 5..15 {
            conn.set(LinkId::warp(s, 4), false);
        }
        let tethers = Tethers::compute(&conn, (L, L), &pins);
        // Below the middle of the slit, the way round is longer than straight up.
        let below = 6 * 20 + 10;
        assert!(
            tethers.length[below][0] > 6.0 + 3.0,
            "around the slit: {}",
            tethers.length[below][0]
        );
        // Above it, nothing changes.
        let above = 3 * 20 + 10;
        assert!((tethers.length[above][0] - 3.0).abs() < 1e-5);
        // Cut right across: the lower piece has no path to any pin.
        for s in 0..20 {
            conn.set(LinkId::warp(s, 4), false);
        }
        let tethers = Tethers::compute(&conn, (L, L), &pins);
        assert!(tethers.anchor[below].iter().all(|&a| a == u32::MAX));
        assert!(tethers.anchor[above][0] != u32::MAX);
    }
}
