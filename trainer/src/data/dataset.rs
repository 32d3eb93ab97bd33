//! The dataset of objects over the readable shards of a directory (docs/shards.md): random access
//! through the shard indexes, distinct input and target views per sample, zoom and normalisation,
//! input augmentations, and a held-out split by key hash.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use latentfusion_core::hash::fnv1a;
use latentfusion_core::shard::{ShardFolder, ShardReader, SkippedShard};
use latentfusion_core::{Intrinsics, seed};
use rand::Rng;

use super::augment::augment_input;
use super::background::Backgrounds;
use super::crop::{CroppedView, NetView, zoom};
use super::{DataConfig, DataError};

/// One object of a shard.
#[derive(Clone, Debug)]
struct ObjectRef {
    shard: usize,
    key: String,
    views: usize,
}

/// The objects of all readable shards of a directory, with the preprocessing settings.
#[derive(Clone, Debug)]
pub struct ShardDataset {
    shards: Arc<[ShardReader]>,
    skipped: Arc<[SkippedShard]>,
    objects: Vec<ObjectRef>,
    config: DataConfig,
    backgrounds: Backgrounds,
}

/// How many objects [`ShardDataset::split`] holds out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Holdout {
    /// This fraction of the objects (rounded), in [0, 1].
    Fraction(f64),
    /// This many objects (at most all).
    Count(usize),
}

/// One object's views, ready to batch.
#[derive(Clone, Debug)]
pub struct Sample {
    /// The object key.
    pub key: String,
    /// Augmented input views (the clean ones when augmentation is off).
    pub input: Vec<NetView>,
    /// The same input views without augmentation.
    pub input_clean: Vec<NetView>,
    /// Target views (never augmented).
    pub target: Vec<NetView>,
}

impl ShardDataset {
    /// Opens every shard of `dir` with [`open_shards`] (a lost index rebuilt, unreadable shards
    /// skipped with a warning and kept in [`ShardDataset::skipped`]) with the default [`DataConfig`].
    pub fn open(dir: &Path) -> Result<ShardDataset, DataError> {
        let ShardFolder { readers: shards, skipped } = open_shards(dir)?;
        let objects = shards
            .iter()
            .enumerate()
            .flat_map(|(s, r)| {
                r.objects().iter().map(move |o| ObjectRef { shard: s, key: o.key.clone(), views: o.views })
            })
            .collect();
        let config = DataConfig::default();
        let backgrounds = Backgrounds::load(&config.augment.background)?;
        Ok(ShardDataset { shards: shards.into(), skipped: skipped.into(), objects, config, backgrounds })
    }

    /// The shards of the folder that could not be read and were skipped, for the run's summary.
    pub fn skipped(&self) -> &[SkippedShard] {
        &self.skipped
    }

    /// The same objects with another configuration (checked; a background folder is listed).
    pub fn with_config(self, config: DataConfig) -> Result<ShardDataset, DataError> {
        check_config(&config)?;
        let backgrounds = Backgrounds::load(&config.augment.background)?;
        Ok(ShardDataset { config, backgrounds, ..self })
    }

    /// The preprocessing settings.
    pub fn config(&self) -> &DataConfig {
        &self.config
    }

    /// Number of objects.
    pub fn len(&self) -> usize {
        self.objects.len()
    }

    /// Whether there are no objects (possible after a split).
    pub fn is_empty(&self) -> bool {
        self.objects.is_empty()
    }

    /// Key of object `i`.
    pub fn key(&self, i: usize) -> &str {
        &self.objects[i].key
    }

    /// Splits into (training, held out): the held-out objects are those with the smallest
    /// hash of (seed, key), so the split depends only on the keys and the seed. Both keep shard order.
    pub fn split(&self, holdout: Holdout, seed: u64) -> Result<(ShardDataset, ShardDataset), DataError> {
        let n = self.objects.len();
        let count = match holdout {
            Holdout::Fraction(f) if (0.0..=1.0).contains(&f) => (f * n as f64).round() as usize,
            Holdout::Fraction(f) => {
                let reason = format!("holdout fraction {f} is not in [0, 1]");
                return Err(DataError::Config { field: "holdout", reason });
            }
            Holdout::Count(c) => c.min(n),
        };
        let mut order: Vec<(u64, usize)> =
            self.objects.iter().enumerate().map(|(i, o)| (seed::derive(seed, &[fnv1a(o.key.as_bytes())]), i)).collect();
        order.sort_unstable();
        let mut held = vec![false; n];
        order.iter().take(count).for_each(|&(_, i)| held[i] = true);
        let part = |want: bool| ShardDataset {
            objects: self.objects.iter().zip(&held).filter(|(_, h)| **h == want).map(|(o, _)| o.clone()).collect(),
            ..self.clone()
        };
        Ok((part(false), part(true)))
    }

