//! The latent object Ψ (paper §4 "Latent object", original `recon/inference.py:
//! LatentFusionModel.build_latent_object`): reference views chosen by farthest-point sampling of their
//! camera positions from view 0, scaled to object units, zoomed and normalised
//! exactly like the trainer's evaluation, and encoded once by the network. It is saved as one file
//! ([`LatentObject::save`]), drawn from any pose by the [`NetworkRenderer`], and compared with the
//! autoencoded query by the [`LatentLoss`] of the refinement.

mod file;
mod loss;
mod network;

use std::path::PathBuf;

use burn::tensor::Device;
use glam::Mat3;
use latentfusion_core::view::View;
use latentfusion_core::{Intrinsics, Rigid, Viewport};
use latentfusion_trainer::config::{ConfigError, LatentFusionConfig};
use latentfusion_trainer::data::{CropError, NetView, ViewArrays, zoom};
use latentfusion_trainer::eval::farthest_point_sampling;
use latentfusion_trainer::latentfusion::LatentFusion;

use crate::coarse::TemplateBank;
use crate::ibr::ReferenceView;
use crate::renderer::PoseRenderer;

pub use loss::{LatentLoss, LatentMetric};
pub use network::NetworkRenderer;

/// Why a latent object cannot be built, read, written or rendered.
#[derive(Debug, thiserror::Error)]
pub enum LatentError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A latent object file that is truncated, corrupt or of another version.
    #[error("latent object {path}: field `{field}`: {reason}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// The header field or file part concerned.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A reference view that cannot be zoomed.
    #[error("reference view {index}: {source}")]
    View {
        /// Index of the view in the list given to [`LatentObject::build`].
        index: usize,
        /// Why.
        source: CropError,
    },
    /// Arguments that cannot give a latent object or a renderer.
    #[error("latent object: {0}")]
    Input(String),
    /// An inconsistent `[model]`.
    #[error(transparent)]
    Model(#[from] ConfigError),
    /// The network's output could not be read back.
    #[error("reading the latent back: {0}")]
    Output(String),
}

/// A reference view's camera as the network saw it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceCamera {
    /// Index of the view in the list given to [`LatentObject::build`].
    pub view: usize,
    /// Full-frame intrinsics.
    pub intrinsics: Intrinsics,
    /// Object-to-camera pose in object units (translation × `object_scale`).
    pub camera_from_object: Rigid,
    /// The zoom crop in full-frame pixels.
    pub viewport: Viewport,
}

/// The encoded object Ψ and what is needed to use it.
#[derive(Clone, Debug, PartialEq)]
pub struct LatentObject {
    /// Ψ, `C·N·N·N` values in `shape` order.
    pub latent: Vec<f32>,
    /// `[C, N, N, N]`.
    pub shape: [usize; 4],
    /// The network config it was encoded with (crop size, zoom distance, depth input).
    pub model: LatentFusionConfig,
    /// 1/diameter of the object in the views' units: metric depths and translations are multiplied by it.
    pub object_scale: f32,
    /// The reference views' cameras, in the order they were encoded.
    pub references: Vec<ReferenceCamera>,
    /// The reference views as image-based rendering reads them ([`crate::ibr`]): each one's zoom crop
    /// at [`reference_size`] pixels, in the order of `references`.
    pub views: Vec<ReferenceView>,
    /// The coarse lattice rendered once ([`LatentObject::render_bank`]); None until it is.
    pub bank: Option<TemplateBank>,
}

/// Side of the stored reference crops for a network of crop side `image_size`: twice it, finer than
/// the scoring frame's pixels (128 over 1.5 zoom crops by default).
pub fn reference_size(image_size: usize) -> u32 {
    2 * image_size as u32
}

