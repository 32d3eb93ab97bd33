//! The coarse search from the template bank: the bank's best matches ([`super::matching`]) are
//! rendered and scored at their poses, and again at the translations their renders suggest when
//! `align_translation` is on.

use glam::Vec3;

use super::TemplateBank;
use crate::coarse::Candidate;
use crate::coarse::cem::{ScoreFn, Scored, ranked, score_sorted};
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
    let mut scored = score_sorted(score, matches.iter().map(|m| m.pose).collect());
    let mut ranking = ranked(Vec::new(), scored.iter().map(|s| s.candidate), size);
    if config.align_translation {
        scored = score_sorted(score, scored.iter().map(Scored::aligned_pose).collect());
        ranking = ranked(ranking, scored.iter().map(|s| s.candidate), size);
    }
    ranking
}
