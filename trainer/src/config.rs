//! The LatentFusion model configuration (the `[model]` section of `configs/*.toml`) and its presets:
//! the original's train.sh @256 and train_reconstruct.py defaults @128, and two small
//! CPU configs. Every sub-network is given by the original's block strings.

use serde::{Deserialize, Serialize};

use latentfusion_core::viewport::{default_camera_dist, optimal_camera_dist};

use crate::blocks::{BlockStyle, SpecError, StackSpec, UNetSpec};
use crate::fusion::FusionKind;

/// Focal length (px) of the original's training intrinsics (`consts.INTRINSIC` fy), used by
/// [`optimal_camera_dist`] for the presets.
pub const TRAIN_FOCAL_PX: f64 = 615.4991;

/// Object radius in normalised units (diameter ≤ 1).
pub const OBJECT_RADIUS: f64 = 0.5;

/// The network's shape. Block strings: `"a,D,b,U,c"` lists widths; `D`/`U` make the next block
/// downsample/upsample; U-Nets have `down:up`; `"none"` is an empty stack (h_obj only).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatentFusionConfig {
    /// Side S of the square zoomed input and output crops (px).
    pub image_size: usize,
    /// Side N of the object-frame grid sampled by T_c→o; the camera volume after g_cam must have the
    /// same side (as in the original).
    pub voxels: usize,
    /// Whether the encoder gets a normalised depth channel (original `input_depth`; train.sh: no).
    pub input_depth: bool,
    /// g_pix U-Net (`"64,D,128,…:512,U,256"`); its input conv takes 4 or 5 channels.
    pub pixel_encoder: String,
    /// g_cam block stack; its first width is p↑'s feature count C'.
    pub camera_encoder: String,
    /// g_obj block stack (a 1×1×1 conv follows); its last width is the latent's channel count.
    pub object_encoder: String,
    /// View fusion. The original's train.sh uses the ConvGRU; its script default is a max pool.
    pub fusion: FusionKind,
    /// h_obj block stack, or `"none"`.
    pub object_decoder: String,
    /// h_cam block stack; p↓ flattens its output.
    pub camera_decoder: String,
    /// h_pix U-Net; its first width is p↓'s output width Φ′.
    pub pixel_decoder: String,
    /// Object distance d′ that the zoom crop emulates, in normalised units.
    pub camera_dist: f64,
    /// Convolution stages per block of every sub-network: 2 as the original, or 1.
    #[serde(default = "original_block_convs")]
    pub block_convs: usize,
    /// PixelNorm in every block, as the original.
    #[serde(default = "original_pixel_norm")]
    pub pixel_norm: bool,
    /// Depth samples of the rendering frustum that T_o→c fills and p↓ flattens; absent: h_obj's output
    /// side, as the original (a cube). Fewer depths with an upsampling h_obj give a finer image plane.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub render_depth: Option<usize>,
}

fn original_block_convs() -> usize {
    BlockStyle::ORIGINAL.convs
}

fn original_pixel_norm() -> bool {
    BlockStyle::ORIGINAL.pixel_norm
}

/// An inconsistent model configuration, naming the `[model]` field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A malformed block string.
    #[error("model.{field}: {source}")]
    Spec {
        /// The field.
        field: &'static str,
        /// What is wrong with it.
        #[source]
        source: SpecError,
    },
    /// A part does not start at the width the previous part ends with.
    #[error("model.{field} starts at width {found}, but the previous part outputs {expected} channels")]
    Width {
        /// The field.
        field: &'static str,
        /// Width of the previous part's output.
        expected: usize,
        /// First width of this part.
        found: usize,
    },
    /// A part's spatial size does not work out.
    #[error("model.{field}: {what} is {found}, expected {expected}")]
    Side {
        /// The field.
        field: &'static str,
        /// Which size.
        what: &'static str,
        /// The required size.
        expected: usize,
        /// The size the config gives.
        found: usize,
    },
    /// A side that cannot be halved evenly by a `D` block.
    #[error("model.{field}: a D block halves side {side}, which is odd or zero")]
    Halving {
        /// The field.
        field: &'static str,
        /// The side before the failing halving.
        side: usize,
    },
    /// `block_convs` is neither 1 nor 2.
    #[error("model.block_convs must be 1 or 2, got {0}")]
    BlockConvs(usize),
    /// `render_depth` is 0.
    #[error("model.render_depth must be at least 1")]
    RenderDepth,
    /// `camera_dist` is not a positive finite number.
    #[error("model.camera_dist must be positive and finite, got {0}")]
    CameraDist(f64),
}

