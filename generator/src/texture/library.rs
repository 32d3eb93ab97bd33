//! Where textures come from: a folder of the user's images (MS-COCO `train2017/` in LatentFusion),
//! decoded on demand into a small shared cache, or the built-in procedural textures.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};

use image::imageops::FilterType;
use rand::Rng;

use super::Texture;
use super::procedural::{DEFAULT_TEXTURE_SIZE, ProceduralKind};

/// Images larger than this on their long side are downscaled at load.
const MAX_SIDE: u32 = 1024;
/// Decoded images kept in memory (up to 12 MiB each at `MAX_SIDE`).
const CACHE_CAPACITY: usize = 64;

/// Why a texture folder or file could not be used. Always names the path.
#[derive(Debug, thiserror::Error)]
pub enum TextureError {
    /// The folder does not exist or is not a directory.
    #[error("texture folder {path} does not exist or is not a directory")]
    MissingDir {
        /// Offending folder.
        path: PathBuf,
    },
    /// The folder holds no .png, .jpg or .jpeg file (searched recursively).
    #[error("texture folder {path} holds no .png, .jpg or .jpeg image")]
    NoImages {
        /// Offending folder.
        path: PathBuf,
    },
    /// A folder or file could not be read.
    #[error("texture {path}: {source}")]
    Io {
        /// Offending folder or file.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The file is not a decodable image.
    #[error("texture {path}: {reason}")]
    Decode {
        /// Offending file.
        path: PathBuf,
        /// Decoder message.
        reason: String,
    },
}

/// Decodes an image file (format guessed from its content) to a linear texture, downscaled to at
/// most 1024 texels on the long side (filtered in linear space).
pub fn load_texture(path: &Path) -> Result<Texture, TextureError> {
    let decode = |reason: image::ImageError| TextureError::Decode { path: path.to_owned(), reason: reason.to_string() };
    let reader = image::ImageReader::open(path).map_err(|source| TextureError::Io { path: path.to_owned(), source })?;
    let reader = reader.with_guessed_format().map_err(|source| TextureError::Io { path: path.to_owned(), source })?;
    let image = reader.decode().map_err(decode)?.to_rgb8();
    Ok(downscale(Texture::from_srgb(&image), MAX_SIDE))
}

/// `texture` shrunk (aspect kept, triangle filter) so its long side is at most `max_side`.
fn downscale(texture: Texture, max_side: u32) -> Texture {
    let long = texture.width.max(texture.height);
    if long <= max_side {
        return texture;
    }
    let shrink = |side: u32| ((side as u64 * max_side as u64).div_ceil(long as u64) as u32).max(1);
    let (w, h) = (shrink(texture.width), shrink(texture.height));
    let flat = texture.texels.iter().flat_map(|c| c.to_array()).collect();
    let Some(full) = image::Rgb32FImage::from_raw(texture.width, texture.height, flat) else {
        return texture; // unreachable: the buffer length matches by construction
    };
    let small = image::imageops::resize(&full, w, h, FilterType::Triangle);
    let texels = small.pixels().map(|p| glam::Vec3::from_array(p.0).clamp(glam::Vec3::ZERO, glam::Vec3::ONE));
    Texture::from_texels(w, h, texels.collect())
}

/// Textures to draw from: a folder of images or the built-in procedural ones. `Sync`, so the
/// render threads share one library and its cache.
pub struct TextureLibrary {
    source: Source,
}

enum Source {
    Procedural,
    Folder(Folder),
}

/// An image folder: sorted paths, decoded-image cache and the files that failed to load.
struct Folder {
    dir: PathBuf,
    paths: Vec<PathBuf>,
    cache: Mutex<Cache>,
    failed: Mutex<HashMap<usize, String>>,
}

/// Least-recently-used cache of decoded images keyed by path index.
#[derive(Default)]
struct Cache {
    entries: HashMap<usize, (Arc<Texture>, u64)>,
    clock: u64,
}

impl Cache {
    fn get(&mut self, index: usize) -> Option<Arc<Texture>> {
        self.clock += 1;
        let clock = self.clock;
        self.entries.get_mut(&index).map(|(t, used)| {
            *used = clock;
            t.clone()
        })
    }

    fn insert(&mut self, index: usize, texture: Arc<Texture>) {
        if self.entries.len() >= CACHE_CAPACITY
            && let Some(&oldest) = self.entries.iter().min_by_key(|(_, (_, used))| *used).map(|(i, _)| i)
        {
            self.entries.remove(&oldest);
        }
        self.clock += 1;
        self.entries.insert(index, (texture, self.clock));
    }
}

impl TextureLibrary {
    /// The built-in procedural textures (no folder needed).
    pub fn procedural() -> TextureLibrary {
        TextureLibrary { source: Source::Procedural }
    }

