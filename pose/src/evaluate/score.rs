//! `latentfusion metrics`: the errors of a BOP results file against a dataset's ground truth. Each
//! ground-truth instance of a query frame of an object that has at least one result is a target;
//! its error is that of the estimate of the same (scene, image, object) with the smallest ADD (so
//! several instances and several estimates match greedily by score, as bop_toolkit does); a target
//! without an estimate counts as a miss (infinite errors).

use std::collections::{BTreeMap, BTreeSet};

use latentfusion_core::Rigid;

use super::EvaluateError;
use crate::metrics::{BopResult, EvalObject, FrameErrors, MetricsReport, summarize, symmetry_transforms};
use crate::readers::{FrameRef, PoseDataset, Role};

/// Scores `results` (poses in metres as [`BopResult::pose_m`] gives them) against `dataset`.
pub fn score_results(dataset: &dyn PoseDataset, results: &[BopResult]) -> Result<MetricsReport, EvaluateError> {
    let objects: BTreeSet<u32> = results.iter().map(|r| r.obj_id).collect();
    let mut frames = Vec::new();
    for obj_id in objects {
        let model = dataset.model(obj_id)?;
        let symmetries = symmetry_transforms(&model.symmetries_discrete, &model.symmetries_continuous);
        let name = obj_id.to_string();
        let object =
            EvalObject { obj_id: &name, points: &model.points, diameter_m: model.diameter, symmetries: &symmetries };
        let mut estimates: BTreeMap<(u32, u32), Vec<&BopResult>> = BTreeMap::new();
        for r in results.iter().filter(|r| r.obj_id == obj_id) {
            estimates.entry((r.scene_id, r.im_id)).or_default().push(r);
        }
        for list in estimates.values_mut() {
            list.sort_by(|a, b| b.score.total_cmp(&a.score));
        }
        let mut by_image: BTreeMap<(u32, u32), Vec<FrameRef>> = BTreeMap::new();
        for f in dataset.frames(obj_id, Role::Query)? {
            by_image.entry((f.scene_id, f.im_id)).or_default().push(f);
        }
        for (image, targets) in by_image {
            frames.extend(match_image(&object, &targets, estimates.get(&image).map_or(&[][..], Vec::as_slice)));
        }
    }
    Ok(summarize(&frames))
}

/// Greedy matching in one image: estimates by descending score, each to the unmatched target with
/// the smallest ADD; unmatched targets are misses.
fn match_image(object: &EvalObject, targets: &[FrameRef], estimates: &[&BopResult]) -> Vec<FrameErrors> {
    let mut matched: Vec<Option<FrameErrors>> = vec![None; targets.len()];
    for estimate in estimates {
        let pose = estimate.pose_m();
        let best = (0..targets.len())
            .filter(|&i| matched[i].is_none())
            .map(|i| (i, errors(object, &targets[i], &pose)))
            .min_by(|a, b| a.1.add_m.total_cmp(&b.1.add_m));
        if let Some((i, e)) = best {
            matched[i] = Some(e);
        }
    }
    matched.into_iter().map(|m| m.unwrap_or_else(|| FrameErrors::miss(object))).collect()
}

fn errors(object: &EvalObject, target: &FrameRef, pose: &Rigid) -> FrameErrors {
    FrameErrors::new(object, &target.camera.intrinsics, &target.camera.camera_from_object, pose)
}