    /// Object `i` with `input_views` + `target_views` distinct views drawn from `rng`, zoomed,
    /// normalised, and the input views augmented (one background per sample).
    pub fn get<R: Rng>(&self, i: usize, rng: &mut R) -> Result<Sample, DataError> {
        let object = &self.objects[i];
        let reader = &self.shards[object.shard];
        self.check_object(object)?;
        let (n_in, needed) = (self.config.input_views, self.config.input_views + self.config.target_views);
        let picks = rand::seq::index::sample(rng, object.views, needed).into_vec();
        let augment = &self.config.augment;
        let background = if augment.enabled { Some(self.backgrounds.for_sample(rng)?) } else { None };
        let mut sample = Sample { key: object.key.clone(), input: vec![], input_clean: vec![], target: vec![] };
        for (j, &v) in picks.iter().enumerate() {
            let view = self.load_view(reader, &object.key, v)?;
            let clean = NetView::clean(&view);
            if j >= n_in {
                sample.target.push(clean);
                continue;
            }
            let input = match &background {
                Some(bg) => {
                    let bg = bg.draw(self.config.size as usize, rng);
                    let (color, mask) = augment_input(&view, augment, bg.as_ref(), rng);
                    NetView::normalize(&view, &color, &mask)
                }
                None => clean.clone(),
            };
            sample.input.push(input);
            sample.input_clean.push(clean);
        }
        Ok(sample)
    }

    /// Views of all objects together.
    pub fn views(&self) -> usize {
        self.objects.iter().map(|o| o.views).sum()
    }

    /// Whether every object has the input + target views a sample needs (the error of the first
    /// that has not, as [`ShardDataset::get`] would return it).
    pub fn check_views(&self) -> Result<(), DataError> {
        self.objects.iter().try_for_each(|o| self.check_object(o))
    }

    fn check_object(&self, object: &ObjectRef) -> Result<(), DataError> {
        let needed = self.config.input_views + self.config.target_views;
        if object.views < needed {
            let (shard, key) = (self.shards[object.shard].tar_path().to_path_buf(), object.key.clone());
            return Err(DataError::TooFewViews { shard, key, views: object.views, needed });
        }
        Ok(())
    }

    /// Reads and zooms one view (a crop-mode view with the full-frame K of its camera JSON).
    fn load_view(&self, reader: &ShardReader, key: &str, v: usize) -> Result<CroppedView, DataError> {
        load_cropped_view(reader, key, v, self.config.size, self.config.camera_dist())
    }

    /// The shard files, in order.
    pub fn shard_paths(&self) -> Vec<PathBuf> {
        self.shards.iter().map(|r| r.tar_path().to_path_buf()).collect()
    }
}

/// Opens every shard of `dir` ([`ShardFolder`], docs/shards.md): a missing index is rebuilt from
/// the tar, and every shard that cannot be read is skipped with a warning naming it and the reason
/// (callers list [`ShardFolder::skipped`] in their summaries). A folder without a readable shard is
/// an error.
pub fn open_shards(dir: &Path) -> Result<ShardFolder, DataError> {
    let folder = ShardFolder::open(dir)?;
    for reader in folder.readers.iter().filter(|r| r.index_rebuilt()) {
        tracing::warn!(shard = %reader.tar_path().display(), "index file missing: rebuilt from the tar");
    }
    for skipped in &folder.skipped {
        tracing::warn!(shard = %skipped.path.display(), reason = %skipped.reason, "unreadable shard skipped");
    }
    if folder.readers.is_empty() {
        return Err(DataError::NoShards { dir: dir.to_path_buf(), skipped: folder.skipped.len() });
    }
    Ok(folder)
}

/// Checks the values a config deserialiser cannot.
fn check_config(config: &DataConfig) -> Result<(), DataError> {
    let bad = |field, reason: &str| Err(DataError::Config { field, reason: reason.into() });
    let a = &config.augment;
    let probabilities = [a.gaussian_p, a.mask_noise_p, a.mask_noise.add_p, a.mask_noise.cut_p, a.mask_noise.ellipses_p];
    let jitter = [a.color_jitter.brightness, a.color_jitter.contrast, a.color_jitter.saturation, a.color_jitter.hue];
    if config.size == 0 {
        bad("size", "must be positive")
    } else if config.input_views == 0 {
        bad("input_views", "must be positive")
    } else if !config.camera_dist().is_finite() || config.camera_dist() <= 0.0 {
        bad("camera_dist", "must be finite and positive")
    } else if !probabilities.iter().all(|p| (0.0..=1.0).contains(p)) {
        bad("augment", "probabilities must be in [0, 1]")
    } else if !jitter.iter().all(|j| (0.0..=1.0).contains(j)) || a.color_jitter.hue > 0.5 {
        bad("augment.color_jitter", "jitter values must be in [0, 1], hue in [0, 0.5]")
    } else if !(a.noise_level.is_finite() && a.noise_level >= 0.0) {
        bad("augment.noise_level", "must be finite and >= 0")
    } else {
        Ok(())
    }
}

