//! Input-view augmentations (original `datasets/training/pyrender.py`,
//! `augment.add_noise`): colour jitter of the object, a background composited with the clean mask,
//! Gaussian noise or motion blur, and mask noise.
//!
//! Departure from the original: everything runs on the S×S zoom crop instead of the 640×480 frame,
//! so the motion-blur kernel sizes are in crop pixels.

use rand::Rng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use super::background::BackgroundSource;
use super::crop::CroppedView;
use super::masks::MaskNoise;
use super::planar::Planar;

/// Motion-blur line kernel sizes (`augment.add_noise`).
const BLUR_SIZES: [usize; 6] = [3, 5, 7, 9, 11, 15];

/// Augmentation settings; the defaults are the shipped `train.sh` values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AugmentConfig {
    /// Augment input views at all (false: input views equal the clean ones).
    pub enabled: bool,
    /// Object colour jitter (`ColorJitter(0.1, 0.1, 0.05, 0.05)`).
    pub color_jitter: ColorJitter,
    /// Probability of Gaussian noise; otherwise motion blur (0.8).
    pub gaussian_p: f32,
    /// The Gaussian noise σ is drawn from U(0, noise_level) (0.05).
    pub noise_level: f32,
    /// Probability that a view's mask gets [`MaskNoise`] (`mask_noise_p`, 0.25).
    pub mask_noise_p: f32,
    /// The mask-noise operations.
    pub mask_noise: MaskNoise,
    /// Where backgrounds come from (the original: MS-COCO images).
    pub background: BackgroundSource,
}

impl Default for AugmentConfig {
    fn default() -> Self {
        AugmentConfig {
            enabled: true,
            color_jitter: ColorJitter::OBJECT,
            gaussian_p: 0.8,
            noise_level: 0.05,
            mask_noise_p: 0.25,
            mask_noise: MaskNoise::default(),
            background: BackgroundSource::Procedural,
        }
    }
}

/// torchvision `ColorJitter`: factors drawn from U(1 − x, 1 + x) (hue shift from U(−h, h) turns),
/// the four adjustments applied in a random order, clamped to [0, 1] after each.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ColorJitter {
    /// Brightness jitter.
    pub brightness: f32,
    /// Contrast jitter (blend with the mean grey level).
    pub contrast: f32,
    /// Saturation jitter (blend with each pixel's grey level).
    pub saturation: f32,
    /// Hue jitter, turns (at most 0.5).
    pub hue: f32,
}

impl ColorJitter {
    /// The object jitter `ColorJitter(0.1, 0.1, 0.05, 0.05)`.
    pub const OBJECT: ColorJitter = ColorJitter { brightness: 0.1, contrast: 0.1, saturation: 0.05, hue: 0.05 };
    /// The background jitter `ColorJitter(0.2, 0.2, 0.1, 0.1)`.
    pub const BACKGROUND: ColorJitter = ColorJitter { brightness: 0.2, contrast: 0.2, saturation: 0.1, hue: 0.1 };

    /// Jitters a `[3, H, W]` image in [0, 1] in place.
    pub fn apply<R: Rng + ?Sized>(&self, img: &mut Planar, rng: &mut R) {
        let mut order = [0, 1, 2, 3];
        order.shuffle(rng);
        for op in order {
            match op {
                0 => scale(img, factor(rng, self.brightness), |_| 0.0),
                1 => {
                    let mean = (0..img.area()).map(|i| gray(img, i)).sum::<f32>() / img.area() as f32;
                    scale(img, factor(rng, self.contrast), |_| mean)
                }
                2 => {
                    let grays: Vec<f32> = (0..img.area()).map(|i| gray(img, i)).collect();
                    scale(img, factor(rng, self.saturation), |i| grays[i])
                }
                _ => shift_hue(img, rng.random_range(-self.hue..=self.hue)),
            }
        }
    }
}

/// A jitter factor from U(max(0, 1 − x), 1 + x).
fn factor<R: Rng + ?Sized>(rng: &mut R, x: f32) -> f32 {
    rng.random_range((1.0 - x).max(0.0)..=1.0 + x)
}

/// ITU-R 601 luma of pixel `i` (torchvision `rgb_to_grayscale`).
fn gray(img: &Planar, i: usize) -> f32 {
    let a = img.area();
    0.299 * img.data[i] + 0.587 * img.data[a + i] + 0.114 * img.data[2 * a + i]
}

/// `c ← clamp(f · c + (1 − f) · base(pixel), 0, 1)` for every channel.
fn scale(img: &mut Planar, f: f32, base: impl Fn(usize) -> f32) {
    let a = img.area();
    for (j, v) in img.data.iter_mut().enumerate() {
        *v = (f * *v + (1.0 - f) * base(j % a)).clamp(0.0, 1.0);
    }
}

/// Rotates every pixel's hue by `shift` turns (HSV round trip).
fn shift_hue(img: &mut Planar, shift: f32) {
    let a = img.area();
    for i in 0..a {
        let (r, g, b) = (img.data[i], img.data[a + i], img.data[2 * a + i]);
        let max = r.max(g).max(b);
        let delta = max - r.min(g).min(b);
        if delta <= 0.0 {
            continue;
        }
        let h = if max == r {
            ((g - b) / delta).rem_euclid(6.0)
        } else if max == g {
            (b - r) / delta + 2.0
        } else {
            (r - g) / delta + 4.0
        };
        let h = (h / 6.0 + shift).rem_euclid(1.0) * 6.0;
        let channel = |n: f32| {
            let k = (n + h) % 6.0;
            max - delta * (k.min(4.0 - k).clamp(0.0, 1.0))
        };
        img.data[i] = channel(5.0);
        img.data[a + i] = channel(3.0);
        img.data[2 * a + i] = channel(1.0);
    }
}

