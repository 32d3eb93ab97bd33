//! Which network a command loads: `--checkpoint`, else `$LATENTFUSION_MODEL`, else the default model
//! committed as `models/default.safetensors` (with `models/default.toml`), looked up in the current
//! directory and then in the source tree this binary was built from.

use std::path::PathBuf;

/// Environment variable naming a checkpoint to use when `--checkpoint` is not given.
pub const MODEL_VARIABLE: &str = "LATENTFUSION_MODEL";

/// The default model's path relative to a checkout.
pub const DEFAULT_MODEL: &str = "models/default.safetensors";

/// The checkpoint to load.
pub fn resolve_checkpoint(given: Option<PathBuf>) -> anyhow::Result<PathBuf> {
    if let Some(path) = given {
        return Ok(path);
    }
    if let Some(path) = std::env::var_os(MODEL_VARIABLE).filter(|v| !v.is_empty()) {
        return Ok(PathBuf::from(path));
    }
    let candidates = [PathBuf::from(DEFAULT_MODEL), PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(DEFAULT_MODEL)];
    candidates.iter().find(|p| p.is_file()).cloned().ok_or_else(|| {
        anyhow::anyhow!(
            "no --checkpoint given, ${MODEL_VARIABLE} unset and no default model at {} or {}: pass --checkpoint \
             (a run directory or a .safetensors export) or train one (docs/cli.md, \"latentfusion train\")",
            candidates[0].display(),
            candidates[1].display()
        )
    })
}