    /// Every .png/.jpg/.jpeg (any case) under `dir`, recursively, in sorted path order. Symbolic
    /// links to files are listed; symbolic links to folders are not followed.
    pub fn from_dir(dir: &Path) -> Result<TextureLibrary, TextureError> {
        if !dir.is_dir() {
            return Err(TextureError::MissingDir { path: dir.to_owned() });
        }
        let mut paths = Vec::new();
        collect_images(dir, &mut paths)?;
        if paths.is_empty() {
            return Err(TextureError::NoImages { path: dir.to_owned() });
        }
        paths.sort();
        let folder = Folder { dir: dir.to_owned(), paths, cache: Mutex::default(), failed: Mutex::default() };
        Ok(TextureLibrary { source: Source::Folder(folder) })
    }

    /// Number of images in the folder (0 for the procedural library).
    pub fn len(&self) -> usize {
        match &self.source {
            Source::Procedural => 0,
            Source::Folder(f) => f.paths.len(),
        }
    }

    /// Whether the library has no image files (true for the procedural library).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// A texture drawn with `rng` and where it came from (for metadata): a fresh 256x256 procedural
    /// texture (`"procedural:<kind>"`), or a uniformly chosen image (its path relative to the folder).
    /// An image that fails to load is warned about once, recorded in [`Self::failures`], and the
    /// next image in path order is tried instead, so the result depends only on `rng` and the files.
    /// `None` once every image has failed.
    pub fn pick(&self, rng: &mut impl Rng) -> Option<(Arc<Texture>, String)> {
        match &self.source {
            Source::Procedural => {
                let kind = ProceduralKind::random(rng);
                Some((Arc::new(kind.generate(rng, DEFAULT_TEXTURE_SIZE)), format!("procedural:{}", kind.name())))
            }
            Source::Folder(f) => {
                let start = rng.random_range(0..f.paths.len());
                (0..f.paths.len()).find_map(|k| f.get((start + k) % f.paths.len()))
            }
        }
    }

    /// The images that could not be loaded so far, with the reason, in path order.
    pub fn failures(&self) -> Vec<(PathBuf, String)> {
        let Source::Folder(f) = &self.source else { return Vec::new() };
        let mut failed: Vec<_> = lock(&f.failed).iter().map(|(&i, why)| (f.paths[i].clone(), why.clone())).collect();
        failed.sort();
        failed
    }
}

impl Folder {
    /// Image `index` and its name from the cache or decoded now; `None` (recorded) if it does not load.
    fn get(&self, index: usize) -> Option<(Arc<Texture>, String)> {
        let path = &self.paths[index];
        let name = path.strip_prefix(&self.dir).unwrap_or(path).display().to_string();
        if let Some(t) = lock(&self.cache).get(index) {
            return Some((t, name));
        }
        if lock(&self.failed).contains_key(&index) {
            return None;
        }
        // Decode outside the locks so threads load different images in parallel.
        match load_texture(path) {
            Ok(t) => {
                let t = Arc::new(t);
                lock(&self.cache).insert(index, t.clone());
                Some((t, name))
            }
            Err(e) => {
                if lock(&self.failed).insert(index, e.to_string()).is_none() {
                    tracing::warn!("{e}; skipped");
                }
                None
            }
        }
    }
}

/// Locks `m`, recovering the data if another thread panicked while holding it.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Appends the image files under `dir` to `out`, descending into real subfolders.
fn collect_images(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), TextureError> {
    let io = |source| TextureError::Io { path: dir.to_owned(), source };
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let entry = entry.map_err(io)?;
        let path = entry.path();
        if entry.file_type().map_err(io)?.is_dir() {
            collect_images(&path, out)?;
        } else if is_image(&path) {
            out.push(path);
        }
    }
    Ok(())
}

