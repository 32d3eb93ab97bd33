//! The evaluation loop: per object, the reference views (farthest-point sampling), the network's
//! depth and mask at the other views, both baselines on the same views, the metrics, and a few
//! grid rows; then `report.json` and `predictions.png`.

use std::path::PathBuf;

use burn::tensor::{Device, Tensor};
use glam::Mat3;
use latentfusion_core::fsutil::create_dir_all;
use latentfusion_core::{Camera, Rigid};

use super::EvalError;
use super::baselines::{CropCamera, reproject, sphere};
use super::load::{EvalObject, ObjectSource, load_model};
use super::metrics::{DepthMask, Metrics, denormalize_depth, view_metrics};
use super::report::{Baselines, GridRow, ObjectReport, Report, predictions_grid, write_png};
use super::select::{farthest_point_sampling, nearest_in_rotation};
use crate::data::{CroppedView, NetView, ViewArrays};
use crate::latentfusion::LatentFusion;
use crate::train::worker_devices;
use crate::transform::CameraBatch;

/// Target views rendered per forward pass.
const RENDER_CHUNK: usize = 8;
/// Objects and target views per object shown in `predictions.png`.
const GRID_OBJECTS: usize = 4;
const GRID_VIEWS: usize = 3;

/// What to evaluate.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    /// Run directory, `.safetensors` or `.bpk` (see [`super::load_model`]).
    pub checkpoint: PathBuf,
    /// Overrides the model config found with the checkpoint.
    pub config: Option<PathBuf>,
    /// Shard folder of the (held-out) objects.
    pub data: PathBuf,
    /// Output folder for `report.json` and `predictions.png`.
    pub out: PathBuf,
    /// Reference views per object (N).
    pub ref_views: usize,
    /// Evaluate only the first this many objects.
    pub objects: Option<usize>,
}

/// Runs the evaluation and writes its outputs; returns the report.
pub fn eval_recon(options: &EvalOptions) -> Result<Report, EvalError> {
    if options.ref_views == 0 {
        return Err(EvalError::Options("--ref-views must be at least 1".into()));
    }
    if options.objects == Some(0) {
        return Err(EvalError::Options("--objects must be at least 1".into()));
    }
    // The output folder first: a file in its place fails now, not after the whole evaluation.
    create_dir_all(&options.out).map_err(|source| EvalError::Io { path: options.out.clone(), source })?;
    let source = ObjectSource::open(&options.data)?;
    if source.is_empty() {
        let reason = format!("no objects to evaluate in {} (its readable shards hold none)", options.data.display());
        return Err(EvalError::Options(reason));
    }
    let device = worker_devices(1, 0)?.swap_remove(0);
    let loaded = load_model(&options.checkpoint, options.config.as_deref(), &device)?;
    let count = options.objects.unwrap_or(usize::MAX).min(source.len());
    let (size, dist) = (loaded.config.image_size, loaded.config.camera_dist as f32);
    let (mut per_object, mut rows) = (Vec::with_capacity(count), Vec::new());
    for i in 0..count {
        let object = source.load(i, size as u32, dist)?;
        let (report, object_rows) =
            evaluate_object(&loaded.model, &object, options.ref_views, loaded.config.input_depth, &device)?;
        tracing::info!(key = %object.key, depth_l1 = report.model.depth_l1, mask_iou = report.model.mask_iou, "evaluated");
        per_object.push(report);
        if i < GRID_OBJECTS {
            rows.extend(object_rows.into_iter().take(GRID_VIEWS));
        }
    }
    let report = Report::new(per_object, options.ref_views, &loaded.weights, &options.data, source.skipped(), size);
    report.write(&options.out)?;
    write_png(&predictions_grid(&rows, size), &options.out.join("predictions.png"))?;
    Ok(report)
}

