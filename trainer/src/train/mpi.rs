//! The MPI process group (cargo feature `mpi`; rsmpi over OpenMPI or MPICH): sums by
//! `MPI_Allreduce` in chunks of at most [`CHUNK`] values through one reusable buffer.

use mpi::Threading;
use mpi::collective::SystemOperation;
use mpi::environment::Universe;
use mpi::topology::SimpleCommunicator;
use mpi::traits::{Communicator, CommunicatorCollectives};

use super::TrainError;
use super::group::ProcessGroup;

/// Values per `MPI_Allreduce` call (64 MiB of f32): few calls, bounded extra memory.
pub const CHUNK: usize = 1 << 24;

/// Launcher variables that give a process's rank on its machine.
const LOCAL_RANK_VARS: [&str; 3] = ["OMPI_COMM_WORLD_LOCAL_RANK", "MPI_LOCALRANKID", "SLURM_LOCALID"];

/// MPI's world communicator; MPI is finalised when this is dropped.
pub struct MpiGroup {
    world: SimpleCommunicator,
    local_rank: usize,
    _universe: Universe,
}

impl MpiGroup {
    /// Initialises MPI (threads may exist, only the main thread calls MPI: `MPI_THREAD_FUNNELED`)
    /// and checks that the world has the `expected` size the launcher announced.
    pub fn init(expected: usize) -> Result<MpiGroup, TrainError> {
        let fail = |reason: String| TrainError::Group { reason };
        let (universe, threading) = mpi::initialize_with_threading(Threading::Funneled)
            .ok_or_else(|| fail("MPI was already initialised".into()))?;
        if threading < Threading::Funneled {
            return Err(fail(format!("the MPI library offers only {threading:?} threading, Funneled is needed")));
        }
        let world = universe.world();
        if world.size() as usize != expected {
            return Err(fail(format!(
                "the launcher announced {expected} processes, MPI's world has {} (is this binary linked \
                 against the MPI library of the launcher?)",
                world.size()
            )));
        }
        let local_rank = LOCAL_RANK_VARS.iter().find_map(|v| std::env::var(v).ok()?.parse().ok()).unwrap_or(0);
        Ok(MpiGroup { world, local_rank, _universe: universe })
    }
}

/// In-place sum of `values` over the world, `CHUNK` values per call.
fn sum_in_place<T: mpi::datatype::Equivalence + Copy + Default>(world: &SimpleCommunicator, values: &mut [T]) {
    let mut sum = vec![T::default(); values.len().min(CHUNK)];
    for chunk in values.chunks_mut(CHUNK) {
        let sum = &mut sum[..chunk.len()];
        world.all_reduce_into(&*chunk, sum, SystemOperation::sum());
        chunk.copy_from_slice(sum);
    }
}

impl ProcessGroup for MpiGroup {
    fn rank(&self) -> usize {
        self.world.rank() as usize
    }
    fn size(&self) -> usize {
        self.world.size() as usize
    }
    fn local_rank(&self) -> usize {
        self.local_rank
    }
    fn sum_f32(&self, values: &mut [f32]) {
        sum_in_place(&self.world, values);
    }
    fn sum_f64(&self, values: &mut [f64]) {
        sum_in_place(&self.world, values);
    }
    fn all_equal(&self, value: u64) -> bool {
        let (mut low, mut high) = (0u64, 0u64);
        self.world.all_reduce_into(&value, &mut low, SystemOperation::min());
        self.world.all_reduce_into(&value, &mut high, SystemOperation::max());
        low == high
    }
    fn barrier(&self) {
        self.world.barrier();
    }
    fn abort(&self, code: i32) -> ! {
        self.world.abort(code)
    }
}
