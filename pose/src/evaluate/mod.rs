//! `latentfusion evaluate`: for every object of a dataset, a latent object from its reference views,
//! a pose estimate for each query, the errors against the ground truth, and the report: BOP
//! `results.csv`, `metrics.json` (per object and mean), `objects.md` (a table), `curves.png`
//! (accuracy-threshold curves) and pose overlays of the first queries.

mod curves;
mod score;
mod table;

use std::path::{Path, PathBuf};

use burn::tensor::Device;
use image::RgbImage;
use latentfusion_core::Rigid;
use latentfusion_core::fsutil::write_atomic;
use latentfusion_core::view::View;
use latentfusion_trainer::config::LatentFusionConfig;
use latentfusion_trainer::eval::{farthest_point_sampling, write_png};
use latentfusion_trainer::latentfusion::LatentFusion;

use crate::coarse::bank;
use crate::config::PoseConfig;
use crate::estimate::{EstimateError, estimate};
use crate::latent::{LatentError, LatentObject, NetworkRenderer};
use crate::metrics::{
    BopResult, EvalObject, FrameErrors, MetricsReport, ResultsError, summarize, symmetry_transforms, write_results,
};
use crate::overlay::draw_outline;
use crate::query::Query;
use crate::readers::{FrameRef, PoseDataset, ReaderError, Role};

pub use curves::accuracy_curves;
pub use score::score_results;
pub use table::objects_table;

/// What to evaluate and how.
#[derive(Clone, Debug)]
pub struct EvaluateOptions {
    /// The search settings (`ref_views` reference views per object).
    pub config: PoseConfig,
    /// Object scale = 1 (the project's shards are in object units already) instead of 1/diameter.
    pub unit_scale: bool,
    /// At most this many queries per object, evenly spaced over its query frames.
    pub queries: Option<usize>,
    /// Only these object ids (all when empty).
    pub objects: Vec<u32>,
    /// Pose overlays written per object (the first queries).
    pub overlays: usize,
    /// The dataset's name in the title of `curves.png`.
    pub dataset_name: String,
}

