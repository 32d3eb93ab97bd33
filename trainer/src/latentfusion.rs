//! The LatentFusion reconstruction network (Park et al., CVPR 2020, §3), composed from its parts:
//! modeling (g_pix → p↑ → g_cam → T_c→o → g_obj) turns posed views into per-view object-frame
//! latents Ψ̂ᵢ, fusion merges them into Ψ, rendering (h_obj → T_o→c → h_cam → p↓ → h_pix → heads)
//! turns Ψ and an output camera into depth and mask. Original: `latentfusion/recon/models.py`
//! (`Sculptor`, `Photographer`), `recon/fusion.py`. This file only composes; see `config.rs` for
//! the presets.

use burn::module::Module;
use burn::tensor::{Device, Tensor};

use crate::blocks::{BlockStack3dConfig, UNet2dConfig};
use crate::config::{ConfigError, LatentFusionConfig};
use crate::fusion::{Fusion, FusionConfig};
use crate::modeling::{
    CameraEncoder, ObjectEncoder, ObjectEncoderConfig, PixelEncoder, PixelEncoderConfig, Unproject, UnprojectConfig,
};
use crate::rendering::{CameraDecoder, Heads, HeadsConfig, ObjectDecoder, PixelDecoder, Project, ProjectConfig};
use crate::transform::{CameraBatch, camera_to_object, object_to_camera};

/// The whole network.
#[derive(Module, Debug)]
pub struct LatentFusion {
    /// g_pix.
    pub pixel_encoder: PixelEncoder,
    /// p↑.
    pub unproject: Unproject,
    /// g_cam.
    pub camera_encoder: CameraEncoder,
    /// g_obj.
    pub object_encoder: ObjectEncoder,
    /// View fusion.
    pub fusion: Fusion,
    /// h_obj.
    pub object_decoder: ObjectDecoder,
    /// h_cam.
    pub camera_decoder: CameraDecoder,
    /// p↓.
    pub project: Project,
    /// h_pix.
    pub pixel_decoder: PixelDecoder,
    /// Depth and mask heads.
    pub heads: Heads,
    /// Side N of the object grid sampled by T_c→o.
    pub voxels: usize,
    /// Depth samples of the rendering frustum filled by T_o→c.
    pub render_depth: usize,
}

/// What [`LatentFusion::render`] returns for each output view.
#[derive(Debug, Clone)]
pub struct RenderOutput {
    /// Normalised depth `tanh(·)` ∈ (−1, 1), `[B·V, 1, S, S]`.
    pub depth: Tensor<4>,
    /// Mask logits, `[B·V, 1, S, S]`.
    pub mask_logits: Tensor<4>,
    /// Φ′, p↓'s output (the feature of the latent loss), `[B·V, C, N, N]`.
    pub latent_2d: Tensor<4>,
}

impl LatentFusionConfig {
    /// Builds the network, or says which `[model]` field is inconsistent.
    pub fn init(&self, device: &Device) -> Result<LatentFusion, ConfigError> {
        let parts = self.parts()?;
        let latent_channels = parts.object_encoder.channels_out();
        Ok(LatentFusion {
            pixel_encoder: PixelEncoderConfig::new(parts.pixel_encoder.clone())
                .with_input_depth(self.input_depth)
                .init(device),
            unproject: UnprojectConfig::new(
                parts.pixel_encoder.channels_out(),
                parts.camera_encoder.channels,
                parts.feature_side,
            )
            .init(device),
            camera_encoder: BlockStack3dConfig::new(parts.camera_encoder).init(device),
            object_encoder: ObjectEncoderConfig::new(parts.object_encoder).init(device),
            fusion: FusionConfig::new(latent_channels, self.fusion).init(device),
            object_decoder: BlockStack3dConfig::new(parts.object_decoder).init(device),
            camera_decoder: BlockStack3dConfig::new(parts.camera_decoder.clone()).init(device),
            project: ProjectConfig::new(
                parts.camera_decoder.channels_out(),
                parts.projected_depth,
                parts.pixel_decoder.channels_in(),
            )
            .init(device),
            heads: HeadsConfig::new(parts.pixel_decoder.channels_out()).init(device),
            pixel_decoder: UNet2dConfig::new(parts.pixel_decoder).init(device),
            voxels: self.voxels,
            render_depth: parts.render_depth,
        })
    }
}