/// The parsed parts of a [`LatentFusionConfig`] with the derived sizes.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelParts {
    /// g_pix.
    pub pixel_encoder: UNetSpec,
    /// g_cam.
    pub camera_encoder: StackSpec,
    /// g_obj (without its 1×1×1 output conv).
    pub object_encoder: StackSpec,
    /// h_obj (empty for `"none"`).
    pub object_decoder: StackSpec,
    /// h_cam.
    pub camera_decoder: StackSpec,
    /// h_pix.
    pub pixel_decoder: UNetSpec,
    /// Side of g_pix's output = depth slices D of p↑'s camera volume.
    pub feature_side: usize,
    /// Side of the fused latent Ψ (after g_obj).
    pub latent_side: usize,
    /// Side of h_obj's output = the rendering frustum's image plane (h_cam keeps or resamples it).
    pub render_side: usize,
    /// Depth samples of the rendering frustum (`render_depth`, else `render_side`).
    pub render_depth: usize,
    /// Side of h_cam's output (its image plane).
    pub projected_side: usize,
    /// Depth slices of h_cam's output, which p↓ flattens.
    pub projected_depth: usize,
}

impl Default for LatentFusionConfig {
    /// The shipped model: [`LatentFusionConfig::original_256`].
    fn default() -> Self {
        Self::original_256()
    }
}

impl LatentFusionConfig {
    /// A tiny CI config: 32² images, 8³ voxels, ConvGRU fusion, about 82k parameters; crops framed
    /// like the 256-px model.
    pub fn smoke() -> Self {
        LatentFusionConfig {
            image_size: 32,
            voxels: 8,
            input_depth: false,
            pixel_encoder: "8,D,16,D,16,D,32:32,U,16,16".into(),
            camera_encoder: "4,8".into(),
            object_encoder: "8,8".into(),
            fusion: FusionKind::Gru,
            object_decoder: "8,8".into(),
            camera_decoder: "8,8".into(),
            pixel_decoder: "16,D,16,D,16:16,U,16,U,8,U,8,U,8".into(),
            camera_dist: f64::from(default_camera_dist(32)),
            block_convs: 2,
            pixel_norm: true,
            render_depth: None,
        }
    }

    /// A CPU training config (configs/cpu-small.toml): 64² images, 16³ voxels, depth input, mean
    /// fusion, the CPU feasibility prototype's shallow 2-D parts, one conv per block without
    /// PixelNorm, 78k parameters. At an hour of CPU steps it beat the deeper 555k-parameter U-Nets
    /// (trained at lr 1e-2, see docs/experiments.md), and the ConvGRU learned the mask more slowly.
    pub fn cpu_small() -> Self {
        LatentFusionConfig {
            image_size: 64,
            voxels: 16,
            input_depth: true,
            pixel_encoder: "16,D,32,D,32:32".into(),
            camera_encoder: "8,16".into(),
            object_encoder: "16,16".into(),
            fusion: FusionKind::Mean,
            object_decoder: "none".into(),
            camera_decoder: "16,16".into(),
            pixel_decoder: "64:64,U,32,U,16,16".into(),
            camera_dist: f64::from(default_camera_dist(64)),
            block_convs: 1,
            pixel_norm: false,
            render_depth: None,
        }
    }

    /// The original `train_reconstruct.py` defaults at 128² (72.57M parameters). Its
    /// default fuser is a max pool; this preset uses the mean pool (the paper's "Avg Pool"), which
    /// has no parameters either.
    pub fn paper_128() -> Self {
        LatentFusionConfig {
            image_size: 128,
            voxels: 16,
            input_depth: false,
            pixel_encoder: "64,D,64,D,128,D,256,D,512,D,512,D,512:512,U,512,U,512,U,256".into(),
            camera_encoder: "32,64,128".into(),
            object_encoder: "128,256".into(),
            fusion: FusionKind::Mean,
            object_decoder: "256,256".into(),
            camera_decoder: "256,256,256".into(),
            pixel_decoder: "256,D,512,D,512,D,512:512,U,512,U,512,U,256,U,128,U,64,U,32".into(),
            camera_dist: optimal_camera_dist(TRAIN_FOCAL_PX, 128, OBJECT_RADIUS, 1.0),
            block_convs: 2,
            pixel_norm: true,
            render_depth: None,
        }
    }

