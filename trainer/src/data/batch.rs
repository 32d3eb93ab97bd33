//! Batches (original `recon/utils.py: process_batch`): the samples' views stacked into
//! `[B, V, C, S, S]` arrays with per-view full-frame K, R, t and zoom viewport, the per-batch random
//! canonical orientation R ← R·Q, and the conversion to Burn tensors and [`CameraBatch`]es.

use burn::tensor::{Device, Tensor, TensorData};
use glam::{Mat3, Quat};

use super::crop::NetView;
use super::dataset::Sample;
use crate::transform::CameraBatch;

/// The views of one role (input, clean input or target) of a batch, object-major.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewArrays {
    /// B, objects.
    pub objects: usize,
    /// V, views per object.
    pub views: usize,
    /// S, the crop side.
    pub size: usize,
    /// `[B, V, 3, S, S]` colour `(2c − 1)·mask`.
    pub color: Vec<f32>,
    /// `[B, V, 1, S, S]` mask in {−1, +1}.
    pub mask: Vec<f32>,
    /// `[B, V, 1, S, S]` masked normalised depth.
    pub depth: Vec<f32>,
    /// `[B, V, 3, 3]` full-frame K, row-major.
    pub intrinsics: Vec<f32>,
    /// `[B, V, 3, 3]` object-to-camera R (after the canonical rotation), row-major.
    pub rotation: Vec<f32>,
    /// `[B, V, 3]` object-to-camera t.
    pub translation: Vec<f32>,
    /// `[B, V, 4]` zoom viewport (x0, y0, x1, y1), full-frame pixels.
    pub viewport: Vec<f32>,
}

/// One batch of B objects.
#[derive(Clone, Debug, PartialEq)]
pub struct Batch {
    /// B.
    pub objects: usize,
    /// Objects of the step's whole batch that this one is a share of (B unless a process or a
    /// worker holds only its share): each object's loss is weighted by 1 / this.
    pub global_objects: usize,
    /// The objects' keys.
    pub keys: Vec<String>,
    /// The batch's canonical orientation Q (identity when off).
    pub orientation: Quat,
    /// Augmented input views.
    pub input: ViewArrays,
    /// The input views without augmentation (for optional input-view losses).
    pub input_clean: ViewArrays,
    /// Target views.
    pub target: ViewArrays,
}

/// [`ViewArrays`] as Burn tensors; the camera batch has B·V entries, object-major.
#[derive(Clone, Debug)]
pub struct ViewTensors {
    /// `[B, V, 3, S, S]`.
    pub color: Tensor<5>,
    /// `[B, V, 1, S, S]`.
    pub mask: Tensor<5>,
    /// `[B, V, 1, S, S]`.
    pub depth: Tensor<5>,
    /// The B·V cameras: K `[B·V, 3, 3]`, R `[B·V, 3, 3]`, t `[B·V, 3]`, viewport `[B·V, 4]`.
    pub camera: CameraBatch,
}

/// A [`Batch`] as Burn tensors.
#[derive(Clone, Debug)]
pub struct BatchTensors {
    /// Augmented input views.
    pub input: ViewTensors,
    /// Clean input views.
    pub input_clean: ViewTensors,
    /// Target views.
    pub target: ViewTensors,
}

impl ViewArrays {
    /// Stacks the views of each object (all objects must have the same number of `size`² views);
    /// every rotation is right-multiplied by `orientation`.
    pub fn stack(per_object: &[&[NetView]], size: usize, orientation: Mat3) -> ViewArrays {
        let views = per_object.first().map_or(0, |v| v.len());
        assert!(per_object.iter().all(|v| v.len() == views), "objects of a batch need equal view counts");
        let mut out = ViewArrays {
            objects: per_object.len(),
            views,
            size,
            color: vec![],
            mask: vec![],
            depth: vec![],
            intrinsics: vec![],
            rotation: vec![],
            translation: vec![],
            viewport: vec![],
        };
        for view in per_object.iter().flat_map(|v| v.iter()) {
            let cam = &view.camera;
            let mut pose = cam.camera_from_object;
            pose.rotation *= orientation;
            out.color.extend(&view.color);
            out.mask.extend(&view.mask);
            out.depth.extend(&view.depth);
            out.intrinsics.extend(cam.intrinsics.k().iter().flatten());
            out.rotation.extend(pose.rotation_rows().iter().flatten());
            out.translation.extend(pose.translation.to_array());
            out.viewport.extend([cam.viewport.x0, cam.viewport.y0, cam.viewport.x1, cam.viewport.y1]);
        }
        out
    }

    /// The arrays as tensors on `device`.
    pub fn to_tensors(&self, device: &Device) -> ViewTensors {
        let (b, v, s) = (self.objects, self.views, self.size);
        let image =
            |data: &[f32], c: usize| Tensor::<5>::from_data(TensorData::new(data.to_vec(), [b, v, c, s, s]), device);
        let n = b * v;
        ViewTensors {
            color: image(&self.color, 3),
            mask: image(&self.mask, 1),
            depth: image(&self.depth, 1),
            camera: CameraBatch {
                intrinsics: Tensor::from_data(TensorData::new(self.intrinsics.clone(), [n, 3, 3]), device),
                rotation: Tensor::from_data(TensorData::new(self.rotation.clone(), [n, 3, 3]), device),
                translation: Tensor::from_data(TensorData::new(self.translation.clone(), [n, 3]), device),
                viewport: Tensor::from_data(TensorData::new(self.viewport.clone(), [n, 4]), device),
            },
        }
    }
}