fn is_image(path: &Path) -> bool {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or_default();
    ["png", "jpg", "jpeg"].iter().any(|known| ext.eq_ignore_ascii_case(known))
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use image::RgbImage;
    use latentfusion_core::seed;

    /// A folder with a red PNG, a blue upper-case .JPG in a subfolder, a corrupt .png and a text file.
    fn mixed_dir() -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        RgbImage::from_pixel(4, 3, image::Rgb([255, 0, 0])).save(dir.path().join("a.png")).unwrap();
        std::fs::create_dir(dir.path().join("sub")).unwrap();
        RgbImage::from_pixel(8, 8, image::Rgb([0, 0, 255]))
            .save_with_format(dir.path().join("sub/c.JPG"), image::ImageFormat::Jpeg)
            .unwrap();
        std::fs::write(dir.path().join("b.png"), b"\x89PNG\r\n\x1a\nnot really").unwrap();
        std::fs::write(dir.path().join("notes.txt"), b"ignored").unwrap();
        dir
    }

    #[test]
    fn corrupt_images_are_skipped_and_reported() {
        let dir = mixed_dir();
        let lib = TextureLibrary::from_dir(dir.path()).unwrap();
        assert_eq!(lib.len(), 3);
        let (mut red, mut blue) = (0, 0);
        for s in 0..40 {
            let (t, name) = lib.pick(&mut seed::rng(s, &[])).expect("two images load");
            let c = t.texel(0, 0);
            if c.x > 0.9 && c.z < 0.1 && name == "a.png" {
                red += 1;
            } else if c.z > 0.9 && c.x < 0.1 && Path::new(&name) == Path::new("sub/c.JPG") {
                blue += 1;
            }
            let (again, _) = lib.pick(&mut seed::rng(s, &[])).unwrap();
            assert!(*t == *again, "seed {s} not deterministic");
        }
        assert_eq!(red + blue, 40);
        assert!(red > 0 && blue > 0);
        let failures = lib.failures();
        assert_eq!(failures.len(), 1, "{failures:?}");
        assert_eq!(failures[0].0, dir.path().join("b.png"));
        assert!(failures[0].1.contains("b.png"), "{}", failures[0].1);
    }

    #[test]
    fn a_folder_of_corrupt_images_gives_none() {
        let dir = tempfile::tempdir().unwrap();
        for name in ["x.png", "y.jpeg"] {
            std::fs::write(dir.path().join(name), b"garbage").unwrap();
        }
        let lib = TextureLibrary::from_dir(dir.path()).unwrap();
        assert!(lib.pick(&mut seed::rng(0, &[])).is_none());
        assert_eq!(lib.failures().len(), 2);
    }

    #[test]
    fn empty_or_missing_folder_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("readme.txt"), b"no images").unwrap();
        let err = TextureLibrary::from_dir(dir.path()).err().expect("no images");
        assert!(matches!(err, TextureError::NoImages { .. }));
        assert!(err.to_string().contains(&dir.path().display().to_string()), "{err}");
        let missing = dir.path().join("absent");
        let err = TextureLibrary::from_dir(&missing).err().expect("missing");
        assert!(matches!(err, TextureError::MissingDir { .. }) && err.to_string().contains("absent"), "{err}");
    }

    #[test]
    fn procedural_library_draws_fresh_textures() {
        let lib = TextureLibrary::procedural();
        let rng = &mut seed::rng(5, &[]);
        let ((a, a_name), (b, _)) = (lib.pick(rng).unwrap(), lib.pick(rng).unwrap());
        assert!(a_name.starts_with("procedural:"), "{a_name}");
        assert_eq!((a.width(), a.height()), (DEFAULT_TEXTURE_SIZE, DEFAULT_TEXTURE_SIZE));
        assert!(*a != *b);
        assert!(lib.is_empty() && lib.failures().is_empty());
    }

    #[test]
    fn large_images_are_downscaled_keeping_aspect_and_colour() {
        let t = Texture::from_texels(3000, 1000, vec![Vec3::new(0.2, 0.5, 0.9); 3_000_000]);
        let small = downscale(t, MAX_SIDE);
        assert_eq!((small.width(), small.height()), (1024, 342));
        assert!(small.texels().iter().all(|c| (*c - Vec3::new(0.2, 0.5, 0.9)).abs().max_element() < 1e-4));
        let tiny = Texture::from_texels(2, 2, vec![Vec3::ONE; 4]);
        assert!(downscale(tiny.clone(), MAX_SIDE) == tiny);
    }

    #[test]
    fn cache_evicts_the_least_recently_used() {
        let mut cache = Cache::default();
        let t = Arc::new(Texture::from_texels(1, 1, vec![Vec3::ZERO]));
        for i in 0..CACHE_CAPACITY {
            cache.insert(i, t.clone());
        }
        assert!(cache.get(0).is_some()); // 0 is now the most recent, 1 the oldest
        cache.insert(CACHE_CAPACITY, t);
        assert_eq!(cache.entries.len(), CACHE_CAPACITY);
        assert!(cache.get(1).is_none() && cache.get(0).is_some() && cache.get(CACHE_CAPACITY).is_some());
    }

    #[test]
    fn library_is_shareable_across_threads() {
        fn assert_sync<T: Send + Sync>() {}
        assert_sync::<TextureLibrary>();
    }

    #[test]
    fn shared_textures_all_load() {
        let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data/textures"));
        if !dir.is_dir() {
            eprintln!("skipping: {} is absent", dir.display());
            return;
        }
        let lib = TextureLibrary::from_dir(dir).unwrap();
        let Source::Folder(folder) = &lib.source else { unreachable!() };
        for i in 0..lib.len() {
            let (t, _) = folder.get(i).unwrap_or_else(|| panic!("{} does not load", folder.paths[i].display()));
            assert!(t.width() > 0 && t.width().max(t.height()) <= MAX_SIDE);
        }
        assert!(lib.failures().is_empty(), "{:?}", lib.failures());
    }
}
