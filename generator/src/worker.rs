//! Which shards this process writes: `--shard-index I --num-shards N`, or the same read from the
//! environment of common schedulers, so an array job scales out without coordination.

/// Worker `index` of `count` writes the shard files i with i mod count = index.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Worker {
    /// This worker's index, in [0, count).
    pub index: usize,
    /// Number of workers.
    pub count: usize,
}

/// A worker assignment that cannot be used.
#[derive(Debug, thiserror::Error)]
#[error("worker assignment: {0}")]
pub struct WorkerError(String);

/// Environment variables read, in order: Slurm arrays, Kubernetes Indexed Jobs, Open MPI.
pub const SCHEDULER_VARIABLES: [(&str, &str); 3] = [
    ("SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_COUNT"),
    ("JOB_COMPLETION_INDEX", ""),
    ("OMPI_COMM_WORLD_RANK", "OMPI_COMM_WORLD_SIZE"),
];

impl Worker {
    /// The only worker.
    pub const SOLE: Worker = Worker { index: 0, count: 1 };

    /// Flags first, then the first scheduler whose index variable is set (`env` looks variables up).
    /// Slurm's task id is taken relative to SLURM_ARRAY_TASK_MIN; a Kubernetes Indexed Job gives no
    /// count, so `--num-shards` (its `completions`) is required there.
    pub fn resolve(
        index: Option<usize>,
        count: Option<usize>,
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<Worker, WorkerError> {
        let parse = |name: &str| -> Result<Option<usize>, WorkerError> {
            env(name)
                .map(|v| {
                    v.trim().parse().map_err(|_| WorkerError(format!("{name}={v:?} is not a non-negative integer")))
                })
                .transpose()
        };
        let (mut from_env_index, mut from_env_count, mut source) = (None, None, "flags");
        for (index_var, count_var) in SCHEDULER_VARIABLES {
            if let Some(i) = parse(index_var)? {
                let min = if index_var.starts_with("SLURM") { parse("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0) } else { 0 };
                from_env_index = Some(
                    i.checked_sub(min).ok_or_else(|| WorkerError(format!("{index_var} below SLURM_ARRAY_TASK_MIN")))?,
                );
                from_env_count = if count_var.is_empty() { None } else { parse(count_var)? };
                source = index_var;
                break;
            }
        }
        let index = index.or(from_env_index).unwrap_or(0);
        let count = count.or(from_env_count);
        let count = match (count, from_env_index) {
            (Some(c), _) => c,
            (None, None) => 1,
            (None, Some(_)) => {
                return Err(WorkerError(format!(
                    "{source} is set but the number of workers is not: pass --num-shards"
                )));
            }
        };
        if count == 0 || index >= count {
            return Err(WorkerError(format!(
                "shard index {index} (from {source}) is not below the number of workers {count}"
            )));
        }
        Ok(Worker { index, count })
    }

    /// Whether this worker writes shard file `shard`.
    pub fn owns(&self, shard: usize) -> bool {
        shard % self.count == self.index
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |name| vars.iter().find(|(k, _)| *k == name).map(|(_, v)| v.to_string())
    }

    #[test]
    fn schedulers_and_flags() {
        assert_eq!(Worker::resolve(None, None, env(&[])).unwrap(), Worker::SOLE);
        let slurm = [("SLURM_ARRAY_TASK_ID", "5"), ("SLURM_ARRAY_TASK_MIN", "1"), ("SLURM_ARRAY_TASK_COUNT", "8")];
        assert_eq!(Worker::resolve(None, None, env(&slurm)).unwrap(), Worker { index: 4, count: 8 });
        let k8s = [("JOB_COMPLETION_INDEX", "3")];
        assert_eq!(Worker::resolve(None, Some(4), env(&k8s)).unwrap(), Worker { index: 3, count: 4 });
        assert!(Worker::resolve(None, None, env(&k8s)).unwrap_err().to_string().contains("--num-shards"));
        let mpi = [("OMPI_COMM_WORLD_RANK", "1"), ("OMPI_COMM_WORLD_SIZE", "2")];
        assert_eq!(Worker::resolve(None, None, env(&mpi)).unwrap(), Worker { index: 1, count: 2 });
        // Flags win over the environment.
        assert_eq!(Worker::resolve(Some(0), Some(3), env(&mpi)).unwrap(), Worker { index: 0, count: 3 });
    }

    #[test]
    fn bad_assignments_are_errors() {
        assert!(Worker::resolve(Some(3), Some(3), env(&[])).is_err());
        assert!(
            Worker::resolve(None, None, env(&[("OMPI_COMM_WORLD_RANK", "x")]))
                .unwrap_err()
                .to_string()
                .contains("OMPI_COMM_WORLD_RANK")
        );
    }

    #[test]
    fn workers_partition_the_shards() {
        let workers: Vec<Worker> = (0..3).map(|index| Worker { index, count: 3 }).collect();
        for shard in 0..20 {
            assert_eq!(workers.iter().filter(|w| w.owns(shard)).count(), 1);
        }
    }
}