impl LatentObject {
    /// Encodes `count` of `views` (full-frame views in their own units, e.g. metres; `object_scale`
    /// converts them to object units) with `model` on `device`: farthest-point sampling of the camera
    /// positions from view 0, depth and translation × `object_scale`, the zoom crop of `config`, the
    /// clean [`NetView`] normalisation, one object of `count` views through `model.encode`.
    pub fn build(
        model: &LatentFusion,
        config: &LatentFusionConfig,
        views: &[View],
        count: usize,
        object_scale: f32,
        device: &Device,
    ) -> Result<LatentObject, LatentError> {
        if views.is_empty() || count == 0 {
            return Err(LatentError::Input(format!("{count} of {} views: at least one is needed", views.len())));
        }
        if !(object_scale.is_finite() && object_scale > 0.0) {
            return Err(LatentError::Input(format!("object_scale must be positive and finite, got {object_scale}")));
        }
        let positions: Vec<_> = views.iter().map(|v| v.camera.camera_from_object.inverse().translation).collect();
        let chosen = farthest_point_sampling(&positions, count);
        let (size, dist) = (config.image_size, config.camera_dist as f32);
        let crops = chosen
            .iter()
            .map(|&index| {
                zoom(&scaled(&views[index], object_scale), None, size as u32, dist)
                    .map_err(|source| LatentError::View { index, source })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let net: Vec<NetView> = crops.iter().map(NetView::clean).collect();
        let input = ViewArrays::stack(&[&net], size, Mat3::IDENTITY).to_tensors(device);
        let depth = config.input_depth.then(|| input.depth.clone());
        let latent = model.encode(input.color, input.mask, depth, &input.camera); // [1, C, N, N, N]
        let [_, c, d, h, w] = latent.dims();
        let latent = latent
            .into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .map_err(|e| LatentError::Output(format!("{e:?}")))?;
        let references: Vec<ReferenceCamera> = chosen
            .iter()
            .zip(&crops)
            .map(|(&view, crop)| ReferenceCamera {
                view,
                intrinsics: crop.camera.intrinsics,
                camera_from_object: crop.camera.camera_from_object,
                viewport: crop.camera.viewport,
            })
            .collect();
        let side = reference_size(size);
        let ibr_views = references
            .iter()
            .map(|r| ReferenceView::crop(&scaled(&views[r.view], object_scale), &r.viewport, side))
            .collect();
        Ok(LatentObject {
            latent,
            shape: [c, d, h, w],
            model: config.clone(),
            object_scale,
            references,
            views: ibr_views,
            bank: None,
        })
    }

    /// Renders the template bank of `views` viewpoints with `renderer` (this object's), with the first
    /// reference view's camera at the references' mean distance.
    pub fn render_bank(&mut self, renderer: &dyn PoseRenderer, views: usize) {
        let Some(first) = self.references.first() else { return };
        let z = self.references.iter().map(|r| r.camera_from_object.translation.length()).sum::<f32>();
        let distance = z / self.references.len() as f32;
        self.bank = Some(TemplateBank::render(renderer, &first.intrinsics, distance, views));
    }
}

/// `view` with its depth and translation multiplied by `scale`.
fn scaled(view: &View, scale: f32) -> View {
    let mut view = view.clone();
    view.depth.pixels_mut().for_each(|p| p.0[0] *= scale);
    view.camera.camera_from_object.translation *= scale;
    view
}

#[cfg(test)]
mod tests {
    use glam::Vec3;
    use image::{GrayImage, ImageBuffer, Luma, Rgb, RgbImage};
    use latentfusion_core::Camera;
    use latentfusion_core::rotation::fibonacci_sphere;
    use latentfusion_trainer::train::init_model;

    use super::*;
    use crate::query::Query;

    /// A 64×48 full-frame camera.
    pub(super) const K: Intrinsics = Intrinsics { fx: 60.0, fy: 60.0, cx: 32.0, cy: 24.0, width: 64, height: 48 };

    /// `n` full-frame views of a disc-shaped blob from cameras on a sphere of radius `distance`
    /// (in units where the object has diameter 1/`scale`) looking at the origin.
    pub(super) fn views(n: usize, distance: f32, scale: f32) -> Vec<View> {
        fibonacci_sphere(n)
            .into_iter()
            .map(|dir| {
                let rotation = Mat3::from_quat(glam::Quat::from_rotation_arc(-dir, Vec3::Z));
                let pose = Rigid { rotation, translation: Vec3::Z * distance };
                let c = K.project(pose.translation);
                let radius = 0.4 / scale * K.fx / distance;
                let inside = |x: u32, y: u32| (x as f32 + 0.5 - c.x).hypot(y as f32 + 0.5 - c.y) < radius;
                let (w, h) = (K.width, K.height);
                let mask = GrayImage::from_fn(w, h, |x, y| Luma([if inside(x, y) { 255 } else { 0 }]));
                let color =
                    RgbImage::from_fn(w, h, |x, y| Rgb([(3 * x) as u8, (4 * y) as u8, (dir.x * 100.0 + 120.0) as u8]));
                let depth =
                    ImageBuffer::from_fn(w, h, |x, y| Luma([if inside(x, y) { distance - 0.3 / scale } else { 0.0 }]));
                View { color, depth, mask, camera: Camera::new(K, pose) }
            })
            .collect()
    }

    /// A smoke-model renderer of the object built from 3 of `views(6, 2.5, 1.0)`.
    pub(super) fn renderer() -> (NetworkRenderer, LatentObject) {
        let device = Device::flex();
        let config = LatentFusionConfig::smoke();
        let model = init_model(&config, 5, &device).unwrap();
        let object = LatentObject::build(&model, &config, &views(6, 2.5, 1.0), 3, 1.0, &device).unwrap();
        (NetworkRenderer::new(model, &config, &object, &device).unwrap(), object)
    }

    /// The single view of `views(1, 2.5, 1.0)` as a query, and its pose.
    pub(super) fn query() -> (Query, Rigid) {
        let view = views(1, 2.5, 1.0).swap_remove(0);
        let query = Query { intrinsics: view.camera.intrinsics, color: view.color, depth: view.depth, mask: view.mask };
        (query, view.camera.camera_from_object)
    }

    #[test]
    fn build_selects_by_fps_and_scales_to_object_units() {
        let device = Device::flex();
        let config = LatentFusionConfig::smoke();
        let model = init_model(&config, 3, &device).unwrap();
        let unit = LatentObject::build(&model, &config, &views(9, 2.5, 1.0), 4, 1.0, &device).unwrap();
        assert_eq!(unit.shape, [8, 8, 8, 8]);
        assert_eq!(unit.latent.len(), 8 * 8 * 8 * 8);
        let positions: Vec<Vec3> =
            views(9, 2.5, 1.0).iter().map(|v| v.camera.camera_from_object.inverse().translation).collect();
        let chosen: Vec<usize> = unit.references.iter().map(|r| r.view).collect();
        assert_eq!(chosen, farthest_point_sampling(&positions, 4));
        assert_eq!(chosen[0], 0);
        // The same object captured in centimetres (×100) with object_scale 0.01 encodes to the same Ψ.
        let metric = LatentObject::build(&model, &config, &views(9, 250.0, 0.01), 4, 0.01, &device).unwrap();
        let diff = unit.latent.iter().zip(&metric.latent).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(diff < 1e-3, "{diff}");
        let t = metric.references[1].camera_from_object.translation;
        assert!((t.z - 2.5).abs() < 1e-4, "{t}");
        let vp = metric.references[1].viewport;
        assert!((vp.width() - 32.0 * config.camera_dist as f32 / 2.5).abs() < 1e-3, "{vp:?}");
    }

    #[test]
    fn build_rejects_unusable_inputs() {
        let device = Device::flex();
        let config = LatentFusionConfig::smoke();
        let model = init_model(&config, 3, &device).unwrap();
        let err = |views: &[View], count, scale| {
            LatentObject::build(&model, &config, views, count, scale, &device).unwrap_err().to_string()
        };
        assert!(err(&[], 2, 1.0).contains("at least one"));
        assert!(err(&views(3, 2.5, 1.0), 2, 0.0).contains("object_scale"));
        let mut behind = views(3, 2.5, 1.0);
        behind[0].camera.camera_from_object.translation.z = -1.0;
        let message = err(&behind, 2, 1.0);
        assert!(message.contains("reference view 0") && message.contains("field `t`"), "{message}");
    }
}