/// View `v` of object `key`, zoomed to `size` x `size` with zoom distance `camera_dist` (clean, no
/// augmentation); a crop-mode view is zoomed with the full-frame K stored in its camera JSON.
pub fn load_cropped_view(
    reader: &ShardReader,
    key: &str,
    v: usize,
    size: u32,
    camera_dist: f32,
) -> Result<CroppedView, DataError> {
    let view = reader.read_view(key, v)?;
    let full_frame = match view.camera.viewport {
        Some(_) => reader.read_camera(key, v)?.full_frame.map(|f| Intrinsics {
            fx: f.k[0][0],
            fy: f.k[1][1],
            cx: f.k[0][2],
            cy: f.k[1][2],
            width: f.width,
            height: f.height,
        }),
        None => None,
    };
    zoom(&view, full_frame, size, camera_dist).map_err(|source| DataError::View {
        shard: reader.tar_path().to_path_buf(),
        key: key.into(),
        view: v,
        source,
    })
}

#[cfg(test)]
mod tests {
    use latentfusion_core::seed;

    use super::super::fixtures::{self, DIST, FULL, SIZE};
    use super::super::{AugmentConfig, BackgroundSource};
    use super::*;

    fn config(augment: bool, input_views: usize, target_views: usize) -> DataConfig {
        let augment = AugmentConfig { enabled: augment, ..AugmentConfig::default() };
        DataConfig { size: SIZE, camera_dist: Some(DIST), input_views, target_views, augment, ..DataConfig::default() }
    }

    #[test]
    fn full_frame_zoom_matches_the_crop_mode_rendering_of_the_same_camera() {
        let dir = tempfile::tempdir().unwrap();
        let poses = [fixtures::pose(0), fixtures::pose(3)];
        let full = poses.map(fixtures::full_view).to_vec();
        let crop = poses.map(|p| fixtures::crop_view(p, SIZE, DIST)).to_vec();
        fixtures::write_shard(dir.path(), 0, &[("full".into(), full, None), ("crop".into(), crop, Some(FULL))]);
        let ds = ShardDataset::open(dir.path()).unwrap().with_config(config(false, 1, 1)).unwrap();
        assert_eq!((ds.len(), ds.key(0), ds.key(1)), (2, "full", "crop"));
        let a = ds.get(0, &mut seed::rng(1, &[])).unwrap();
        let b = ds.get(1, &mut seed::rng(1, &[])).unwrap();
        for (x, y) in a.input.iter().chain(&a.target).zip(b.input.iter().chain(&b.target)) {
            assert_eq!(x.camera.intrinsics, FULL);
            assert_eq!(x.camera.camera_from_object.translation, y.camera.camera_from_object.translation);
            let (vx, vy) = (x.camera.viewport, y.camera.viewport);
            assert!((vx.x0 - vy.x0).abs() < 1e-4 && (vx.y1 - vy.y1).abs() < 1e-4, "{vx:?} {vy:?}");
            assert!(x.mask.contains(&1.0) && x.mask.contains(&-1.0), "the square and the background are both seen");
            let mismatched = x.mask.iter().zip(&y.mask).filter(|(p, q)| p != q).count();
            assert!(mismatched <= 2, "{mismatched} mask pixels differ");
            for (i, (p, q)) in x.color.iter().zip(&y.color).enumerate() {
                let m = i % x.mask.len();
                if x.mask[m] == y.mask[m] {
                    assert!((p - q).abs() <= 2.5 / 255.0, "colour {i}: {p} vs {q}");
                }
            }
            assert!(x.depth.iter().zip(&y.depth).filter(|(p, q)| (*p - *q).abs() > 1e-3).count() <= 2);
            // The square lies at the object-centre depth: normalised depth 0 on the mask, -1 off it.
            assert!(x.depth.iter().zip(&x.mask).all(|(&d, &m)| if m > 0.0 { d.abs() < 1e-3 } else { d == -1.0 }));
        }
    }

