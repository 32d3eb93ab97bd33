//! The prefetching loader: worker threads decode and preprocess whole batches, worker w builds the
//! batches k ≡ w (mod workers) into its own bounded channel, and the consumer takes them round-robin,
//! so the order never depends on thread timing (as PyTorch's DataLoader). Batch k depends only on
//! (seed, k): its objects are positions k·B .. (k+1)·B of an endless sequence of per-epoch
//! permutations, its sample streams and canonical rotation are derived from (seed, k).

use std::ops::Range;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use glam::Quat;
use latentfusion_core::rotation::random_rotation;
use latentfusion_core::seed;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use super::batch::Batch;
use super::dataset::ShardDataset;
use super::{DataConfig, DataError};

/// Stream tag of the per-epoch object permutations.
const EPOCH_STREAM: u64 = 0x0065_706f_6368; // "epoch"
/// Stream tag of the per-batch canonical orientation (sample streams use tags 0..B).
const ORIENTATION_STREAM: u64 = u64::MAX;

/// Where the loader stands: the number of the next batch it delivers. Saved with checkpoints.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DataCursor {
    /// Index of the next batch.
    pub batch: u64,
}

type Delivery = Result<Batch, DataError>;

/// Which objects of every global batch a process decodes: positions `range` of `of` (data
/// parallelism across processes, each rank its own share of the same global sequence).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Share {
    /// Objects of the global batch.
    pub of: usize,
    /// This process's positions in it.
    pub range: Range<usize>,
}

impl Share {
    /// The whole batch of `objects`.
    pub fn whole(objects: usize) -> Share {
        Share { of: objects, range: 0..objects }
    }
}

/// Builds batch `k` of a run with this seed: `batch_objects` objects, decoded and preprocessed.
/// The loader's workers call this; it is a pure function of its arguments.
pub fn build_batch(dataset: &ShardDataset, batch_objects: usize, seed: u64, k: u64) -> Delivery {
    build_share(dataset, &Share::whole(batch_objects), seed, k)
}

/// The objects `share.range` of batch `k` (of `share.of` objects): exactly those objects of
/// [`build_batch`]'s batch, with `global_objects = share.of`.
pub fn build_share(dataset: &ShardDataset, share: &Share, seed: u64, k: u64) -> Delivery {
    if dataset.is_empty() {
        return Err(DataError::Config { field: "dataset", reason: "no objects to load".into() });
    }
    let n = dataset.len() as u64;
    let first = k * share.of as u64;
    let mut order = (u64::MAX, Vec::new());
    let mut samples = Vec::with_capacity(share.range.len());
    for j in share.range.start as u64..share.range.end as u64 {
        let (e, pos) = ((first + j) / n, ((first + j) % n) as usize);
        if order.0 != e {
            order = (e, epoch_order(dataset.len(), seed, e));
        }
        samples.push(dataset.get(order.1[pos], &mut seed::rng(seed, &[k, j]))?);
    }
    let config: &DataConfig = dataset.config();
    let orientation = if config.random_orientation {
        random_rotation(&mut seed::rng(seed, &[k, ORIENTATION_STREAM]))
    } else {
        Quat::IDENTITY
    };
    Ok(Batch { global_objects: share.of, ..Batch::collate(&samples, config.size as usize, orientation) })
}

/// The object order of epoch `e`: a seeded permutation of 0..n.
fn epoch_order(n: usize, seed: u64, e: u64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut seed::rng(seed, &[EPOCH_STREAM, e]));
    order
}

/// Worker threads with an ordered, bounded prefetch queue. Dropping it stops and joins the workers.
pub struct Loader {
    dataset: Arc<ShardDataset>,
    share: Share,
    workers: usize,
    prefetch: usize,
    seed: u64,
    /// The batch the workers started from.
    start: u64,
    next: u64,
    receivers: Vec<Receiver<Delivery>>,
    stop: Arc<AtomicBool>,
    handles: Vec<JoinHandle<()>>,
    waited: Duration,
}

impl Loader {
    /// Starts `workers` threads that keep about `prefetch` batches of `batch_objects` objects ready
    /// (at least one per worker), from batch 0.
    pub fn new(
        dataset: Arc<ShardDataset>,
        batch_objects: usize,
        workers: usize,
        prefetch: usize,
        seed: u64,
    ) -> Result<Loader, DataError> {
        Self::with_share(dataset, Share::whole(batch_objects), workers, prefetch, seed)
    }

