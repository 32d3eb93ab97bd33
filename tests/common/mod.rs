//! Helpers shared by the end-to-end CLI tests.

use std::process::{Command, Output};

/// The `latentfusion` binary, run quietly from the repository root, with no scheduler variables
/// (a CI runner inside a Slurm or MPI job must not turn a test into a worker of N).
pub fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_latentfusion"));
    c.current_dir(env!("CARGO_MANIFEST_DIR")).arg("--quiet");
    for (index, count) in latentfusion_generator::worker::SCHEDULER_VARIABLES {
        c.env_remove(index);
        if !count.is_empty() {
            c.env_remove(count);
        }
    }
    c.env_remove("SLURM_ARRAY_TASK_MIN");
    for var in latentfusion_trainer::train::WORLD_SIZE_VARS {
        c.env_remove(var);
    }
    c.env_remove("LATENTFUSION_MODEL");
    c
}

/// stdout and stderr of a command that must succeed.
pub fn ok(out: Output) -> String {
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "command failed: {text}");
    text
}