    #[test]
    fn samples_have_distinct_seeded_views_and_augmented_inputs() {
        let dir = tempfile::tempdir().unwrap();
        fixtures::write_dataset(dir.path(), 1, 2, 6);
        let ds = ShardDataset::open(dir.path()).unwrap().with_config(config(true, 2, 3)).unwrap();
        let a = ds.get(1, &mut seed::rng(4, &[])).unwrap();
        let again = ds.get(1, &mut seed::rng(4, &[])).unwrap();
        assert_eq!((a.input.len(), a.input_clean.len(), a.target.len()), (2, 2, 3));
        let ts: Vec<_> =
            a.input_clean.iter().chain(&a.target).map(|v| v.camera.camera_from_object.translation).collect();
        for (i, t) in ts.iter().enumerate() {
            assert!(ts[..i].iter().all(|u| u != t), "views repeat: {ts:?}");
        }
        assert_eq!(a.input[0].color, again.input[0].color);
        assert_ne!(a.input[0].color, a.input_clean[0].color, "augmentation did nothing");
        assert!(a.input.iter().flat_map(|v| v.color.iter().chain(&v.mask).chain(&v.depth)).all(|x| x.abs() <= 1.0));
        assert_eq!(a.input[0].depth, a.input_clean[0].depth);
        // Too few views is an error naming the object.
        let greedy = ds.clone().with_config(config(false, 4, 3)).unwrap();
        let err = greedy.get(0, &mut seed::rng(0, &[])).unwrap_err().to_string();
        assert!(err.contains("s0o0") && err.contains("6 views"), "{err}");
    }

    #[test]
    fn a_lost_index_is_rebuilt_unreadable_shards_are_skipped_and_bad_configs_rejected() {
        let dir = tempfile::tempdir().unwrap();
        fixtures::write_dataset(dir.path(), 3, 1, 2);
        // Shard 1 lost its index (rebuilt from the tar); shard 2 is truncated (skipped and reported).
        std::fs::remove_file(dir.path().join("shard-000001.json")).unwrap();
        let tar = dir.path().join("shard-000002.tar");
        let bytes = std::fs::read(&tar).unwrap();
        std::fs::write(&tar, &bytes[..bytes.len() / 2]).unwrap();
        let ds = ShardDataset::open(dir.path()).unwrap();
        assert_eq!((ds.len(), ds.key(1), ds.shard_paths().len()), (2, "s1o0", 2));
        assert_eq!(ds.skipped().len(), 1);
        assert_eq!(ds.skipped()[0].path, tar);
        assert!(ds.skipped()[0].reason.contains("tar_bytes"), "{:?}", ds.skipped());
        let (train, held) = ds.split(Holdout::Count(1), 0).unwrap();
        assert_eq!((train.skipped(), held.skipped()), (ds.skipped(), ds.skipped()), "a split keeps the list");
        let empty = tempfile::tempdir().unwrap();
        assert!(matches!(ShardDataset::open(empty.path()), Err(DataError::NoShards { .. })));
        let mut bad = config(true, 1, 1);
        bad.augment.mask_noise_p = 1.5;
        assert!(matches!(ds.clone().with_config(bad), Err(DataError::Config { field: "augment", .. })));
        let mut folder = config(true, 1, 1);
        folder.augment.background = BackgroundSource::Folder(empty.path().into());
        assert!(matches!(ds.with_config(folder), Err(DataError::BackgroundFolder { .. })));
    }

    #[test]
    fn split_is_deterministic_by_key_and_partitions_the_objects() {
        let dir = tempfile::tempdir().unwrap();
        fixtures::write_dataset(dir.path(), 2, 10, 2);
        let ds = ShardDataset::open(dir.path()).unwrap();
        let keys = |d: &ShardDataset| (0..d.len()).map(|i| d.key(i).to_string()).collect::<Vec<_>>();
        let (train, held) = ds.split(Holdout::Fraction(0.25), 7).unwrap();
        assert_eq!((train.len(), held.len()), (15, 5));
        let (train2, held2) = ds.split(Holdout::Count(5), 7).unwrap();
        assert_eq!((keys(&train), keys(&held)), (keys(&train2), keys(&held2)));
        let mut all = [keys(&train), keys(&held)].concat();
        all.sort();
        let mut want = keys(&ds);
        want.sort();
        assert_eq!(all, want);
        assert_ne!(keys(&held), keys(&ds.split(Holdout::Count(5), 8).unwrap().1), "the seed changes the split");
        assert!(ds.split(Holdout::Fraction(1.5), 0).is_err());
    }
}