/// Why an evaluation stopped.
#[derive(Debug, thiserror::Error)]
pub enum EvaluateError {
    /// The dataset could not be read.
    #[error(transparent)]
    Reader(#[from] ReaderError),
    /// A latent object could not be built.
    #[error(transparent)]
    Latent(#[from] LatentError),
    /// A query could not be searched.
    #[error("object {obj_id}, image {im_id}: {source}")]
    Search {
        /// The object.
        obj_id: u32,
        /// The image.
        im_id: u32,
        /// Why.
        source: EstimateError,
    },
    /// An output could not be written.
    #[error(transparent)]
    Results(#[from] ResultsError),
    /// An output could not be written.
    #[error("{path}: {reason}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The dataset has no object to evaluate.
    #[error("no object to evaluate (objects {0:?})")]
    NoObjects(Vec<u32>),
}

/// Evaluates `model` (configured by `model_config`) on `dataset` and writes the report into `out`.
/// `progress` is called after each query with (done, total) of the current object.
pub fn evaluate(
    dataset: &dyn PoseDataset,
    model: &LatentFusion,
    model_config: &LatentFusionConfig,
    options: &EvaluateOptions,
    out: &Path,
    progress: &dyn Fn(u32, usize, usize),
) -> Result<MetricsReport, EvaluateError> {
    let ids: Vec<u32> = dataset
        .object_ids()
        .into_iter()
        .filter(|id| options.objects.is_empty() || options.objects.contains(id))
        .collect();
    if ids.is_empty() {
        return Err(EvaluateError::NoObjects(options.objects.clone()));
    }
    std::fs::create_dir_all(out.join("overlays")).map_err(|e| write_error(out, e))?;
    let (mut frames, mut results) = (Vec::new(), Vec::new());
    for obj_id in ids {
        let outcome = evaluate_object(dataset, model, model_config, options, obj_id, out, progress)?;
        frames.extend(outcome.0);
        results.extend(outcome.1);
    }
    let report = summarize(&frames);
    write_results(&out.join("results.csv"), &results)?;
    write_json(&out.join("metrics.json"), &report)?;
    write_json(&out.join("frames.json"), &frames)?;
    write_atomic(&out.join("objects.md"), objects_table(&report).as_bytes()).map_err(|e| write_error(out, e))?;
    save_png(&out.join("curves.png"), &accuracy_curves(&frames, &options.dataset_name))?;
    Ok(report)
}

/// One object: its latent object, then every query.
fn evaluate_object(
    dataset: &dyn PoseDataset,
    model: &LatentFusion,
    model_config: &LatentFusionConfig,
    options: &EvaluateOptions,
    obj_id: u32,
    out: &Path,
    progress: &dyn Fn(u32, usize, usize),
) -> Result<(Vec<FrameErrors>, Vec<BopResult>), EvaluateError> {
    let device = Device::flex();
    let object_model = dataset.model(obj_id)?;
    let scale = if options.unit_scale { 1.0 } else { (1.0 / object_model.diameter) as f32 };
    let (references, queries) = split_frames(dataset, obj_id, options)?;
    let views = references.iter().map(|f| dataset.load(f)).collect::<Result<Vec<View>, _>>()?;
    let mut latent = LatentObject::build(model, model_config, &views, views.len(), scale, &device)?;
    let renderer = NetworkRenderer::new(model.clone(), model_config, &latent, &device)?;
    if options.config.coarse.template_bank {
        let start = std::time::Instant::now();
        latent.render_bank(&renderer, bank::DEFAULT_VIEWS);
        tracing::info!(obj_id, seconds = start.elapsed().as_secs_f64(), "template bank rendered (once per object)");
    }
    let symmetries = symmetry_transforms(&object_model.symmetries_discrete, &object_model.symmetries_continuous);
    let name = obj_id.to_string();
    let eval_object = EvalObject {
        obj_id: &name,
        points: &object_model.points,
        diameter_m: object_model.diameter,
        symmetries: &symmetries,
    };
    let (mut frames, mut results) = (Vec::new(), Vec::new());
    for (i, frame) in queries.iter().enumerate() {
        let view = dataset.load(frame)?;
        let query = to_query(&view, scale);
        let found = estimate(&renderer, &latent, &query, &options.config).map_err(|source| EvaluateError::Search {
            obj_id,
            im_id: frame.im_id,
            source,
        })?;
        let pose = unscaled(&found.pose, scale);
        frames.push(FrameErrors::new(&eval_object, &frame.camera.intrinsics, &frame.camera.camera_from_object, &pose));
        results.push(BopResult::from_pose_m(frame.scene_id, frame.im_id, obj_id, found.score(), &pose, found.seconds));
        if i < options.overlays {
            let image = draw_outline(&view.color, &query.intrinsics, &renderer, &found.pose);
            save_png(
                &out.join("overlays").join(format!("{obj_id:06}_{:06}_{:06}.png", frame.scene_id, frame.im_id)),
                &image,
            )?;
        }
        progress(obj_id, i + 1, queries.len());
    }
    Ok((frames, results))
}

/// (references, queries): shards give every view for both roles, so their references are the
/// farthest-point sample and their queries the other views.
fn split_frames(
    dataset: &dyn PoseDataset,
    obj_id: u32,
    options: &EvaluateOptions,
) -> Result<(Vec<FrameRef>, Vec<FrameRef>), EvaluateError> {
    let all_refs = dataset.frames(obj_id, Role::Reference)?;
    let positions: Vec<_> = all_refs.iter().map(|f| f.camera.camera_from_object.inverse().translation).collect();
    let chosen = farthest_point_sampling(&positions, options.config.ref_views);
    let references: Vec<FrameRef> = chosen.iter().map(|&i| all_refs[i].clone()).collect();
    let queries: Vec<FrameRef> =
        dataset.frames(obj_id, Role::Query)?.into_iter().filter(|q| !references.contains(q)).collect();
    Ok((references, evenly_spaced(queries, options.queries)))
}

/// At most `limit` items, evenly spaced (all when `None`).
fn evenly_spaced<T: Clone>(items: Vec<T>, limit: Option<usize>) -> Vec<T> {
    match limit {
        Some(n) if n < items.len() => (0..n).map(|i| items[i * items.len() / n].clone()).collect(),
        _ => items,
    }
}

/// A loaded view as a query in object units.
pub fn to_query(view: &View, scale: f32) -> Query {
    let mut depth = view.depth.clone();
    depth.pixels_mut().for_each(|p| p.0[0] *= scale);
    Query { intrinsics: view.camera.intrinsics, color: view.color.clone(), depth, mask: view.mask.clone() }
}

/// An object-unit pose back in the dataset's units.
pub fn unscaled(pose: &Rigid, scale: f32) -> Rigid {
    Rigid { translation: pose.translation / scale, ..*pose }
}

fn write_error(path: &Path, e: impl std::fmt::Display) -> EvaluateError {
    EvaluateError::Write { path: path.into(), reason: e.to_string() }
}

fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), EvaluateError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| write_error(path, e))?;
    write_atomic(path, text.as_bytes()).map_err(|e| write_error(path, e))
}

/// Writes a PNG atomically.
pub fn save_png(path: &Path, image: &RgbImage) -> Result<(), EvaluateError> {
    write_png(image, path).map_err(|e| write_error(path, e))
}
