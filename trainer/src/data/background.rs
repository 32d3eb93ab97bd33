//! Backgrounds for input views (the original composites one MS-COCO image
//! per sample with `ColorJitter(0.2, 0.2, 0.1, 0.1)`, random flips and a random crop): images from a
//! folder, read with the `image` crate, or procedural smooth noise and gradients.
//!
//! Simplified against the original: each view takes a random square crop (side 50–100 % of the
//! image's shorter side) of the sample's image, resampled to S×S, instead of zooming a 640×480 crop.

use std::path::{Path, PathBuf};

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::DataError;
use super::augment::ColorJitter;
use super::planar::{Filter, Planar, resample};
use latentfusion_core::Viewport;

/// Where backgrounds come from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BackgroundSource {
    /// Black (the renderer's background).
    None,
    /// Smooth value noise or linear gradients of random colours.
    Procedural,
    /// PNG/JPEG images of this folder (not recursive).
    Folder(PathBuf),
}

/// Loaded background settings: the image list of a folder, or a procedural/no background.
#[derive(Clone, Debug)]
pub enum Backgrounds {
    /// No background.
    None,
    /// Procedural backgrounds.
    Procedural,
    /// Image files, sorted by path.
    Images(Vec<PathBuf>),
}

/// The background of one sample: an image is decoded once and cropped per view.
#[derive(Clone, Debug)]
pub enum SampleBackground {
    /// No background.
    None,
    /// A fresh procedural background per view.
    Procedural,
    /// The sample's decoded image, `[3, H, W]` in [0, 1].
    Image(Planar),
}

impl Backgrounds {
    /// Lists the images of a folder source; errors if the folder cannot be read or holds no image.
    pub fn load(source: &BackgroundSource) -> Result<Backgrounds, DataError> {
        match source {
            BackgroundSource::None => Ok(Backgrounds::None),
            BackgroundSource::Procedural => Ok(Backgrounds::Procedural),
            BackgroundSource::Folder(dir) => list_images(dir).map(Backgrounds::Images),
        }
    }

    /// Picks (and decodes) the background of one sample.
    pub fn for_sample<R: Rng>(&self, rng: &mut R) -> Result<SampleBackground, DataError> {
        match self {
            Backgrounds::None => Ok(SampleBackground::None),
            Backgrounds::Procedural => Ok(SampleBackground::Procedural),
            Backgrounds::Images(files) => {
                let path = &files[rng.random_range(0..files.len())];
                let image =
                    image::open(path).map_err(|source| DataError::BackgroundImage { path: path.clone(), source })?;
                Ok(SampleBackground::Image(Planar::from_rgb(&image.to_rgb8())))
            }
        }
    }
}

fn list_images(dir: &Path) -> Result<Vec<PathBuf>, DataError> {
    let err = |reason: String| DataError::BackgroundFolder { path: dir.to_path_buf(), reason };
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| err(e.to_string()))? {
        let path = entry.map_err(|e| err(e.to_string()))?.path();
        let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
        if matches!(ext.as_deref(), Some("png" | "jpg" | "jpeg")) {
            files.push(path);
        }
    }
    if files.is_empty() {
        return Err(err("no .png, .jpg or .jpeg image in it".into()));
    }
    files.sort();
    Ok(files)
}

impl SampleBackground {
    /// One view's `[3, size, size]` background in [0, 1], or `None` for no background.
    pub fn draw<R: Rng>(&self, size: usize, rng: &mut R) -> Option<Planar> {
        match self {
            SampleBackground::None => None,
            SampleBackground::Procedural if rng.random::<bool>() => Some(value_noise(size, rng)),
            SampleBackground::Procedural => Some(gradient(size, rng)),
            SampleBackground::Image(img) => Some(image_crop(img, size, rng)),
        }
    }
}

/// A random square crop with random horizontal/vertical flips and `ColorJitter::BACKGROUND`.
fn image_crop<R: Rng>(img: &Planar, size: usize, rng: &mut R) -> Planar {
    let (w, h) = (img.width as f32, img.height as f32);
    let side = w.min(h) * rng.random_range(0.5..=1.0);
    let (x0, y0) = (rng.random_range(0.0..=w - side), rng.random_range(0.0..=h - side));
    let mut region = Viewport { x0, y0, x1: x0 + side, y1: y0 + side };
    // A box with swapped edges samples the mirror image.
    if rng.random::<bool>() {
        (region.x0, region.x1) = (region.x1, region.x0);
    }
    if rng.random::<bool>() {
        (region.y0, region.y1) = (region.y1, region.y0);
    }
    let mut out = resample(img, &region, size, size, Filter::Bilinear);
    ColorJitter::BACKGROUND.apply(&mut out, rng);
    out
}

