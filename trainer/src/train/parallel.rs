//! Data-parallel gradients (docs/scaling.md): the global batch of a step is cut into
//! `accumulation` sequential groups, each group into one share per worker; every worker computes
//! its share's gradients on its own device (threads sharing the CPU device, one per GPU with
//! `cuda` or `vulkan`), each share's loss is pre-scaled by its share of the objects, and the
//! gradients are summed (Burn's `GradientsAccumulator` sums) on the main device, in share order.
//! The sum is the full-batch gradient, because every loss term is a mean over equally sized views.

use burn::module::Module;
use burn::optim::{GradientsAccumulator, GradientsParams};
use burn::tensor::{Device, Tensor};

use super::TrainError;
use super::config::LossConfig;
use super::losses::{ViewLosses, view_losses};
use crate::data::{Batch, BatchTensors, ViewArrays, ViewTensors};
use crate::latentfusion::{LatentFusion, RenderOutput};

/// What a step optimises: the loss settings and whether the encoder takes depth.
#[derive(Clone, Debug)]
pub struct Objective {
    /// Loss terms and weights.
    pub loss: LossConfig,
    /// The model's `input_depth`.
    pub input_depth: bool,
}

/// The loss terms of a step (already weighted by share size, summed over shares), unweighted by
/// the loss weights except `total`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LossTerms {
    /// The weighted sum that was differentiated.
    pub total: f64,
    /// Depth term on target views.
    pub depth: f64,
    /// Mask term on target views.
    pub mask: f64,
    /// Depth term on input views (when enabled).
    pub input_depth: Option<f64>,
    /// Mask term on input views (when enabled).
    pub input_mask: Option<f64>,
}

impl LossTerms {
    fn add(&mut self, other: &LossTerms) {
        let sum = |a: Option<f64>, b: Option<f64>| a.zip(b).map(|(a, b)| a + b).or(a).or(b);
        self.total += other.total;
        self.depth += other.depth;
        self.mask += other.mask;
        self.input_depth = sum(self.input_depth, other.input_depth);
        self.input_mask = sum(self.input_mask, other.input_mask);
    }

    /// Whether every term is finite.
    pub fn is_finite(&self) -> bool {
        [Some(self.total), Some(self.depth), Some(self.mask), self.input_depth, self.input_mask]
            .iter()
            .flatten()
            .all(|v| v.is_finite())
    }
}

/// The devices of `workers` data-parallel workers: the Flex CPU device W times, or with the
/// `cuda` feature GPUs `first..first + W` (a process's GPUs on its machine), or with `vulkan`
/// Vulkan devices `first..first + W` in Burn's order (discrete, integrated, virtual GPUs); a
/// CPU driver (Mesa's lavapipe) counts only on a machine without a Vulkan GPU.
///
/// # Errors
/// [`TrainError::Devices`] when the machine has fewer GPUs than `first + W`.
pub fn worker_devices(workers: usize, first: usize) -> Result<Vec<Device>, TrainError> {
    let wanted = first..first + workers.max(1);
    #[cfg(any(feature = "cuda", feature = "vulkan"))]
    {
        let (kind, found) = gpus();
        let count = found.len();
        found.get(wanted.clone()).map(<[Device]>::to_vec).ok_or(TrainError::Devices { kind, wanted, found: count })
    }
    #[cfg(not(any(feature = "cuda", feature = "vulkan")))]
    Ok(wanted.map(|_| Device::flex()).collect())
}

/// The GPU runtime's name and its devices on this machine, in index order.
#[cfg(feature = "cuda")]
fn gpus() -> (&'static str, Vec<Device>) {
    let count = Device::enumerate(burn::tensor::DeviceType::Cuda).len();
    ("CUDA", (0..count).map(Device::cuda).collect())
}

/// The GPU runtime's name and its devices on this machine: the Vulkan GPUs, else the CPU drivers.
#[cfg(all(feature = "vulkan", not(feature = "cuda")))]
fn gpus() -> (&'static str, Vec<Device>) {
    let all = Device::enumerate(burn::tensor::DeviceType::Vulkan);
    let cpu = Device::vulkan(burn::tensor::DeviceKind::Cpu);
    let gpus: Vec<Device> = all.iter().filter(|d| **d != cpu).cloned().collect();
    ("Vulkan", if gpus.is_empty() { all.to_vec() } else { gpus })
}