    /// The original `tools/train/train.sh` model at 256² with ConvGRU fusion (68.05M parameters);
    /// very likely the released checkpoint.
    pub fn original_256() -> Self {
        LatentFusionConfig {
            image_size: 256,
            voxels: 16,
            input_depth: false,
            pixel_encoder: "64,D,128,D,196,D,256,D,512,D,512,D,512:512,U,512,U,256".into(),
            camera_encoder: "64,128,256".into(),
            object_encoder: "256,256".into(),
            fusion: FusionKind::Gru,
            object_decoder: "none".into(),
            camera_decoder: "256,256".into(),
            pixel_decoder: "256,D,512,D,512:512,U,512,U,512,U,256,U,196,U,128,U,64".into(),
            camera_dist: f64::from(default_camera_dist(256)),
            block_convs: 2,
            pixel_norm: true,
            render_depth: None,
        }
    }

    /// Parses every block string and checks that widths and sizes chain up.
    pub fn parts(&self) -> Result<ModelParts, ConfigError> {
        if !(self.camera_dist.is_finite() && self.camera_dist > 0.0) {
            return Err(ConfigError::CameraDist(self.camera_dist));
        }
        if !(1..=2).contains(&self.block_convs) {
            return Err(ConfigError::BlockConvs(self.block_convs));
        }
        let style = BlockStyle { convs: self.block_convs, pixel_norm: self.pixel_norm };
        let unet = |field, text: &str| unet(field, text).map(|spec| spec.with_style(style));
        let stack = |field, text: &str| stack(field, text).map(|spec| spec.with_style(style));
        let pixel_encoder = unet("pixel_encoder", &self.pixel_encoder)?;
        let camera_encoder = stack("camera_encoder", &self.camera_encoder)?;
        let object_encoder = stack("object_encoder", &self.object_encoder)?;
        let latent_channels = object_encoder.channels_out();
        let object_decoder = match self.object_decoder.trim() {
            "none" => StackSpec::empty(latent_channels),
            s => stack("object_decoder", s)?,
        };
        let camera_decoder = stack("camera_decoder", &self.camera_decoder)?;
        let pixel_decoder = unet("pixel_decoder", &self.pixel_decoder)?;
        chain("object_encoder", camera_encoder.channels_out(), object_encoder.channels)?;
        chain("object_decoder", latent_channels, object_decoder.channels)?;
        chain("camera_decoder", object_decoder.channels_out(), camera_decoder.channels)?;

        let feature_side = halving("pixel_encoder", pixel_encoder.output_side(self.image_size))?;
        let camera_side = halving("camera_encoder", camera_encoder.output_side(feature_side))?;
        equal_side("camera_encoder", "the camera volume's side (= voxels)", self.voxels, camera_side)?;
        let latent_side = halving("object_encoder", object_encoder.output_side(self.voxels))?;
        let render_side = halving("object_decoder", object_decoder.output_side(latent_side))?;
        let render_depth = self.render_depth.unwrap_or(render_side);
        if render_depth == 0 {
            return Err(ConfigError::RenderDepth);
        }
        let projected_side = halving("camera_decoder", camera_decoder.output_side(render_side))?;
        let projected_depth = halving("camera_decoder", camera_decoder.output_side(render_depth))?;
        let image_side = halving("pixel_decoder", pixel_decoder.output_side(projected_side))?;
        equal_side("pixel_decoder", "the rendered side (= image_size)", self.image_size, image_side)?;
        Ok(ModelParts {
            pixel_encoder,
            camera_encoder,
            object_encoder,
            object_decoder,
            camera_decoder,
            pixel_decoder,
            feature_side,
            latent_side,
            render_side,
            render_depth,
            projected_side,
            projected_depth,
        })
    }
}

fn stack(field: &'static str, config: &str) -> Result<StackSpec, ConfigError> {
    StackSpec::parse(config).map_err(|source| ConfigError::Spec { field, source })
}

fn unet(field: &'static str, config: &str) -> Result<UNetSpec, ConfigError> {
    UNetSpec::parse(config).map_err(|source| ConfigError::Spec { field, source })
}

fn chain(field: &'static str, expected: usize, found: usize) -> Result<(), ConfigError> {
    if expected == found { Ok(()) } else { Err(ConfigError::Width { field, expected, found }) }
}

