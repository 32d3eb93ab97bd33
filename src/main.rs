//! `latentfusion`: one CLI for the LatentFusion pipeline (Park et al., CVPR 2020): generate synthetic
//! training data, render a mesh, inspect shards.

mod cli;

use clap::Parser;

/// mimalloc keeps freed tensor buffers for reuse; glibc malloc hands large ones back to the kernel and
/// page-faults them in again on the next allocation (the coarse search spent 44% of its time there).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    let args = cli::Cli::parse();
    cli::init_logging(args.verbose, args.quiet);
    match cli::run(args.command) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