    /// As [`Loader::new`], but each batch holds only the objects `share.range` of the global batch.
    pub fn with_share(
        dataset: Arc<ShardDataset>,
        share: Share,
        workers: usize,
        prefetch: usize,
        seed: u64,
    ) -> Result<Loader, DataError> {
        if dataset.is_empty() || share.range.is_empty() || share.range.end > share.of || workers == 0 {
            let reason = format!(
                "{} objects, share {:?} of {} objects, workers {workers}: all must be positive",
                dataset.len(),
                share.range,
                share.of
            );
            return Err(DataError::Config { field: "loader", reason });
        }
        let mut loader = Loader {
            dataset,
            share,
            workers,
            prefetch,
            seed,
            start: 0,
            next: 0,
            receivers: vec![],
            stop: Arc::new(AtomicBool::new(false)),
            handles: vec![],
            waited: Duration::ZERO,
        };
        loader.spawn(0);
        Ok(loader)
    }

    /// The next batch, in order; blocks while it is not ready (counted in [`Loader::take_wait_time`]).
    /// A batch that failed to load is returned as its error, and the loader moves on to the next.
    pub fn next_batch(&mut self) -> Result<Batch, DataError> {
        let k = self.next;
        let worker = ((k - self.start) % self.workers as u64) as usize;
        let began = Instant::now();
        let delivery = self.receivers[worker].recv();
        self.waited += began.elapsed();
        self.next += 1;
        delivery.map_err(|_| DataError::WorkerStopped { worker, batch: k })?
    }

    /// Where the loader stands (save it to resume).
    pub fn cursor(&self) -> DataCursor {
        DataCursor { batch: self.next }
    }

    /// Restarts the workers at `cursor`: the batches that follow are those an uninterrupted run
    /// delivers from there.
    pub fn seek(&mut self, cursor: DataCursor) {
        self.shutdown();
        self.spawn(cursor.batch);
    }

    /// Time the consumer spent blocked in [`Loader::next_batch`] since the last call.
    pub fn take_wait_time(&mut self) -> Duration {
        std::mem::take(&mut self.waited)
    }

    fn spawn(&mut self, start: u64) {
        (self.start, self.next) = (start, start);
        self.stop = Arc::new(AtomicBool::new(false));
        let capacity = self.prefetch.div_ceil(self.workers).max(1);
        for w in 0..self.workers {
            let (tx, rx) = sync_channel(capacity);
            let job = Job {
                dataset: Arc::clone(&self.dataset),
                share: self.share.clone(),
                seed: self.seed,
                first: start + w as u64,
                stride: self.workers as u64,
                stop: Arc::clone(&self.stop),
            };
            self.receivers.push(rx);
            self.handles.push(std::thread::spawn(move || job.run(tx)));
        }
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // Dropping the receivers wakes workers blocked on a full channel.
        self.receivers.clear();
        for handle in self.handles.drain(..) {
            // A worker that panicked has already reported itself through its closed channel.
            let _ = handle.join();
        }
    }
}