/// The metrics of one object (means over its target views) and a grid row per target view.
pub fn evaluate_object(
    model: &LatentFusion,
    object: &EvalObject,
    ref_views: usize,
    input_depth: bool,
    device: &Device,
) -> Result<(ObjectReport, Vec<GridRow>), EvalError> {
    let views = &object.views;
    if views.len() <= ref_views {
        let reason =
            format!("{} views, but {ref_views} reference views and at least one target are needed", views.len());
        return Err(EvalError::Object { shard: object.shard.clone(), key: object.key.clone(), reason });
    }
    let size = views[0].mask.width;
    let positions: Vec<_> = views.iter().map(|v| v.camera.camera_from_object.inverse().translation).collect();
    let refs = farthest_point_sampling(&positions, ref_views);
    let targets: Vec<&CroppedView> = (0..views.len()).filter(|v| !refs.contains(v)).map(|v| &views[v]).collect();
    let predicted = predict(
        model,
        &refs.iter().map(|&r| NetView::clean(&views[r])).collect::<Vec<_>>(),
        &targets,
        input_depth,
        device,
    )?;
    let ref_poses: Vec<Rigid> = refs.iter().map(|&r| views[r].camera.camera_from_object).collect();
    let camera = |v: &CroppedView| CropCamera::of(&v.camera, size as u32);
    let (mut model_m, mut sphere_m, mut nearest_m, mut rows, mut empty_views) = (vec![], vec![], vec![], vec![], 0);
    for (target, predicted) in targets.iter().zip(predicted) {
        let nearest = &views[refs[nearest_in_rotation(&target.camera.camera_from_object, &ref_poses).unwrap_or(0)]];
        let to = camera(target);
        let row = GridRow {
            reference: nearest.color.clone(),
            t_z: target.camera.camera_from_object.translation.z,
            diameter: object.diameter,
            truth: DepthMask::from_crop(target),
            predicted,
            sphere: sphere(&to, 0.5 * object.diameter),
            nearest_view: reproject(&DepthMask::from_crop(nearest), &camera(nearest), &to),
        };
        let scores = [&row.predicted, &row.sphere, &row.nearest_view]
            .map(|m| view_metrics(m, &row.truth, row.t_z, row.diameter));
        if let [Some(model), Some(sphere), Some(nearest)] = scores {
            model_m.push(model);
            sphere_m.push(sphere);
            nearest_m.push(nearest);
        } else {
            empty_views += 1; // an empty true mask: nothing to score
        }
        rows.push(row);
    }
    if model_m.is_empty() {
        let reason = format!("all {} target views have an empty true mask: nothing to score", targets.len());
        return Err(EvalError::Object { shard: object.shard.clone(), key: object.key.clone(), reason });
    }
    let report = ObjectReport {
        key: object.key.clone(),
        shard: object.shard.display().to_string(),
        diameter: object.diameter,
        reference_views: refs,
        target_views: targets.len(),
        empty_views,
        model: Metrics::mean(&model_m),
        baselines: Baselines { sphere: Metrics::mean(&sphere_m), nearest_view: Metrics::mean(&nearest_m) },
    };
    Ok((report, rows))
}

/// The network's depth (units) and mask (sigmoid > 0.5) at `targets`, from the latent object of
/// the clean reference views `refs` (no canonical rotation, no augmentation).
fn predict(
    model: &LatentFusion,
    refs: &[NetView],
    targets: &[&CroppedView],
    input_depth: bool,
    device: &Device,
) -> Result<Vec<DepthMask>, EvalError> {
    let size = targets.first().map_or(0, |v| v.mask.width);
    let input = ViewArrays::stack(&[refs], size, Mat3::IDENTITY).to_tensors(device);
    let depth = input_depth.then(|| input.depth.clone());
    let latent = model.encode(input.color, input.mask, depth, &input.camera); // [1, C, N, N, N]
    let mut out = Vec::with_capacity(targets.len());
    for chunk in targets.chunks(RENDER_CHUNK) {
        let cameras: Vec<Camera> =
            chunk.iter().map(|v| Camera::new(v.camera.intrinsics, v.camera.camera_from_object)).collect();
        let viewports: Vec<_> = chunk.iter().map(|v| v.camera.viewport).collect();
        let rendered =
            model.render(latent.clone(), &CameraBatch::from_cameras(&cameras, &viewports, device), chunk.len());
        let (depth, logits) = (values(rendered.depth)?, values(rendered.mask_logits)?); // [V, 1, S, S] each
        let area = size * size;
        for (k, view) in chunk.iter().enumerate() {
            let t_z = view.camera.camera_from_object.translation.z;
            let plane = k * area..(k + 1) * area;
            out.push(DepthMask {
                depth: depth[plane.clone()].iter().map(|&d| denormalize_depth(d, t_z)).collect(),
                mask: logits[plane].iter().map(|&l| l > 0.0).collect(),
            });
        }
    }
    Ok(out)
}