/// Objects `range` of a view set.
fn slice_views(views: &ViewArrays, range: std::ops::Range<usize>) -> ViewArrays {
    let per = |len: usize| len / views.objects.max(1);
    let cut = |data: &[f32]| {
        let n = per(data.len());
        data[range.start * n..range.end * n].to_vec()
    };
    ViewArrays {
        objects: range.len(),
        color: cut(&views.color),
        mask: cut(&views.mask),
        depth: cut(&views.depth),
        intrinsics: cut(&views.intrinsics),
        rotation: cut(&views.rotation),
        translation: cut(&views.translation),
        viewport: cut(&views.viewport),
        ..*views
    }
}

/// Objects `range` of a batch.
pub fn slice_batch(batch: &Batch, range: std::ops::Range<usize>) -> Batch {
    Batch {
        objects: range.len(),
        global_objects: batch.global_objects,
        keys: batch.keys[range.clone()].to_vec(),
        orientation: batch.orientation,
        input: slice_views(&batch.input, range.clone()),
        input_clean: slice_views(&batch.input_clean, range.clone()),
        target: slice_views(&batch.target, range),
    }
}

/// Cuts `0..objects` into `parts` contiguous ranges whose sizes differ by at most one.
pub fn partition(objects: usize, parts: usize) -> Vec<std::ops::Range<usize>> {
    let (base, extra) = (objects / parts, objects % parts);
    let mut start = 0;
    (0..parts)
        .map(|p| {
            let len = base + usize::from(p < extra);
            start += len;
            start - len..start
        })
        .collect()
}

/// `[B, V, C, S, S]` → `[B·V, C, S, S]`.
fn flat(x: Tensor<5>) -> Tensor<4> {
    let [b, v, c, h, w] = x.dims();
    x.reshape([b * v, c, h, w])
}

/// The network's predictions for a batch on `model`'s device: the target views, and the clean
/// input views when `input_views` is set.
pub fn predict(
    model: &LatentFusion,
    t: &BatchTensors,
    input_depth: bool,
    input_views: bool,
) -> (RenderOutput, Option<RenderOutput>) {
    let [_, v_in, _, _, _] = t.input.color.dims();
    let [_, v_out, _, _, _] = t.target.color.dims();
    let depth = input_depth.then(|| t.input.depth.clone());
    let latent = model.encode(t.input.color.clone(), t.input.mask.clone(), depth, &t.input.camera); // [B, C, N, N, N]
    let input = input_views.then(|| model.render(latent.clone(), &t.input_clean.camera, v_in));
    (model.render(latent, &t.target.camera, v_out), input)
}

/// Forward pass and loss terms of a batch: (target views, input views when enabled).
pub fn forward_losses(
    model: &LatentFusion,
    t: BatchTensors,
    objective: &Objective,
    step: u64,
) -> (ViewLosses, Option<ViewLosses>) {
    let loss = &objective.loss;
    let (target, input) = predict(model, &t, objective.input_depth, loss.input_views);
    let terms = |out: RenderOutput, views: ViewTensors| {
        stage!("loss", view_losses(out.depth, out.mask_logits, flat(views.depth), flat(views.mask), loss, step))
    };
    (terms(target, t.target), input.map(|out| terms(out, t.input_clean)))
}

/// The gradients of `weight · loss(share)` for one share on `device`, and its (weighted) terms.
fn share_gradients(
    model: &LatentFusion,
    share: &Batch,
    device: &Device,
    objective: &Objective,
    step: u64,
    weight: f64,
) -> (GradientsParams, LossTerms) {
    let (target, input) = forward_losses(model, share.to_tensors(device), objective, step);
    let (wd, wm) = (objective.loss.depth_weight, objective.loss.mask_weight);
    let mut total = target.depth.clone().mul_scalar(wd) + target.mask.clone().mul_scalar(wm);
    if let Some(input) = &input {
        total = total + input.depth.clone().mul_scalar(wd) + input.mask.clone().mul_scalar(wm);
    }
    let total = total.mul_scalar(weight);
    let value = |t: Tensor<1>| weight * f64::from(t.into_scalar::<f32>());
    let terms = LossTerms {
        total: f64::from(total.clone().into_scalar::<f32>()),
        depth: value(target.depth),
        mask: value(target.mask),
        input_depth: input.as_ref().map(|i| value(i.depth.clone())),
        input_mask: input.map(|i| value(i.mask)),
    };
    (stage!("backward", GradientsParams::from_grads(total.backward(), model)), terms)
}

