//! `latentfusion`: one CLI for the LatentFusion pipeline (Park et al., CVPR 2020): generate synthetic
//! training data, render a mesh, inspect shards.

mod cli;

use clap::Parser;

/// mimalloc keeps freed tensor buffers for reuse; glibc malloc hands large ones back to the kernel and
/// page-faults them in again on the next allocation (the coarse search spent 44% of its time there).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    latentfusion_trainer::allocator::keep_freed_pages();
    default_sigpipe();
    let args = cli::Cli::parse();
    cli::init_logging(args.verbose, args.quiet);
    match cli::run(args.command) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", report(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// Ends the process quietly by SIGPIPE, as `cat` does, when the reader of its output goes away
/// (`latentfusion inspect ... | head`): Rust ignores SIGPIPE, so `println!` would panic instead.
fn default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: called first in main, before any thread starts; SIG_DFL is a valid disposition.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// The error and its causes joined by ": ", leaving out a cause that the message before it already
/// shows (the library errors print their source in their own message, as thiserror users often do).
fn report(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::report;

    #[derive(Debug, thiserror::Error)]
    #[error("config a.toml: {source}")]
    struct Outer {
        source: std::io::Error,
    }

    #[test]
    fn causes_already_in_the_message_are_not_repeated() {
        let inner = std::io::Error::other("no such key");
        let e = anyhow::Error::new(Outer { source: inner }).context("loading the run");
        assert_eq!(report(&e), "loading the run: config a.toml: no such key");
    }
}