fn equal_side(field: &'static str, what: &'static str, expected: usize, found: usize) -> Result<(), ConfigError> {
    if expected == found { Ok(()) } else { Err(ConfigError::Side { field, what, expected, found }) }
}

/// Names the field whose `D` block met an odd side.
fn halving(field: &'static str, side: Result<usize, usize>) -> Result<usize, ConfigError> {
    side.map_err(|side| ConfigError::Halving { field, side })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn optimal_camera_dist_matches_the_original_values() {
        assert!((optimal_camera_dist(TRAIN_FOCAL_PX, 128, 0.5, 1.0) - 5.783).abs() < 1e-3);
        assert!((optimal_camera_dist(TRAIN_FOCAL_PX, 256, 0.5, 0.5) - 2.854).abs() < 1e-3);
        assert!((LatentFusionConfig::cpu_small().camera_dist - 2.854 * 4.0).abs() < 4e-3);
    }

    #[test]
    fn presets_are_consistent_and_give_16_cubed_or_8_cubed_latents() {
        for (config, side) in [
            (LatentFusionConfig::smoke(), 8),
            (LatentFusionConfig::cpu_small(), 16),
            (LatentFusionConfig::paper_128(), 16),
            (LatentFusionConfig::original_256(), 16),
        ] {
            let parts = config.parts().unwrap_or_else(|e| panic!("{config:?}: {e}"));
            assert_eq!((parts.feature_side, parts.latent_side, parts.projected_side), (side, side, side));
        }
    }

    #[test]
    fn presets_round_trip_through_toml() {
        let config = LatentFusionConfig::cpu_small();
        let text = toml::to_string(&config).expect("serialises");
        let back: LatentFusionConfig = toml::from_str(&text).expect("parses");
        assert_eq!(back, config);
        let unknown = format!("{text}\nvoxel = 3\n");
        let err = toml::from_str::<LatentFusionConfig>(&unknown).expect_err("unknown field");
        assert!(err.to_string().contains("voxel"), "{err}");
    }

    #[test]
    fn inconsistent_configs_name_the_field() {
        let mut config = LatentFusionConfig::smoke();
        config.object_encoder = "16,8".into();
        assert_eq!(config.parts(), Err(ConfigError::Width { field: "object_encoder", expected: 8, found: 16 }));
        let mut config = LatentFusionConfig::smoke();
        config.image_size = 64;
        let err = config.parts().expect_err("feature side 16 ≠ voxels 8");
        assert!(matches!(err, ConfigError::Side { field: "camera_encoder", expected: 8, found: 16, .. }), "{err}");
        let mut config = LatentFusionConfig::smoke();
        config.image_size = 36;
        assert_eq!(config.parts(), Err(ConfigError::Halving { field: "pixel_encoder", side: 9 }));
        let mut config = LatentFusionConfig::smoke();
        config.pixel_decoder = "16,D,16,X".into();
        let err = config.parts().expect_err("bad token");
        assert!(err.to_string().starts_with("model.pixel_decoder:"), "{err}");
        let mut config = LatentFusionConfig::smoke();
        config.block_convs = 3;
        assert_eq!(config.parts(), Err(ConfigError::BlockConvs(3)));
    }

    #[test]
    fn block_style_defaults_to_the_original_and_reaches_every_part() {
        let mut text = toml::to_string(&LatentFusionConfig::smoke()).expect("serialises");
        text = text
            .lines()
            .filter(|l| !l.starts_with("block_convs") && !l.starts_with("pixel_norm"))
            .collect::<Vec<_>>()
            .join("\n");
        let config: LatentFusionConfig = toml::from_str(&text).expect("parses without the block keys");
        assert_eq!((config.block_convs, config.pixel_norm), (2, true));
        let light = LatentFusionConfig { block_convs: 1, pixel_norm: false, ..config };
        let parts = light.parts().expect("consistent");
        let style = BlockStyle { convs: 1, pixel_norm: false };
        for stack in [&parts.pixel_encoder.down, &parts.pixel_encoder.up, &parts.camera_encoder, &parts.object_encoder]
            .into_iter()
            .chain([&parts.object_decoder, &parts.camera_decoder, &parts.pixel_decoder.down, &parts.pixel_decoder.up])
        {
            assert_eq!(stack.style, style);
        }
    }
}
