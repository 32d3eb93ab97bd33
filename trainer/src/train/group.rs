//! The processes of one training job (docs/scaling.md): each rank trains on its share of every
//! global batch and the ranks sum their gradients, so N processes run the one-process job. One
//! process is the [`Single`] group; `mpirun` / `srun` start an MPI group (cargo feature `mpi`).

use super::TrainError;

/// The collectives a data-parallel step needs. Every rank calls them in the same order; only the
/// main thread calls them.
pub trait ProcessGroup {
    /// This process's rank, 0..size.
    fn rank(&self) -> usize;
    /// The number of processes.
    fn size(&self) -> usize;
    /// This process's rank among those on its machine (picks its GPUs).
    fn local_rank(&self) -> usize;
    /// Replaces `values` by their element-wise sum over all ranks (the same bits on every rank).
    fn sum_f32(&self, values: &mut [f32]);
    /// As [`ProcessGroup::sum_f32`], for f64.
    fn sum_f64(&self, values: &mut [f64]);
    /// Whether every rank passed the same `value`.
    fn all_equal(&self, value: u64) -> bool;
    /// Waits until every rank has arrived.
    fn barrier(&self);
    /// Ends every process of the job with exit code `code` (after an error on one rank, so that no
    /// other rank waits forever in a collective).
    fn abort(&self, code: i32) -> !;
}

/// One process: every collective is the identity.
#[derive(Clone, Copy, Debug, Default)]
pub struct Single;

impl ProcessGroup for Single {
    fn rank(&self) -> usize {
        0
    }
    fn size(&self) -> usize {
        1
    }
    fn local_rank(&self) -> usize {
        0
    }
    fn sum_f32(&self, _: &mut [f32]) {}
    fn sum_f64(&self, _: &mut [f64]) {}
    fn all_equal(&self, _: u64) -> bool {
        true
    }
    fn barrier(&self) {}
    fn abort(&self, code: i32) -> ! {
        std::process::exit(code)
    }
}

/// Launcher variables that give the job's process count: OpenMPI's mpirun, PMI (MPICH's hydra,
/// `srun --mpi=pmi2`), and Slurm's job step, whatever its PMI plugin (not `SLURM_NTASKS`, which a
/// batch script's one process also sees).
pub const WORLD_SIZE_VARS: [&str; 3] = ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "SLURM_STEP_NUM_TASKS"];

/// The process count a launcher announced in `env` (the first of [`WORLD_SIZE_VARS`] set), or 1.
pub fn launcher_world_size(env: impl Fn(&str) -> Option<String>) -> Result<usize, TrainError> {
    for var in WORLD_SIZE_VARS {
        if let Some(value) = env(var) {
            return value.trim().parse::<usize>().ok().filter(|&n| n > 0).ok_or_else(|| TrainError::Group {
                reason: format!("{var}={value:?} is not a positive process count"),
            });
        }
    }
    Ok(1)
}

/// The group this process belongs to: [`Single`] unless a launcher started several processes, then
/// MPI (with the `mpi` feature) or an error naming the feature, so that N copies of a one-process
/// build never train side by side into the same run directory.
pub fn from_environment() -> Result<Box<dyn ProcessGroup>, TrainError> {
    let size = launcher_world_size(|var| std::env::var(var).ok())?;
    if size == 1 {
        return Ok(Box::new(Single));
    }
    #[cfg(feature = "mpi")]
    {
        Ok(Box::new(super::mpi::MpiGroup::init(size)?))
    }
    #[cfg(not(feature = "mpi"))]
    Err(TrainError::Group {
        reason: format!(
            "started as one of {size} processes (mpirun / srun), but this build has no MPI: rebuild with \
             `--features mpi` (cargo install --path . --features mpi), or run one process"
        ),
    })
}

/// A fingerprint of `values`' bits (the same on every rank of one build).
pub fn fingerprint(values: &[f32]) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut hasher = std::hash::DefaultHasher::new();
    for v in values {
        v.to_bits().hash(&mut hasher);
    }
    hasher.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_launcher_variable_gives_the_size() {
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |var: &str| pairs.iter().find(|(k, _)| *k == var).map(|(_, v)| v.to_string())
        };
        assert_eq!(launcher_world_size(env(&[])).unwrap(), 1);
        assert_eq!(launcher_world_size(env(&[("SLURM_STEP_NUM_TASKS", "4")])).unwrap(), 4);
        assert_eq!(launcher_world_size(env(&[("OMPI_COMM_WORLD_SIZE", "2"), ("PMI_SIZE", "8")])).unwrap(), 2);
        assert_eq!(launcher_world_size(env(&[("SLURM_NTASKS", "4")])).unwrap(), 1, "a batch script's one process");
        let err = launcher_world_size(env(&[("PMI_SIZE", "zero")])).unwrap_err().to_string();
        assert!(err.contains("PMI_SIZE") && err.contains("zero"), "{err}");
        assert!(launcher_world_size(env(&[("OMPI_COMM_WORLD_SIZE", "0")])).is_err());
    }

    #[test]
    fn fingerprints_see_every_bit() {
        let a = [1.0f32, 2.0, -0.0];
        assert_eq!(fingerprint(&a), fingerprint(&[1.0, 2.0, -0.0]));
        assert_ne!(fingerprint(&a), fingerprint(&[1.0, 2.0, 0.0]));
        assert_ne!(fingerprint(&a), fingerprint(&[2.0, 1.0, -0.0]));
    }
}