impl Batch {
    /// Collates samples of `size`² views with the canonical orientation `orientation` (R ← R·Q for every
    /// camera: the object frame is rotated by Qᵀ, camera-frame points are unchanged).
    pub fn collate(samples: &[Sample], size: usize, orientation: Quat) -> Batch {
        let q = Mat3::from_quat(orientation);
        let stack = |role: fn(&Sample) -> &[NetView]| {
            let per_object: Vec<&[NetView]> = samples.iter().map(role).collect();
            ViewArrays::stack(&per_object, size, q)
        };
        Batch {
            objects: samples.len(),
            global_objects: samples.len(),
            keys: samples.iter().map(|s| s.key.clone()).collect(),
            orientation,
            input: stack(|s| &s.input),
            input_clean: stack(|s| &s.input_clean),
            target: stack(|s| &s.target),
        }
    }

    /// The batch as tensors on `device`.
    pub fn to_tensors(&self, device: &Device) -> BatchTensors {
        BatchTensors {
            input: self.input.to_tensors(device),
            input_clean: self.input_clean.to_tensors(device),
            target: self.target.to_tensors(device),
        }
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3;
    use latentfusion_core::rotation::random_rotation;
    use latentfusion_core::{Rigid, Viewport, seed};

    use super::super::crop::ViewCamera;
    use super::super::fixtures::{FULL, pose};
    use super::*;

    fn net_view(v: usize, size: usize) -> NetView {
        let area = size * size;
        let fill = |c: usize, base: f32| (0..c * area).map(|i| base + i as f32 * 1e-3).collect::<Vec<_>>();
        let viewport = Viewport { x0: v as f32, y0: 1.0, x1: 9.0 + v as f32, y1: 10.0 };
        NetView {
            color: fill(3, v as f32),
            mask: fill(1, -(v as f32)),
            depth: fill(1, 0.5 * v as f32),
            camera: ViewCamera { intrinsics: FULL, camera_from_object: pose(v), viewport },
        }
    }

    fn sample(first: usize, size: usize) -> Sample {
        let views = |n: usize, off: usize| (0..n).map(|j| net_view(first + off + j, size)).collect::<Vec<_>>();
        Sample { key: format!("k{first}"), input: views(2, 0), input_clean: views(2, 10), target: views(3, 20) }
    }

    #[test]
    fn collate_stacks_views_object_major() {
        let s = 4;
        let batch = Batch::collate(&[sample(0, s), sample(100, s)], s, Quat::IDENTITY);
        let t = &batch.target;
        assert_eq!((batch.objects, t.objects, t.views, t.size), (2, 2, 3, 4));
        assert_eq!((t.color.len(), t.mask.len(), t.rotation.len(), t.viewport.len()), (2 * 3 * 3 * 16, 96, 54, 24));
        // Object 1, target view 2 is net_view(122): its colour plane starts at ((1·3 + 2)·3)·S².
        let want = net_view(122, s);
        assert_eq!(&t.color[5 * 48..6 * 48], &want.color[..]);
        assert_eq!(&t.depth[5 * 16..6 * 16], &want.depth[..]);
        assert_eq!(&t.viewport[5 * 4..6 * 4], &[122.0, 1.0, 131.0, 10.0]);
        assert_eq!(&t.intrinsics[5 * 9..6 * 9], FULL.k().as_flattened());
        assert_eq!(&t.translation[15..18], &pose(122).translation.to_array());
        assert_eq!(batch.keys, ["k0", "k100"]);
    }

    #[test]
    fn canonical_rotation_keeps_camera_points_of_the_rotated_object() {
        let q = random_rotation(&mut seed::rng(3, &[]));
        let batch = Batch::collate(&[sample(0, 2)], 2, q);
        let points = [Vec3::new(0.3, -0.2, 0.1), Vec3::new(-0.4, 0.25, 0.35)];
        for (v, view) in sample(0, 2).target.iter().enumerate() {
            let rows: [[f32; 3]; 3] =
                std::array::from_fn(|r| std::array::from_fn(|c| batch.target.rotation[v * 9 + r * 3 + c]));
            let t = &batch.target.translation[v * 3..v * 3 + 3];
            let rotated = Rigid::from_rows(rows, [t[0], t[1], t[2]]);
            assert!(rotated.rotation.abs_diff_eq(view.camera.camera_from_object.rotation * Mat3::from_quat(q), 1e-5));
            for x in points {
                // Object point X in the original frame is Qᵀ X in the canonical frame.
                let original = view.camera.camera_from_object.point(x);
                let canonical = rotated.point(q.inverse() * x);
                assert!((original - canonical).length() < 1e-5, "{original} vs {canonical}");
            }
        }
    }

    #[test]
    fn tensors_carry_the_arrays() {
        let device = Device::flex();
        let batch = Batch::collate(&[sample(0, 3), sample(7, 3)], 3, Quat::from_rotation_x(0.3));
        let t = batch.to_tensors(&device);
        assert_eq!(t.target.color.dims(), [2, 3, 3, 3, 3]);
        assert_eq!(t.input.mask.dims(), [2, 2, 1, 3, 3]);
        assert_eq!(t.target.camera.rotation.dims(), [6, 3, 3]);
        assert_eq!(t.target.camera.viewport.dims(), [6, 4]);
        let back = |x: Tensor<5>| x.into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(back(t.input_clean.depth), batch.input_clean.depth);
        let k = t.target.camera.intrinsics.into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(k, batch.target.intrinsics);
    }
}