impl LatentFusion {
    /// Modeling + fusion: builds one latent object Ψ per object from its V posed input views. Inputs
    /// are zoomed crops: colour in [−1, 1] (background 0), mask in {−1, 1}, and normalised depth iff
    /// the config has `input_depth`.
    ///
    /// # Shapes
    /// - `color`: `[B, V, 3, S, S]`, `mask`: `[B, V, 1, S, S]`, `depth`: `[B, V, 1, S, S]`
    /// - `cameras`: B·V cameras, object-major (view v of object b at b·V + v)
    /// - output: `[B, C, N, N, N]`
    pub fn encode(
        &self,
        color: Tensor<5>,
        mask: Tensor<5>,
        depth: Option<Tensor<5>>,
        cameras: &CameraBatch,
    ) -> Tensor<5> {
        let [b, v, _, _, _] = color.dims();
        let views = |x: Tensor<5>| {
            let [_, _, c, h, w] = x.dims();
            x.reshape([b * v, c, h, w])
        };
        let z = stage!("g_pix", self.pixel_encoder.forward(views(color), views(mask), depth.map(views))); // [B·V, C, S', S']
        let z = stage!("p_up+g_cam", {
            let z = self.unproject.forward(z); // [B·V, C', D, S', S']
            self.camera_encoder.forward(z) // [B·V, C_cam, N, N, N] (camera frustum)
        });
        let z = stage!("T_c->o", camera_to_object(z, cameras, self.voxels)); // [B·V, C_cam, N, N, N] (object frame)
        stage!("g_obj+fusion", {
            let z = self.object_encoder.forward(z); // [B·V, C, N, N, N]
            let [_, c, d, h, w] = z.dims();
            self.fusion.forward(z.reshape([b, v, c, d, h, w])) // [B, C, N, N, N]
        })
    }

    /// Rendering: depth, mask logits and Φ′ of `views_per_object` output views of each latent object.
    ///
    /// # Shapes
    /// - `latent`: `[B, C, N, N, N]`
    /// - `cameras`: B·V cameras, object-major (V = `views_per_object`)
    /// - output: [`RenderOutput`] with `[B·V, 1, S, S]` depth and mask logits, `[B·V, C′, N, N]` Φ′
    pub fn render(&self, latent: Tensor<5>, cameras: &CameraBatch, views_per_object: usize) -> RenderOutput {
        let z = stage!("h_obj", self.object_decoder.forward(latent)); // [B, C_obj, N, N, N], once per object
        let [b, c, d, h, w] = z.dims();
        let v = views_per_object;
        let z = stage!("T_o->c", {
            let z = z.unsqueeze_dim::<6>(1).expand([b, v, c, d, h, w]).reshape([b * v, c, d, h, w]); // [B·V, C_obj, N³]
            object_to_camera(z, cameras, [self.render_depth, h, w]) // [B·V, C_obj, D_r, N, N] (camera frustum)
        });
        let z = stage!("h_cam", self.camera_decoder.forward(z)); // [B·V, C_cam, N, N, N]
        stage!("p_down+h_pix+heads", {
            let latent_2d = self.project.forward(z); // [B·V, C′, N, N]
            let y = self.pixel_decoder.forward(latent_2d.clone()); // [B·V, C_pix, S, S]
            let (depth, mask_logits) = self.heads.forward(y);
            RenderOutput { depth, mask_logits, latent_2d }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::module::{ModuleVisitor, Param};
    use burn::tensor::{Distribution, Gradients};
    use glam::Vec3;
    use latentfusion_core::rotation::random_rotation;
    use latentfusion_core::{Camera, Intrinsics, Rigid, Viewport, seed};

    /// `n` cameras at random rotations, 2.5 units from the object, with crop intrinsics of an
    /// `size`² image covering the whole crop (the object spans about 80 % of it).
    fn cameras(n: usize, size: usize, seed_value: u64, device: &Device) -> CameraBatch {
        let mut rng = seed::rng(seed_value, &[]);
        let s = size as f32;
        let k =
            Intrinsics { fx: 2.0 * s, fy: 2.0 * s, cx: s / 2.0, cy: s / 2.0, width: size as u32, height: size as u32 };
        let viewport = Viewport { x0: 0.0, y0: 0.0, x1: s, y1: s };
        let cams: Vec<_> = (0..n)
            .map(|_| Camera::new(k, Rigid::from_quat(random_rotation(&mut rng), Vec3::new(0.0, 0.0, 2.5))))
            .collect();
        CameraBatch::from_cameras(&cams, &vec![viewport; n], device)
    }

    /// Random colour in [−1, 1] and a ±1 mask for `[b, v]` views of side `s`.
    fn views(b: usize, v: usize, s: usize, device: &Device) -> (Tensor<5>, Tensor<5>) {
        let color = Tensor::random([b, v, 3, s, s], Distribution::Uniform(-1.0, 1.0), device);
        let mask = Tensor::<5>::random([b, v, 1, s, s], Distribution::Default, device).greater_elem(0.5).float();
        (color, mask.mul_scalar(2.0).sub_scalar(1.0))
    }

    #[test]
    fn smoke_model_encodes_and_renders_with_the_documented_shapes() {
        let device = Device::flex();
        device.seed(0);
        let config = LatentFusionConfig::smoke();
        let model = config.init(&device).expect("valid preset");
        let (b, v_in, v_out, s) = (2, 2, 3, config.image_size);
        let (color, mask) = views(b, v_in, s, &device);
        let latent = model.encode(color, mask, None, &cameras(b * v_in, s, 1, &device));
        assert_eq!(latent.dims(), [b, 8, 8, 8, 8]);
        let out = model.render(latent, &cameras(b * v_out, s, 2, &device), v_out);
        assert_eq!(out.depth.dims(), [b * v_out, 1, s, s]);
        assert_eq!(out.mask_logits.dims(), [b * v_out, 1, s, s]);
        assert_eq!(out.latent_2d.dims(), [b * v_out, 16, 8, 8]);
        let depth = out.depth.into_data().try_into_vec::<f32>().expect("f32 data");
        assert!(depth.iter().all(|&d| d == 0.0), "the zero-initialised depth head starts at exactly 0");
    }

    #[test]
    fn a_shallow_frustum_renders_a_finer_image_plane() {
        let device = Device::flex();
        device.seed(0);
        // h_obj upsamples the 8³ latent to 16³; the frustum keeps 4 of its 16 depths; h_pix has one U less.
        let config = LatentFusionConfig {
            object_decoder: "8,U,8".into(),
            pixel_decoder: "16,D,16,D,16:16,U,16,U,8,U,8".into(),
            render_depth: Some(4),
            ..LatentFusionConfig::smoke()
        };
        let model = config.init(&device).expect("valid config");
        assert_eq!(model.project.conv.weight.dims(), [16, 8 * 4, 1, 1], "p↓ flattens 8 channels × 4 depths");
        let (b, v_out, s) = (1, 2, config.image_size);
        let latent = Tensor::<5>::random([b, 8, 8, 8, 8], Distribution::Normal(0.0, 1.0), &device);
        let out = model.render(latent, &cameras(b * v_out, s, 2, &device), v_out);
        assert_eq!(out.latent_2d.dims(), [b * v_out, 16, 16, 16]);
        assert_eq!(out.mask_logits.dims(), [b * v_out, 1, s, s]);
        let zero = LatentFusionConfig { render_depth: Some(0), ..config };
        assert_eq!(zero.parts().err(), Some(ConfigError::RenderDepth));
    }

    /// Counts the float parameters with and without a non-zero gradient, by module path.
    struct GradientCheck<'a> {
        grads: &'a Gradients,
        path: Vec<String>,
        reached: usize,
        missed: Vec<String>,
    }

    impl ModuleVisitor for GradientCheck<'_> {
        fn enter_module(&mut self, name: &str, _container_type: &str) {
            self.path.push(name.to_owned());
        }

        fn exit_module(&mut self, _name: &str, _container_type: &str) {
            self.path.pop();
        }

        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let nonzero = param.val().grad(self.grads).is_some_and(|g| g.abs().max().into_scalar::<f32>() > 0.0);
            if nonzero {
                self.reached += 1;
            } else {
                self.missed.push(self.path.join("."));
            }
        }
    }

