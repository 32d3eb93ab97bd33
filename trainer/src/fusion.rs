//! View fusion (paper §3.1 "View Fusion"; original
//! `latentfusion/recon/fusion.py: GRUFuser, PoolFuser` and `latentfusion/modules/gru.py: ConvGRUCell`):
//! merges the per-view object-frame latents Ψ̂₁…Ψ̂_V of one object into the latent object Ψ, either
//! by a mean (the paper's "Avg Pool" ablation, original `pool:mean`) or by a 3-D convolutional GRU.

use burn::config::Config;
use burn::module::Module;
use burn::tensor::activation::sigmoid;
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::blocks::{EqualizedConv3d, EqualizedConv3dConfig};
use crate::transform::{linspace, voxel_lattice};

/// Channels of the normalised voxel coordinates (z, y, x) appended to each view for the GRU.
pub const COORD_CHANNELS: usize = 3;

/// How the views are fused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FusionKind {
    /// Mean over the views (original `pool:mean`, the paper's "Avg Pool").
    Mean,
    /// The ConvGRU of the original's `train.sh` (`--fuser-type gru`).
    Gru,
}

/// Configuration of [`Fusion`].
#[derive(Config, Debug)]
pub struct FusionConfig {
    /// Channels C of the view latents (and of the GRU's hidden state).
    pub channels: usize,
    /// Fusion kind ([`FusionKind::Gru`] in the shipped model); required: `FusionConfig::new(channels, kind)`.
    pub kind: FusionKind,
}

/// View fusion: the mean when `gru` is `None`, else the ConvGRU.
#[derive(Module, Debug)]
pub struct Fusion {
    /// The recurrent cell (original key prefix `gru.`), absent for mean fusion.
    pub gru: Option<ConvGru>,
}

/// A 3-D convolutional GRU cell as the original's `ConvGRUCell`: with x the input and h the state,
/// u = σ(W_u[x, h]), r = σ(W_r[x, h]), c = W_o[x, r ⊙ h] (no tanh on the candidate, as the original),
/// h ← h ⊙ (1 − u) + c ⊙ u. Every W is an equalized 3×3×3 convolution with padding 1.
#[derive(Module, Debug)]
pub struct ConvGru {
    /// W_u, `[x, h]` → C.
    pub update_gate: EqualizedConv3d,
    /// W_r, `[x, h]` → C.
    pub reset_gate: EqualizedConv3d,
    /// W_o, `[x, r ⊙ h]` → C.
    pub out_gate: EqualizedConv3d,
}

impl FusionConfig {
    /// Builds the fusion; the GRU's input x is a view latent plus the 3 coordinate channels.
    pub fn init(&self, device: &Device) -> Fusion {
        let gru = match self.kind {
            FusionKind::Mean => None,
            FusionKind::Gru => {
                let gate =
                    || EqualizedConv3dConfig::new(2 * self.channels + COORD_CHANNELS, self.channels, 3).init(device);
                Some(ConvGru { update_gate: gate(), reset_gate: gate(), out_gate: gate() })
            }
        };
        Fusion { gru }
    }
}

impl Fusion {
    /// Fuses the V views of each object. The GRU starts from view 0's volume and takes views 1…V−1 in
    /// order (so one view returns that view, and the order matters); the mean is order-free.
    ///
    /// # Shapes
    /// - `views`: `[B, V, C, D, H, W]` object-frame view latents Ψ̂
    /// - output: `[B, C, D, H, W]` the latent object Ψ
    pub fn forward(&self, views: Tensor<6>) -> Tensor<5> {
        let [b, v, c, d, h, w] = views.dims();
        let Some(gru) = &self.gru else {
            return views.mean_dim(1).reshape([b, c, d, h, w]);
        };
        let view = |i: usize| views.clone().narrow(1, i, 1).reshape([b, c, d, h, w]); // [B, C, D, H, W]
        let coords = voxel_coords([d, h, w], &views.device()).expand([b, COORD_CHANNELS, d, h, w]);
        (1..v).fold(view(0), |state, i| gru.forward(Tensor::cat(vec![view(i), coords.clone()], 1), state))
    }
}

