//! Weave edits: a new draft, or a region of the old one.

use twill_sim::Draft;

use super::{Applied, outcome};
use crate::api::{ApiError, ApiResult, WeaveEdit};
use crate::session::Session;
use twill_proto::v1 as pb;

impl Session {
    /// A draft within `limits.max_draft_cells` (every `Welcome` carries each
    /// fabric's repeat, a byte a cell).
    pub(super) fn check_draft(&self, draft: &Draft, field: &str) -> ApiResult<()> {
        let cells = (draft.ends() * draft.picks()) as u64;
        let max = self.ctx.config.limits.max_draft_cells;
        if cells > max {
            return Err(ApiError::new(
                pb::ErrorCode::LimitExceeded,
                field,
                format!(
                    "a {}×{} weave repeat has {cells} cells, over the limit of {max} (limits.max_draft_cells)",
                    draft.ends(),
                    draft.picks()
                ),
            ));
        }
        Ok(())
    }

    pub(super) fn edit_weave(&mut self, fabric: u32, edit: WeaveEdit) -> Applied {
        let f = self.fabric(fabric, "edit_weave.fabric_id")?;
        let old = f.solver.spec().draft.clone();
        let draft = match edit {
            WeaveEdit::Replace {
                mut draft,
                keep_colours,
                ..
            } => {
                if keep_colours {
                    draft.warp_colours = old.warp_colours.clone();
                    draft.weft_colours = old.weft_colours.clone();
                }
                draft
            }
            WeaveEdit::Region {
                s0,
                t0,
                width,
                height,
                warp_up,
            } => edit_region(&old, f.solver.spec(), s0, t0, width, height, &warp_up)?,
        };
        self.check_draft(&draft, "edit_weave")?;
        let f = self.fabric(fabric, "edit_weave.fabric_id")?;
        f.solver.set_draft(draft)?;
        f.topology += 1;
        outcome(pb::Outcome {
            fabric_id: fabric,
            fabric: Some(f.info()),
            ..Default::default()
        })
    }
}

/// The draft after a region edit (see `DraftRegion` in the proto).
fn edit_region(
    old: &Draft,
    spec: &twill_sim::FabricSpec,
    s0: u32,
    t0: u32,
    width: u32,
    height: u32,
    warp_up: &[u8],
) -> ApiResult<Draft> {
    let (s0, t0, w, h) = (s0 as usize, t0 as usize, width as usize, height as usize);
    let mut draft = if s0 + w <= old.ends() && t0 + h <= old.picks() {
        old.clone()
    } else {
        let (m, n) = (spec.warp_count, spec.weft_count);
        if s0 + w > m || t0 + h > n {
            return Err(ApiError::range(
                "edit_weave.region",
                format!("region {w}×{h} at ({s0},{t0}) is outside the {m}×{n} fabric"),
            ));
        }
        let mut bits = Vec::with_capacity(m * n);
        for t in 0..n {
            for s in 0..m {
                bits.push(u8::from(old.get(s as i64, t as i64)));
            }
        }
        let mut d = Draft::custom(m, n, &bits)?;
        d.warp_colours = (0..m).map(|s| old.warp_colour(s)).collect();
        d.weft_colours = (0..n).map(|t| old.weft_colour(t)).collect();
        d
    };
    for j in 0..h {
        for i in 0..w {
            draft.set((s0 + i) as i64, (t0 + j) as i64, warp_up[j * w + i] != 0);
        }
    }
    Ok(draft)
}