/// A random colour per node of a 2–6 node grid, bilinearly interpolated between the node centres.
fn value_noise<R: Rng>(size: usize, rng: &mut R) -> Planar {
    let g = rng.random_range(2..=6);
    let grid = Planar { channels: 3, width: g, height: g, data: (0..3 * g * g).map(|_| rng.random()).collect() };
    let inner = Viewport { x0: 0.5, y0: 0.5, x1: g as f32 - 0.5, y1: g as f32 - 0.5 };
    resample(&grid, &inner, size, size, Filter::Bilinear)
}

/// A linear blend between two random colours along a random direction.
fn gradient<R: Rng>(size: usize, rng: &mut R) -> Planar {
    let (c0, c1): ([f32; 3], [f32; 3]) = (rng.random(), rng.random());
    let (s, c) = rng.random_range(0.0..std::f32::consts::TAU).sin_cos();
    let mut out = Planar::zeros(3, size, size);
    let area = out.area();
    for i in 0..area {
        let (x, y) = (((i % size) as f32 + 0.5) / size as f32 - 0.5, ((i / size) as f32 + 0.5) / size as f32 - 0.5);
        let t = (0.5 + c * x + s * y).clamp(0.0, 1.0);
        for ch in 0..3 {
            out.data[ch * area + i] = c0[ch] + t * (c1[ch] - c0[ch]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use image::{Rgb, RgbImage};
    use latentfusion_core::seed;

    use super::*;

    fn in_unit_range(p: &Planar) -> bool {
        p.data.iter().all(|v| (0.0..=1.0).contains(v))
    }

    #[test]
    fn folder_backgrounds_are_seeded_crops_of_the_images() {
        let dir = tempfile::tempdir().unwrap();
        RgbImage::from_fn(40, 30, |x, y| Rgb([(x * 6) as u8, (y * 8) as u8, 90]))
            .save(dir.path().join("a.png"))
            .unwrap();
        std::fs::write(dir.path().join("notes.txt"), "not an image").unwrap();
        let bgs = Backgrounds::load(&BackgroundSource::Folder(dir.path().into())).unwrap();
        assert!(matches!(&bgs, Backgrounds::Images(f) if f.len() == 1));
        let draw = |s| {
            let mut rng = seed::rng(s, &[]);
            bgs.for_sample(&mut rng).unwrap().draw(16, &mut rng).unwrap()
        };
        let a = draw(1);
        assert_eq!((a.channels, a.width, a.height), (3, 16, 16));
        assert!(in_unit_range(&a));
        assert_eq!(a, draw(1));
        assert_ne!(a, draw(2));
        // A corrupt image is an error naming it; an image-less folder is an error naming the folder.
        std::fs::write(dir.path().join("b.png"), "garbage").unwrap();
        let bgs = Backgrounds::load(&BackgroundSource::Folder(dir.path().into())).unwrap();
        let errs: Vec<String> =
            (0..32).filter_map(|s| bgs.for_sample(&mut seed::rng(s, &[])).err().map(|e| e.to_string())).collect();
        assert!(!errs.is_empty() && errs.iter().all(|e| e.contains("b.png")), "{errs:?}");
        let empty = tempfile::tempdir().unwrap();
        let err = Backgrounds::load(&BackgroundSource::Folder(empty.path().into())).unwrap_err().to_string();
        assert!(err.contains(&empty.path().display().to_string()), "{err}");
    }

    #[test]
    fn procedural_backgrounds_are_smooth_varied_and_in_range() {
        let mut varied = 0;
        for s in 0..20 {
            let mut rng = seed::rng(s, &[]);
            let bg = SampleBackground::Procedural.draw(24, &mut rng).unwrap();
            assert!(in_unit_range(&bg), "seed {s}");
            let red = bg.plane(0);
            let (lo, hi) = red.iter().fold((1f32, 0f32), |(l, h), &v| (l.min(v), h.max(v)));
            varied += usize::from(hi - lo > 0.05);
            // Smooth: neighbouring pixels differ by far less than the full range.
            let step = red.chunks(24).flat_map(|row| row.windows(2).map(|w| (w[1] - w[0]).abs())).fold(0.0, f32::max);
            assert!(step < 0.3, "seed {s}: step {step}");
        }
        assert!(varied >= 15, "{varied}");
        assert!(SampleBackground::None.draw(8, &mut seed::rng(0, &[])).is_none());
    }

    #[test]
    fn shared_photographs_load_as_backgrounds() {
        let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data/textures"));
        if !dir.exists() {
            eprintln!("skipping: {} is absent", dir.display());
            return;
        }
        let bgs = Backgrounds::load(&BackgroundSource::Folder(dir.into())).unwrap();
        for s in 0..3 {
            let mut rng = seed::rng(s, &[]);
            let bg = bgs.for_sample(&mut rng).unwrap().draw(32, &mut rng).unwrap();
            assert!(in_unit_range(&bg));
            let mean = bg.data.iter().sum::<f32>() / bg.data.len() as f32;
            assert!(mean > 0.02 && mean < 0.98, "seed {s}: a photograph is not uniform black or white ({mean})");
        }
    }
}