impl ConvGru {
    /// One GRU step.
    ///
    /// # Shapes
    /// - `x`: `[B, C + 3, D, H, W]` (view latent, then the (z, y, x) coordinates, as the original)
    /// - `state`: `[B, C, D, H, W]`; output: the new state, same shape
    pub fn forward(&self, x: Tensor<5>, state: Tensor<5>) -> Tensor<5> {
        let input = Tensor::cat(vec![x.clone(), state.clone()], 1); // [B, 2C + 3, D, H, W]
        let update = sigmoid(self.update_gate.forward(input.clone())); // [B, C, D, H, W]
        let reset = sigmoid(self.reset_gate.forward(input));
        let candidate = self.out_gate.forward(Tensor::cat(vec![x, state.clone() * reset], 1));
        state * update.clone().neg().add_scalar(1.0) + candidate * update
    }
}

/// Normalised voxel coordinates as channels (z, y, x), each on `linspace(−1, 1, n)` of its axis
/// (original `recon/utils.py: get_normalized_voxel_coords`).
///
/// # Shapes
/// - output: `[1, 3, D, H, W]`
fn voxel_coords(dims: [usize; 3], device: &Device) -> Tensor<5> {
    let [d, h, w] = dims;
    let xyz = voxel_lattice(dims, |i, n| linspace(-1.0, 1.0, i, n), device); // [1, D·H·W, 3] (x, y, z)
    xyz.reshape([1, d, h, w, 3]).permute([0, 4, 1, 2, 3]).flip([1]) // [1, 3, D, H, W] (z, y, x)
}

#[cfg(test)]
mod tests {
    use burn::module::Param;
    use burn::tensor::Distribution;

    use super::*;

    const SHAPE: [usize; 6] = [2, 3, 4, 3, 4, 5];

    fn views(device: &Device) -> Tensor<6> {
        device.seed(1);
        Tensor::random(SHAPE, Distribution::Normal(0.0, 1.0), device)
    }

    fn max_diff(a: Tensor<5>, b: Tensor<5>) -> f32 {
        (a - b).abs().max().into_scalar::<f32>()
    }

    fn gru(device: &Device) -> Fusion {
        device.seed(2);
        FusionConfig::new(SHAPE[2], FusionKind::Gru).init(device)
    }

    /// Views with view `i` and `j` exchanged.
    fn swapped(views: Tensor<6>, i: usize, j: usize) -> Tensor<6> {
        let view = |k: usize| views.clone().narrow(1, k, 1);
        let order: Vec<_> = (0..SHAPE[1])
            .map(|k| {
                if k == i {
                    view(j)
                } else if k == j {
                    view(i)
                } else {
                    view(k)
                }
            })
            .collect();
        Tensor::cat(order, 1)
    }

    #[test]
    fn mean_of_identical_views_is_the_view_and_order_free() {
        let device = Device::flex();
        let mean = FusionConfig::new(SHAPE[2], FusionKind::Mean).init(&device);
        assert!(mean.gru.is_none());
        let [b, v, c, d, h, w] = SHAPE;
        let one = Tensor::<5>::random([b, c, d, h, w], Distribution::Normal(0.0, 1.0), &device);
        let same = one.clone().unsqueeze_dim::<6>(1).expand(SHAPE);
        assert!(max_diff(mean.forward(same), one) < 1e-6);
        let x = views(&device);
        let by_hand =
            (x.clone().narrow(1, 0, 1) + x.clone().narrow(1, 1, 1) + x.clone().narrow(1, 2, 1)).div_scalar(v as f64);
        let fused = mean.forward(x.clone());
        assert!(max_diff(fused.clone(), by_hand.reshape([b, c, d, h, w])) < 1e-5);
        assert!(max_diff(fused, mean.forward(swapped(x, 0, 2))) < 1e-5);
    }

    #[test]
    fn gru_with_one_view_returns_it_and_keeps_the_shape() {
        let device = Device::flex();
        let fusion = gru(&device);
        let [b, _, c, d, h, w] = SHAPE;
        let x = views(&device);
        let first = x.clone().narrow(1, 0, 1);
        assert_eq!(max_diff(fusion.forward(first.clone()), first.reshape([b, c, d, h, w])), 0.0);
        assert_eq!(fusion.forward(x).dims(), [b, c, d, h, w]);
    }