fn values(t: Tensor<4>) -> Result<Vec<f32>, EvalError> {
    t.into_data().convert::<f32>().try_into_vec::<f32>().map_err(|e| EvalError::Output(format!("{e:?}")))
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::super::fixtures::write_spheres;
    use super::*;
    use crate::config::LatentFusionConfig;
    use crate::train::{RunConfig, TrainConfig, export_safetensors, init_model};

    fn smoke() -> LatentFusionConfig {
        LatentFusionConfig::smoke()
    }

    fn load(dir: &Path, i: usize) -> EvalObject {
        let config = smoke();
        ObjectSource::open(dir).unwrap().load(i, config.image_size as u32, config.camera_dist as f32).unwrap()
    }

    #[test]
    fn sphere_baseline_is_perfect_on_a_sphere_object() {
        let dir = tempfile::tempdir().unwrap();
        write_spheres(dir.path(), &smoke(), 1, 7);
        let object = load(dir.path(), 0);
        assert!((0.5..1.0).contains(&object.diameter));
        let device = Device::flex();
        let model = init_model(&smoke(), 1, &device).unwrap();
        let (report, rows) = evaluate_object(&model, &object, 3, false, &device).unwrap();
        assert_eq!((report.target_views, rows.len(), report.reference_views[0]), (4, 4, 0));
        let sphere = report.baselines.sphere;
        // Only the 16-bit depth quantisation (≤ 1e-4 / 2 units) separates it from the truth.
        assert!(sphere.depth_l1 < 2e-4 && sphere.mask_iou == 1.0, "{sphere:?}");
        // The reprojected nearest view is a partial sphere: worse, but not unrelated.
        let nearest = report.baselines.nearest_view;
        assert!(nearest.mask_iou > 0.2 && nearest.mask_iou < 1.0 && nearest.depth_l1 > sphere.depth_l1, "{nearest:?}");
        for m in [report.model, nearest] {
            assert!(m.depth_l1.is_finite() && m.depth_l1 >= 0.0 && (0.0..=1.0).contains(&m.mask_iou), "{m:?}");
        }
    }

    /// A smoke network (seed 7) exported to `dir/model.safetensors` with `dir/config.json`.
    fn export(dir: &Path) -> LatentFusion {
        let model = init_model(&smoke(), 7, &Device::flex()).unwrap();
        std::fs::create_dir_all(dir).unwrap();
        export_safetensors(&model, &dir.join("model.safetensors")).unwrap();
        let config = RunConfig { model: smoke(), train: TrainConfig::default() };
        std::fs::write(dir.join("config.json"), serde_json::to_vec(&config).unwrap()).unwrap();
        model
    }

    fn options(checkpoint: &Path, data: &Path, out: &Path) -> EvalOptions {
        EvalOptions {
            checkpoint: checkpoint.into(),
            config: None,
            data: data.into(),
            out: out.into(),
            ref_views: 2,
            objects: None,
        }
    }

    #[test]
    fn eval_recon_loads_an_export_and_writes_report_and_grid() {
        let tmp = tempfile::tempdir().unwrap();
        let (data, model_dir, out) = (tmp.path().join("data"), tmp.path().join("model"), tmp.path().join("out"));
        write_spheres(&data, &smoke(), 2, 5);
        let device = Device::flex();
        let model = export(&model_dir);
        let options = options(&model_dir.join("model.safetensors"), &data, &out);
        let report = eval_recon(&options).unwrap();
        assert_eq!((report.objects, report.ref_views, report.per_object.len()), (2, 2, 2));
        // The loaded weights are the exported ones: the same metrics as the model in memory.
        let (direct, _) = evaluate_object(&model, &load(&data, 1), 2, false, &device).unwrap();
        assert_eq!(report.per_object[1], direct);
        let json: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
        assert_eq!(json["per_object"][1]["key"], "sphere1");
        assert!(json["baselines"]["sphere"]["depth_l1"].as_f64().unwrap() < 2e-4);
        let grid = image::open(out.join("predictions.png")).unwrap();
        // Two objects × three target views of 32 px cells, enlarged twice (to 64 px) under a header row.
        assert_eq!(grid.width(), 2 * (7 * 34 - 2), "seven columns");
        let header = grid.height() - 2 * (2 * 3 * 34 - 2);
        assert!((20..60).contains(&header), "six rows under a header row of {header} px");
        // The run directory of the export works too, and one object can be picked.
        let first = eval_recon(&EvalOptions { checkpoint: model_dir, objects: Some(1), ..options }).unwrap();
        assert_eq!((first.objects, &first.per_object[0]), (1, &report.per_object[0]));
    }

    #[test]
    fn a_lost_index_is_rebuilt_and_unreadable_shards_are_skipped_in_a_folder_but_not_alone() {
        let tmp = tempfile::tempdir().unwrap();
        let (data, model_dir, out) = (tmp.path().join("data"), tmp.path().join("model"), tmp.path().join("out"));
        export(&model_dir);
        write_spheres(&data, &smoke(), 2, 5);
        std::fs::remove_file(data.join("shard-000000.json")).unwrap();
        let tar = std::fs::read(data.join("shard-000000.tar")).unwrap();
        let truncated = data.join("shard-000001.tar");
        std::fs::write(&truncated, &tar[..tar.len() / 2]).unwrap();
        let report = eval_recon(&options(&model_dir, &data, &out)).unwrap();
        assert_eq!((report.objects, report.skipped_shards.len()), (2, 1), "{:?}", report.skipped_shards);
        assert_eq!(report.skipped_shards[0].path, truncated);
        assert!(report.skipped_shards[0].reason.contains("truncated"), "{:?}", report.skipped_shards);
        let json: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
        assert_eq!(json["skipped_shards"][0]["path"].as_str(), truncated.to_str());
        // Pointed at that shard alone: an error naming it.
        let err = eval_recon(&options(&model_dir, &truncated, &out)).unwrap_err().to_string();
        assert!(err.contains("shard-000001.tar") && err.contains("truncated"), "{err}");
    }

    #[test]
    fn zero_objects_are_an_error() {
        let tmp = tempfile::tempdir().unwrap();
        let (data, model_dir, out) = (tmp.path().join("data"), tmp.path().join("model"), tmp.path().join("out"));
        export(&model_dir);
        write_spheres(&data, &smoke(), 2, 5);
        let options = options(&model_dir, &data, &out);
        let err = eval_recon(&EvalOptions { objects: Some(0), ..options.clone() }).unwrap_err().to_string();
        assert!(err.contains("--objects"), "{err}");
        let empty = tmp.path().join("empty");
        write_spheres(&empty, &smoke(), 0, 5);
        let err = eval_recon(&EvalOptions { data: empty, ..options }).unwrap_err().to_string();
        assert!(err.contains("no objects"), "{err}");
    }

    #[test]
    fn views_with_an_empty_true_mask_are_left_out_of_the_means() {
        let dir = tempfile::tempdir().unwrap();
        write_spheres(dir.path(), &smoke(), 1, 7);
        let mut object = load(dir.path(), 0);
        let positions: Vec<_> =
            object.views.iter().map(|v| v.camera.camera_from_object.inverse().translation).collect();
        let refs = farthest_point_sampling(&positions, 3);
        let target = (0..7).find(|v| !refs.contains(v)).unwrap();
        object.views[target].mask.data.fill(0.0);
        let device = Device::flex();
        let model = init_model(&smoke(), 1, &device).unwrap();
        let (report, _) = evaluate_object(&model, &object, 3, false, &device).unwrap();
        // The sphere is perfect on the three other targets; an empty truth is not scored at all.
        assert_eq!(report.baselines.sphere.mask_iou, 1.0, "{report:?}");
        assert_eq!((report.target_views, report.empty_views), (4, 1));
        // With every target empty, the object has no score: an error naming it.
        object.views.iter_mut().for_each(|v| v.mask.data.fill(0.0));
        let err = evaluate_object(&model, &object, 3, false, &device).unwrap_err().to_string();
        assert!(err.contains("sphere0") && err.contains("empty true mask"), "{err}");
    }

    #[test]
    fn an_output_path_that_is_a_file_is_refused_before_any_work() {
        let dir = tempfile::tempdir().unwrap();
        write_spheres(dir.path(), &smoke(), 1, 3);
        let file = dir.path().join("report");
        std::fs::write(&file, "not a folder").unwrap();
        // The checkpoint does not exist either: the output is checked first.
        let err = eval_recon(&options(&dir.path().join("nothing.safetensors"), dir.path(), &file)).unwrap_err();
        let err = err.to_string();
        assert!(err.contains("report") && err.contains("is a file"), "{err}");
    }

    #[test]
    fn unusable_inputs_are_errors_naming_the_object_or_file() {
        let dir = tempfile::tempdir().unwrap();
        write_spheres(dir.path(), &smoke(), 1, 3);
        let device = Device::flex();
        let model = init_model(&smoke(), 1, &device).unwrap();
        let err = evaluate_object(&model, &load(dir.path(), 0), 3, false, &device).unwrap_err().to_string();
        assert!(err.contains("sphere0") && err.contains("3 views"), "{err}");
        let options = EvalOptions {
            checkpoint: dir.path().join("nothing.safetensors"),
            config: None,
            data: dir.path().into(),
            out: dir.path().join("out"),
            ref_views: 1,
            objects: None,
        };
        let err = eval_recon(&options).unwrap_err().to_string();
        assert!(err.contains("nothing.safetensors"), "{err}");
        let err = eval_recon(&EvalOptions { checkpoint: dir.path().into(), ..options }).unwrap_err().to_string();
        assert!(err.contains("state.json or model.safetensors"), "{err}");
    }
}