/// The gradients of `batch` and its loss terms, computed over `devices` (autodiff devices; the
/// first is the main one, where `model` lives and the result is returned) in `accumulation`
/// sequential groups. Each object's loss is weighted by 1 / `batch.global_objects`, so the shares
/// of one global batch (on other processes) sum to the full-batch gradient.
pub fn batch_gradients(
    model: &LatentFusion,
    batch: &Batch,
    devices: &[Device],
    accumulation: usize,
    objective: &Objective,
    step: u64,
) -> (GradientsParams, LossTerms) {
    let main = &devices[0];
    let total = batch.global_objects as f64;
    let mut accumulator = GradientsAccumulator::<LatentFusion>::new();
    let mut terms = LossTerms::default();
    for group in partition(batch.objects, accumulation) {
        let group = slice_batch(batch, group);
        let shares: Vec<Batch> =
            partition(group.objects, devices.len()).into_iter().map(|r| slice_batch(&group, r)).collect();
        let results: Vec<(GradientsParams, LossTerms)> = if devices.len() == 1 {
            vec![share_gradients(model, &shares[0], main, objective, step, group.objects as f64 / total)]
        } else {
            std::thread::scope(|scope| {
                let handles: Vec<_> = shares
                    .iter()
                    .zip(devices)
                    .map(|(share, device)| {
                        let replica = model.clone().fork(device);
                        let weight = share.objects as f64 / total;
                        scope.spawn(move || {
                            let (grads, terms) = share_gradients(&replica, share, device, objective, step, weight);
                            (grads.to_device(main, &replica), terms)
                        })
                    })
                    .collect();
                handles.into_iter().map(|h| h.join().expect("a data-parallel worker panicked")).collect()
            })
        };
        for (grads, share_terms) in results {
            accumulator.accumulate(model, grads);
            terms.add(&share_terms);
        }
    }
    (accumulator.grads(), terms)
}

#[cfg(test)]
mod tests {
    use burn::module::{ModuleVisitor, Param};

    use super::super::config::{DepthLoss, TrainConfig};
    use super::super::fixtures::write_ellipsoids;
    use super::super::run::init_model;
    use super::*;
    use crate::config::LatentFusionConfig;
    use crate::data::{ShardDataset, build_batch};

    /// Every parameter's gradient, flattened, in visiting order.
    struct Collect<'a>(&'a GradientsParams, Vec<Vec<f32>>);

    impl ModuleVisitor for Collect<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let g = self.0.get::<D>(param.id).expect("every parameter has a gradient");
            self.1.push(g.into_data().try_to_vec::<f32>().expect("f32"));
        }
    }

    fn flat_grads(model: &LatentFusion, grads: &GradientsParams) -> Vec<Vec<f32>> {
        let mut c = Collect(grads, vec![]);
        model.visit(&mut c);
        c.1
    }

    #[test]
    fn partition_covers_the_objects_evenly() {
        assert_eq!(partition(7, 3), [0..3, 3..5, 5..7]);
        assert_eq!(partition(2, 2), [0..1, 1..2]);
    }

    #[test]
    fn worker_and_accumulated_gradients_equal_full_batch_gradients() {
        let model_config = LatentFusionConfig::smoke();
        let dir = tempfile::tempdir().unwrap();
        write_ellipsoids(dir.path(), &model_config, 1, 4, 5);
        let train = TrainConfig { input_views: 2, target_views: 2, ..TrainConfig::default() };
        let ds = ShardDataset::open(dir.path()).unwrap().with_config(train.data_config(&model_config)).unwrap();
        let batch = build_batch(&ds, 3, 9, 0).unwrap();
        let device = Device::flex().autodiff();
        let model = init_model(&model_config, 4, &device).unwrap();
        let loss = LossConfig {
            depth: DepthLoss::HardPixel,
            hard_pixel_milestones: vec![0],
            input_views: true,
            ..LossConfig::default()
        };
        let objective = Objective { loss, input_depth: false };
        let (full, full_terms) = batch_gradients(&model, &batch, std::slice::from_ref(&device), 1, &objective, 0);
        let want = flat_grads(&model, &full);
        let scale = want.iter().flatten().fold(0f32, |m, g| m.max(g.abs()));
        assert!(scale > 1e-4, "gradients vanish: {scale}");
        for (devices, accumulation) in
            [(vec![device.clone(); 3], 1), (vec![device.clone()], 3), (vec![device.clone(); 2], 1)]
        {
            let (grads, terms) = batch_gradients(&model, &batch, &devices, accumulation, &objective, 0);
            assert!(
                (terms.total - full_terms.total).abs() < 1e-5 * full_terms.total.abs(),
                "{terms:?} vs {full_terms:?}"
            );
            assert!(terms.input_depth.is_some());
            for (got, want) in flat_grads(&model, &grads).iter().zip(&want) {
                for (g, w) in got.iter().zip(want) {
                    assert!(
                        (g - w).abs() <= 1e-5 * scale.max(1.0),
                        "{} workers, {accumulation} groups: {g} vs {w}",
                        devices.len()
                    );
                }
            }
        }
    }
}
