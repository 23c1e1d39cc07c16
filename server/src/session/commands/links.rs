//! Cut, tear and mend: the links of a fabric, and `LinkEdits` to everyone.

use twill_proto::v1 as pb;
use twill_sim::{Cut, LinkId};

use super::{Applied, outcome};
use crate::api::{ApiError, ApiResult, LinkIndices, encode, link_indices, links_from_indices};
use crate::session::Session;

impl Session {
    /// Cuts along a stroke: every link it crosses tears.
    pub(super) fn cut(&mut self, fabric: u32, cut: &Cut) -> Applied {
        let max_work = self.ctx.config.limits.max_cut_work;
        let f = self.fabric(fabric, "tear.fabric_id")?;
        let torn = f.solver.cut(&Cut {
            max_work: Some(max_work),
            ..cut.clone()
        })?;
        let links = link_indices(&torn, f.m());
        self.link_edits(fabric, self.tick + 1, &torn, &[], false);
        outcome(pb::Outcome {
            fabric_id: fabric,
            torn: Some(links),
            ..Default::default()
        })
    }

    /// Takes a cut's cost, every link of its fabric, from the session's
    /// budget; refused while the budget is spent.
    pub(in crate::session) fn spend_on_cut(&mut self, fabric: u32) -> ApiResult<()> {
        let Some(f) = self.fabrics.get(&fabric) else {
            return Ok(()); // refused by name when applied
        };
        let spec = f.solver.spec();
        let links = (2 * spec.warp_count * spec.weft_count) as f64;
        self.cut_budget.spend(links).map_err(|wait_s| {
            ApiError::new(
                pb::ErrorCode::RateLimited,
                "tear.cut",
                format!(
                    "cuts may visit {} links a second (limits.cut_links_per_second); this fabric has {links}: wait {wait_s:.2} s",
                    self.ctx.config.limits.cut_links_per_second
                ),
            )
        })
    }

    /// Tells every client that links of `fabric` changed at `tick`.
    pub(in crate::session) fn link_edits(
        &mut self,
        fabric: u32,
        tick: u64,
        torn: &[LinkId],
        mended: &[LinkId],
        reset: bool,
    ) {
        let Some(f) = self.fabrics.get_mut(&fabric) else {
            return;
        };
        f.topology += 1;
        let m = f.m();
        let edits = pb::LinkEdits {
            fabric_id: fabric,
            tick,
            torn: Some(link_indices(torn, m)),
            mended: Some(link_indices(mended, m)),
            reset,
        };
        self.broadcast(None, encode(pb::server_message::Body::LinkEdits(edits)));
    }

    /// Tears (`tear`) or mends links given by wire index; the links that
    /// changed go back in the outcome and to everyone as `LinkEdits`.
    pub(super) fn set_links(&mut self, fabric: u32, links: &LinkIndices, tear: bool) -> Applied {
        let field = if tear { "tear" } else { "mend" };
        let f = self.fabric(fabric, &format!("{field}.fabric_id"))?;
        let spec = f.solver.spec();
        let ids = links_from_indices(
            links,
            spec.warp_count,
            spec.weft_count,
            spec.garment.as_ref().map_or(0, |g| g.stitch_count()),
            &format!("{field}.links"),
        )?;
        let changed = if tear {
            f.solver.tear_links(&ids)?
        } else {
            f.solver.mend_links(&ids)?
        };
        let out = Some(link_indices(&changed, f.m()));
        let tick = self.tick + 1;
        if tear {
            self.link_edits(fabric, tick, &changed, &[], false);
            Ok(Some(pb::Outcome {
                fabric_id: fabric,
                torn: out,
                ..Default::default()
            }))
        } else {
            self.link_edits(fabric, tick, &[], &changed, false);
            Ok(Some(pb::Outcome {
                fabric_id: fabric,
                mended: out,
                ..Default::default()
            }))
        }
    }
}