impl Drop for Loader {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// One worker's share: batches first, first + stride, ...
struct Job {
    dataset: Arc<ShardDataset>,
    share: Share,
    seed: u64,
    first: u64,
    stride: u64,
    stop: Arc<AtomicBool>,
}

impl Job {
    fn run(self, tx: SyncSender<Delivery>) {
        let mut k = self.first;
        while !self.stop.load(Ordering::Relaxed) {
            let batch = build_share(&self.dataset, &self.share, self.seed, k);
            if tx.send(batch).is_err() {
                return;
            }
            k += self.stride;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{self, DIST, SIZE};
    use super::super::{AugmentConfig, BackgroundSource};
    use super::*;

    fn dataset(dir: &std::path::Path) -> Arc<ShardDataset> {
        fixtures::write_dataset(dir, 2, 3, 4);
        let augment = AugmentConfig { background: BackgroundSource::Procedural, ..AugmentConfig::default() };
        let config = DataConfig {
            size: SIZE,
            camera_dist: Some(DIST),
            input_views: 2,
            target_views: 1,
            augment,
            ..DataConfig::default()
        };
        Arc::new(ShardDataset::open(dir).unwrap().with_config(config).unwrap())
    }

    fn run(loader: &mut Loader, n: usize) -> Vec<Batch> {
        (0..n).map(|_| loader.next_batch().unwrap()).collect()
    }

    #[test]
    fn order_is_the_same_with_one_and_three_workers() {
        let dir = tempfile::tempdir().unwrap();
        let ds = dataset(dir.path());
        let one = run(&mut Loader::new(Arc::clone(&ds), 4, 1, 2, 11).unwrap(), 5);
        let three = run(&mut Loader::new(Arc::clone(&ds), 4, 3, 5, 11).unwrap(), 5);
        assert_eq!(one, three);
        // 5 batches of 4 = 20 draws over 6 objects: every epoch (6 draws) shows each object once.
        let keys: Vec<&String> = one.iter().flat_map(|b| &b.keys).collect();
        for epoch in keys.chunks(6).filter(|c| c.len() == 6) {
            let mut e = epoch.to_vec();
            e.sort();
            e.dedup();
            assert_eq!(e.len(), 6, "{epoch:?}");
        }
        assert_ne!(one[0].orientation, one[1].orientation);
        let other_seed = run(&mut Loader::new(ds, 4, 2, 2, 12).unwrap(), 1);
        assert_ne!(one[0], other_seed[0]);
    }

    #[test]
    fn shares_are_the_objects_of_the_whole_batch() {
        let dir = tempfile::tempdir().unwrap();
        let ds = dataset(dir.path());
        let whole = run(&mut Loader::new(Arc::clone(&ds), 3, 1, 2, 7).unwrap(), 4);
        let shares = [0..2, 2..3].map(|range| {
            let share = Share { of: 3, range };
            run(&mut Loader::with_share(Arc::clone(&ds), share, 2, 2, 7).unwrap(), 4)
        });
        for (k, batch) in whole.iter().enumerate() {
            let (a, b) = (&shares[0][k], &shares[1][k]);
            assert_eq!((a.objects, b.objects, a.global_objects, batch.global_objects), (2, 1, 3, 3));
            assert_eq!([&a.keys[..], &b.keys[..]].concat(), batch.keys, "batch {k}");
            assert_eq!(a.orientation, batch.orientation);
            assert_eq!([&a.input.color[..], &b.input.color[..]].concat(), batch.input.color, "batch {k}");
            assert_eq!(b.target.depth, batch.target.depth[2 * batch.target.depth.len() / 3..], "batch {k}");
        }
        let bad = Loader::with_share(ds, Share { of: 2, range: 1..3 }, 1, 1, 7);
        assert!(matches!(bad, Err(DataError::Config { .. })));
    }

    #[test]
    fn seek_resumes_the_same_batch_sequence() {
        let dir = tempfile::tempdir().unwrap();
        let ds = dataset(dir.path());
        let mut loader = Loader::new(Arc::clone(&ds), 2, 2, 3, 5).unwrap();
        let all = run(&mut loader, 6);
        assert_eq!(loader.cursor(), DataCursor { batch: 6 });
        loader.seek(DataCursor { batch: 3 });
        assert_eq!(run(&mut loader, 3), all[3..]);
        let mut fresh = Loader::new(ds, 2, 3, 1, 5).unwrap();
        fresh.seek(DataCursor { batch: 4 });
        assert_eq!(fresh.next_batch().unwrap(), all[4]);
        assert_eq!(fresh.cursor().batch, 5);
        let _ = fresh.take_wait_time();
        assert_eq!(fresh.take_wait_time(), Duration::ZERO, "take_wait_time resets");
    }

    #[test]
    fn a_failing_batch_is_reported_and_the_loader_goes_on() {
        let dir = tempfile::tempdir().unwrap();
        fixtures::write_dataset(dir.path(), 1, 2, 2);
        let config = DataConfig {
            size: SIZE,
            camera_dist: Some(DIST),
            input_views: 2,
            target_views: 1,
            ..DataConfig::default()
        };
        let ds = Arc::new(ShardDataset::open(dir.path()).unwrap().with_config(config).unwrap());
        let mut loader = Loader::new(ds, 1, 2, 2, 0).unwrap();
        for _ in 0..3 {
            assert!(matches!(loader.next_batch(), Err(DataError::TooFewViews { .. })));
        }
        assert_eq!(loader.cursor().batch, 3);
    }
}