/// A standard normal sample (Box–Muller).
fn gaussian<R: Rng + ?Sized>(rng: &mut R) -> f32 {
    let u1 = 1.0 - rng.random::<f32>();
    let u2 = rng.random::<f32>();
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// `augment.add_noise`: with probability `gaussian_p` Gaussian noise of σ ~ U(0, level), clamped to
/// [0, 1]; otherwise a horizontal or vertical motion-blur line kernel (edges clamped).
fn add_noise<R: Rng + ?Sized>(img: &mut Planar, gaussian_p: f32, level: f32, rng: &mut R) {
    if rng.random::<f32>() < gaussian_p {
        let sigma = level * rng.random::<f32>();
        for v in &mut img.data {
            *v = (*v + sigma * gaussian(rng)).clamp(0.0, 1.0);
        }
    } else {
        let size = BLUR_SIZES[rng.random_range(0..BLUR_SIZES.len())];
        motion_blur(img, size, rng.random());
    }
}

/// Averages each pixel with its `size − 1` neighbours along one axis (a line kernel).
fn motion_blur(img: &mut Planar, size: usize, horizontal: bool) {
    let (w, h) = (img.width, img.height);
    let half = (size / 2) as isize;
    for c in 0..img.channels {
        let src = img.plane(c).to_vec();
        let dst = img.plane_mut(c);
        for y in 0..h {
            for x in 0..w {
                let sum: f32 = (-half..=half)
                    .map(|d| match horizontal {
                        true => src[y * w + (x as isize + d).clamp(0, w as isize - 1) as usize],
                        false => src[(y as isize + d).clamp(0, h as isize - 1) as usize * w + x],
                    })
                    .sum();
                dst[y * w + x] = sum / size as f32;
            }
        }
    }
}

/// The augmented colour (in [0, 1]) and mask (in {0, 1}) of one input view: object jitter, the
/// `background` composited with the clean mask, noise or blur, then mask noise with `mask_noise_p`.
pub fn augment_input<R: Rng>(
    view: &CroppedView,
    config: &AugmentConfig,
    background: Option<&Planar>,
    rng: &mut R,
) -> (Planar, Planar) {
    let mut color = view.color.clone();
    config.color_jitter.apply(&mut color, rng);
    if let Some(bg) = background {
        let m = view.mask.plane(0);
        let a = color.area();
        for (j, v) in color.data.iter_mut().enumerate() {
            *v = m[j % a] * *v + (1.0 - m[j % a]) * bg.data[j];
        }
    }
    add_noise(&mut color, config.gaussian_p, config.noise_level, rng);
    let mask = match rng.random::<f32>() < config.mask_noise_p {
        true => config.mask_noise.apply(&view.mask, rng),
        false => view.mask.clone(),
    };
    (color, mask)
}

#[cfg(test)]
mod tests {
    use latentfusion_core::seed;

    use super::*;

    fn test_image() -> Planar {
        let (w, h) = (12, 10);
        let data = (0..3 * w * h).map(|i| ((i * 37) % 101) as f32 / 100.0).collect();
        Planar { channels: 3, width: w, height: h, data }
    }

    #[test]
    fn jitter_and_noise_are_seeded_and_stay_in_range() {
        let run = |s: u64| {
            let mut img = test_image();
            let mut rng = seed::rng(s, &[]);
            ColorJitter::BACKGROUND.apply(&mut img, &mut rng);
            add_noise(&mut img, 0.5, 0.05, &mut rng);
            img
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
        for s in 0..20 {
            let img = run(s);
            assert!(img.data.iter().all(|v| (0.0..=1.0).contains(v)), "seed {s}");
            assert_ne!(img, test_image(), "seed {s} changed nothing");
        }
    }

    #[test]
    fn hue_shift_by_a_third_turn_permutes_the_channels() {
        let mut img = Planar { channels: 3, width: 1, height: 1, data: vec![0.9, 0.2, 0.1] };
        shift_hue(&mut img, 1.0 / 3.0);
        // Red-ish → green-ish: (r, g, b) becomes (b, r, g).
        for (got, want) in img.data.iter().zip([0.1, 0.9, 0.2]) {
            assert!((got - want).abs() < 1e-5, "{:?}", img.data);
        }
        let mut grey = Planar { channels: 3, width: 1, height: 1, data: vec![0.4; 3] };
        shift_hue(&mut grey, 0.2);
        assert_eq!(grey.data, vec![0.4; 3]);
    }

    #[test]
    fn motion_blur_averages_along_one_axis() {
        // A single bright column: horizontal blur spreads it over `size` columns, vertical leaves it.
        let mut img = Planar::zeros(1, 9, 4);
        for y in 0..4 {
            img.data[y * 9 + 4] = 1.0;
        }
        let mut vertical = img.clone();
        motion_blur(&mut vertical, 5, false);
        assert_eq!(vertical, img);
        motion_blur(&mut img, 5, true);
        for x in 0..9 {
            let want = if (2..=6).contains(&x) { 0.2 } else { 0.0 };
            assert!((img.data[9 + x] - want).abs() < 1e-6, "column {x}: {}", img.data[9 + x]);
        }
    }
}