    #[test]
    fn gradient_reaches_every_parameter_of_the_smoke_model() {
        let device = Device::flex().autodiff();
        device.seed(0);
        let config = LatentFusionConfig::smoke();
        let model = config.init(&device).expect("valid preset");
        let (b, v, s) = (1, 2, config.image_size);
        let (color, mask) = views(b, v, s, &device);
        let latent = model.encode(color, mask.clone(), None, &cameras(b * v, s, 3, &device));
        let out = model.render(latent, &cameras(b * v, s, 4, &device), v);
        // A loss on both heads and on Φ′ (Φ′ is PixelNormed, so compare it with a random target).
        let target = mask.reshape([b * v, 1, s, s]);
        let phi_target = Tensor::random(out.latent_2d.dims(), Distribution::Normal(0.0, 1.0), &device);
        let loss = (out.depth - target.clone()).powi_scalar(2).mean()
            + (out.mask_logits - target).powi_scalar(2).mean()
            + (out.latent_2d - phi_target).powi_scalar(2).mean();
        let grads = loss.backward();
        let mut check = GradientCheck { grads: &grads, path: Vec::new(), reached: 0, missed: Vec::new() };
        model.visit(&mut check);
        assert!(check.missed.is_empty(), "no gradient for {:?}", check.missed);
        // 2 tensors per equalized conv: 9 + 2 U-Net ends + 2 + 2 + 2 + 2 blocks + 1 + 3 gates + 2 heads + p↑ + p↓.
        assert_eq!(check.reached, 2 * (2 * (6 + 5 + 1 + 1 + 1 + 1) + 1 + 1 + 3 + 2 + 1 + 1));
    }
}
