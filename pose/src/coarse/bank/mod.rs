//! The template bank (this port; docs/pose.md): the coarse lattice rendered once, when an object is
//! registered, instead of for every query. Each template is the object seen from one viewpoint of a
//! Fibonacci lattice at a canonical distance on the optical axis, as the renderer's normalised depth
//! and silhouette in its zoom crop. Because the zoom crop normalises scale, a query is matched
//! against every template at every in-plane turn by image rotation alone ([`matching`]); only the
//! best matches are then rendered at their own poses and scored like any candidate.

pub mod matching;
pub(crate) mod search;

use burn::tensor::Device;
use burn::tensor::activation::sigmoid;
use glam::{Quat, Vec3};
use latentfusion_core::{Intrinsics, Rigid, seed};

use super::lattice::{LatticeOptions, evenly_distributed_quats};
use crate::frame::{PoseBatch, values, zoomed_cameras};
use crate::renderer::PoseRenderer;

/// Viewpoints of the bank `latentfusion register` writes: neighbours about 6° apart, so every view
/// direction is within about 4° of one.
pub const DEFAULT_VIEWS: usize = 1024;
/// Templates rendered per batch.
const BATCH: usize = 32;
/// The seed of the templates' (arbitrary) rolls.
const ROLL_SEED: u64 = 0x7e3a;
/// A template pixel is on the silhouette above this mask probability.
pub const ON_MASK: f32 = 0.5;

/// Templates of one object.
#[derive(Clone, Debug, PartialEq)]
pub struct TemplateBank {
    /// Side S of each template (the renderer's crop).
    pub size: usize,
    /// Full-frame camera the templates were rendered with.
    pub intrinsics: Intrinsics,
    /// Object-centre distance on the optical axis (object units).
    pub distance: f32,
    /// The renderer's zoom distance d′.
    pub camera_dist: f32,
    /// Object-to-camera rotation of each template.
    pub rotations: Vec<Quat>,
    /// Normalised depth d_n of each template, `V · S²` row-major (the renderer's, meaningful on the mask).
    pub depth: Vec<f32>,
    /// Whether each template pixel is on the silhouette, `V · S²`.
    pub mask: Vec<bool>,
}

impl TemplateBank {
    /// Renders `views` templates of `renderer`'s object with camera `intrinsics` at `distance`.
    pub fn render(renderer: &dyn PoseRenderer, intrinsics: &Intrinsics, distance: f32, views: usize) -> TemplateBank {
        let mut rng = seed::rng(ROLL_SEED, &[views as u64]);
        let rotations = evenly_distributed_quats(views, &mut rng, LatticeOptions::default());
        let device = Device::flex();
        let s = renderer.size();
        let (mut depth, mut mask) = (Vec::with_capacity(views * s * s), Vec::with_capacity(views * s * s));
        for chunk in rotations.chunks(BATCH) {
            let poses: Vec<Rigid> = chunk.iter().map(|&q| Rigid::from_quat(q, Vec3::Z * distance)).collect();
            let cameras = zoomed_cameras(intrinsics, &PoseBatch::from_poses(&poses, &device), renderer);
            let rendered = renderer.render(&cameras);
            depth.extend(values(rendered.depth));
            mask.extend(values(sigmoid(rendered.mask_logits)).into_iter().map(|p| p > ON_MASK));
        }
        let camera_dist = renderer.camera_dist();
        TemplateBank { size: s, intrinsics: *intrinsics, distance, camera_dist, rotations, depth, mask }
    }

    /// Number of templates.
    pub fn len(&self) -> usize {
        self.rotations.len()
    }

    /// Whether the bank holds no template.
    pub fn is_empty(&self) -> bool {
        self.rotations.is_empty()
    }

    /// Template `v`'s depth and mask planes.
    pub fn template(&self, v: usize) -> (&[f32], &[bool]) {
        let area = self.size * self.size;
        (&self.depth[v * area..(v + 1) * area], &self.mask[v * area..(v + 1) * area])
    }
}