    #[test]
    fn gru_is_order_sensitive() {
        let device = Device::flex();
        let fusion = gru(&device);
        let x = views(&device);
        let fused = fusion.forward(x.clone());
        assert!(max_diff(fused.clone(), fusion.forward(swapped(x.clone(), 1, 2))) > 1e-2);
        assert!(max_diff(fused, fusion.forward(swapped(x, 0, 1))) > 1e-2);
    }

    #[test]
    fn gru_update_gate_blends_state_and_candidate() {
        let device = Device::flex();
        let mut fusion = gru(&device);
        let [b, _, c, d, h, w] = SHAPE;
        let cell = fusion.gru.as_mut().expect("gru");
        // Out gate: zero weights, bias 0.7 → candidate c = 0.7 everywhere.
        cell.out_gate.weight = Param::from_tensor(cell.out_gate.weight.val().zeros_like());
        cell.out_gate.bias = Param::from_tensor(Tensor::full([c], 0.7, &device));
        let set_update = |fusion: &mut Fusion, bias: f32| {
            let gate = &mut fusion.gru.as_mut().expect("gru").update_gate;
            gate.weight = Param::from_tensor(gate.weight.val().zeros_like());
            gate.bias = Param::from_tensor(Tensor::full([c], bias, &device));
        };
        let x = views(&device).narrow(1, 0, 2);
        let state = x.clone().narrow(1, 0, 1).reshape([b, c, d, h, w]);
        // u = σ(0) = ½: the mean of state and candidate.
        set_update(&mut fusion, 0.0);
        assert!(max_diff(fusion.forward(x.clone()), state.clone().add_scalar(0.7).div_scalar(2.0)) < 1e-5);
        // u = σ(−30) ≈ 0 keeps the state; u = σ(30) ≈ 1 takes the candidate.
        set_update(&mut fusion, -30.0);
        assert!(max_diff(fusion.forward(x.clone()), state.clone()) < 1e-5);
        set_update(&mut fusion, 30.0);
        assert!(max_diff(fusion.forward(x), state.zeros_like().add_scalar(0.7)) < 1e-5);
    }

    #[test]
    fn gradient_reaches_every_gru_parameter() {
        let device = Device::flex().autodiff();
        let fusion = gru(&device);
        let grads = fusion.forward(views(&device)).powi_scalar(2).sum().backward();
        let cell = fusion.gru.as_ref().expect("gru");
        for (name, gate) in [("update", &cell.update_gate), ("reset", &cell.reset_gate), ("out", &cell.out_gate)] {
            for (part, grad) in [
                ("weight", gate.weight.grad(&grads).map(|g| g.abs().sum())),
                ("bias", gate.bias.grad(&grads).map(|g| g.abs().sum())),
            ] {
                let norm = grad.unwrap_or_else(|| panic!("no gradient for {name}_gate.{part}")).into_scalar::<f32>();
                assert!(norm > 0.0 && norm.is_finite(), "{name}_gate.{part}: |grad| = {norm}");
            }
        }
    }

    #[test]
    fn fusion_kind_is_lowercase_in_config_files() {
        assert_eq!(serde_json::to_string(&FusionKind::Mean).expect("serialises"), "\"mean\"");
        assert_eq!(serde_json::from_str::<FusionKind>("\"gru\"").expect("parses"), FusionKind::Gru);
        assert!(serde_json::from_str::<FusionKind>("\"Gru\"").is_err());
    }

    #[test]
    fn voxel_coords_are_z_y_x_on_linspaces() {
        let device = Device::flex();
        let coords = voxel_coords([2, 3, 5], &device);
        assert_eq!(coords.dims(), [1, 3, 2, 3, 5]);
        let at = |ch: usize, k: usize, j: usize, i: usize| {
            coords.clone().slice([0..1, ch..ch + 1, k..k + 1, j..j + 1, i..i + 1]).into_scalar::<f32>()
        };
        assert_eq!([at(0, 0, 2, 4), at(1, 0, 2, 4), at(2, 0, 2, 4)], [-1.0, 1.0, 1.0]);
        assert_eq!([at(0, 1, 1, 1), at(1, 1, 1, 1), at(2, 1, 1, 1)], [1.0, 0.0, -0.5]);
    }
}
