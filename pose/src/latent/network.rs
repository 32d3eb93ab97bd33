//! The rendering network as a [`PoseRenderer`]: `model.render` of the latent object at B cameras (the
//! original's Photographer, without IBR). The weights stay plain on their device: on an autodiff device
//! they enter the graph as constants, so only the cameras get gradients.

use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use latentfusion_trainer::config::LatentFusionConfig;
use latentfusion_trainer::latentfusion::LatentFusion;
use latentfusion_trainer::transform::CameraBatch;

use super::{LatentError, LatentObject};
use crate::renderer::{PoseRenderer, Rendered};

/// A latent object and the network that renders it.
#[derive(Debug)]
pub struct NetworkRenderer {
    pub(super) model: LatentFusion,
    /// Ψ, `[1, C, N, N, N]` on `device`.
    pub(super) latent: Tensor<5>,
    device: Device,
    pub(super) size: usize,
    camera_dist: f32,
    pub(super) input_depth: bool,
}

impl NetworkRenderer {
    /// Renders `object` with `model` (configured by `config`, its weights on `device`). Fails when
    /// `object` was encoded with another config or its shape does not fit `config`.
    pub fn new(
        model: LatentFusion,
        config: &LatentFusionConfig,
        object: &LatentObject,
        device: &Device,
    ) -> Result<NetworkRenderer, LatentError> {
        if object.model != *config {
            return Err(LatentError::Input("the latent object was encoded with another model config".into()));
        }
        let parts = config.parts()?;
        let n = parts.latent_side;
        let expected = [parts.object_encoder.channels_out(), n, n, n];
        if object.shape != expected || object.latent.len() != expected.iter().product::<usize>() {
            let reason = format!(
                "latent of shape {:?} ({} values), the model needs {expected:?}",
                object.shape,
                object.latent.len()
            );
            return Err(LatentError::Input(reason));
        }
        let [c, d, h, w] = object.shape;
        let device = device.clone().without_autodiff();
        let latent = Tensor::from_data(TensorData::new(object.latent.clone(), [1, c, d, h, w]), &device);
        let model = model.valid(); // plain weights: constants in an autodiff graph
        let (size, camera_dist, input_depth) = (config.image_size, config.camera_dist as f32, config.input_depth);
        Ok(NetworkRenderer { model, latent, device, size, camera_dist, input_depth })
    }

    /// The model's device, with autodiff when `target` has it.
    pub(super) fn device_for(&self, target: &Device) -> Device {
        if target.is_autodiff() { self.device.clone().autodiff() } else { self.device.clone() }
    }
}

impl PoseRenderer for NetworkRenderer {
    fn size(&self) -> usize {
        self.size
    }

    fn camera_dist(&self) -> f32 {
        self.camera_dist
    }

    /// Renders on the model's device (with autodiff when the cameras have it) and returns the images
    /// on the cameras' device.
    fn render(&self, cameras: &CameraBatch) -> Rendered {
        let target = cameras.translation.device();
        let cameras = cameras.clone().to_device(&self.device_for(&target));
        let out = self.model.render(self.latent.clone(), &cameras, cameras.len());
        Rendered { depth: out.depth.to_device(&target), mask_logits: out.mask_logits.to_device(&target) }
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3;
    use latentfusion_core::Rigid;
    use latentfusion_trainer::train::init_model;

    use super::super::tests::{query, renderer};
    use super::*;
    use crate::frame::{PoseBatch, ScoringFrame, values};
    use crate::losses::{LossWeights, frame_losses};

    #[test]
    fn renders_values_and_pose_gradients_through_the_frame() {
        let (renderer, _) = renderer();
        let (query, truth) = query();
        let pose = Rigid { translation: Vec3::new(0.05, -0.02, 2.6), ..truth };
        let frame = ScoringFrame::new(&query, pose.translation, (24, renderer.camera_dist()), 24, 1.2);
        let weights = LossWeights { depth: 1.0, ov_depth: 0.3, ..LossWeights::default() };
        let loss = |device: &Device| {
            let mut poses = PoseBatch::from_poses(&[pose, pose], device);
            if device.is_autodiff() {
                poses.translation = poses.translation.require_grad();
            }
            let pred = frame.predict(&renderer, &poses);
            assert_eq!(pred.rendered.depth.dims(), [2, 1, 32, 32]);
            (frame_losses(&pred, &frame.target(device), &weights), poses)
        };
        let (plain, _) = loss(&Device::flex());
        let (differentiable, poses) = loss(&Device::flex().autodiff());
        let (a, b) = (values(plain), values(differentiable.clone()));
        assert!(a[0] > 0.0 && (a[0] - b[0]).abs() < 1e-6 && (a[0] - a[1]).abs() < 1e-6, "{a:?} {b:?}");
        let grads = differentiable.sum().backward();
        let g = values(poses.translation.grad(&grads).expect("gradient w.r.t. t"));
        assert!(g.iter().all(|v| v.is_finite()) && g.iter().any(|v| v.abs() > 1e-6), "{g:?}");
    }

    #[test]
    fn rejects_a_latent_of_another_model() {
        let (_, object) = renderer();
        let device = Device::flex();
        let config = LatentFusionConfig::smoke();
        let model = || init_model(&config, 5, &device).unwrap();
        let other = LatentObject { model: LatentFusionConfig { camera_dist: 3.0, ..config.clone() }, ..object.clone() };
        let err = NetworkRenderer::new(model(), &config, &other, &device).unwrap_err().to_string();
        assert!(err.contains("another model config"), "{err}");
        let short = LatentObject { shape: [8, 4, 4, 4], latent: vec![0.0; 512], ..object };
        let err = NetworkRenderer::new(model(), &config, &short, &device).unwrap_err().to_string();
        assert!(err.contains("[8, 8, 8, 8]"), "{err}");
    }
}
