//! The coarse search from the template bank: the bank's best matches ([`super::matching`]) are
//! rendered and scored at their poses, and again at the translations their renders suggest when
//! `align_translation` is on.

use glam::Vec3;

use super::TemplateBank;
use crate::coarse::Candidate;
use crate::coarse::cem::{ScoreFn, score_and_align};
use crate::coarse::config::CoarseConfig;
use crate::coarse::flips::SEPARATION;
use crate::query::Query;

/// The bank's `config.bank_candidates` best distinct matches of `query` (initial translation `t0`),
/// rendered and scored by `score`, best first; `size` of them are kept.
pub(crate) fn bank_search(
    score: ScoreFn,
    bank: &TemplateBank,
    query: &Query,
    t0: Vec3,
    config: &CoarseConfig,
    size: usize,
) -> Vec<Candidate> {
    let matches = bank.best_matches(query, t0, config.bank_rolls, config.bank_candidates, SEPARATION);
    tracing::debug!(matches = matches.len(), best = matches.first().map(|m| m.cost), "template bank");
    let poses = matches.iter().map(|m| m.pose).collect();
    score_and_align(score, poses, Vec::new(), (size, config.align_translation)).0
}
