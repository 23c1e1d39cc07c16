//! The CPU solver's side of a panel's outline (`crate::clip`): links to
//! the points outside it severed for good, and commands on those points
//! refused.

use super::*;

impl CpuSolver {
    /// Severs every link to a weave point outside the outline, for good.
    pub(super) fn clip_links(&mut self) {
        let dims = self.dims();
        for (i, _) in self.lattice.absent.iter().enumerate().filter(|(_, a)| **a) {
            let (s, t) = (i % dims.m, i / dims.m);
            let touching = [
                LinkId::weft(s, t),
                LinkId::warp(s, t),
                LinkId::weft(s.wrapping_sub(1), t),
                LinkId::warp(s, t.wrapping_sub(1)),
            ];
            for link in touching {
                self.conn.set(link, false);
            }
        }
    }

    /// Whether weave point `(s,t)` is outside the outline.
    pub(super) fn absent(&self, s: usize, t: usize) -> bool {
        let a = &self.lattice.absent;
        !a.is_empty() && a[t * self.dims().m + s]
    }

    /// Refuses weave point `(s,t)` where it is outside the outline.
    pub(super) fn present(&self, s: usize, t: usize) -> CommandResult<()> {
        if self.absent(s, t) {
            return Err(CommandError::Absent {
                what: format!("weave point ({s},{t})"),
                field: "s,t",
            });
        }
        Ok(())
    }

    /// Refuses mending `links` where one ends outside the outline.
    pub(super) fn mendable(&self, links: &[LinkId]) -> CommandResult<()> {
        for &link in links {
            self.conn.check(link)?;
            let (a, b) = self.conn.ends(link);
            if self.absent(a.0, a.1) || self.absent(b.0, b.1) {
                return Err(CommandError::Absent {
                    what: format!("link {link}"),
                    field: "links",
                });
            }
        }
        Ok(())
    }
}
