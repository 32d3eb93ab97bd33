//! Which network a command loads: `--checkpoint`, else `$LATENTFUSION_MODEL`, else the default model
//! committed as `models/default.safetensors` (with `models/default.toml`), looked up in the current
//! directory and then in the source tree this binary was built from.

use std::path::PathBuf;

use anyhow::Context;
use burn::tensor::Device;
use clap::Args;
use latentfusion_trainer::eval::{LoadedModel, load_model};

/// Environment variable naming a checkpoint to use when `--checkpoint` is not given.
pub const MODEL_VARIABLE: &str = "LATENTFUSION_MODEL";

/// The default model's path relative to a checkout.
pub const DEFAULT_MODEL: &str = "models/default.safetensors";

/// The `--checkpoint` flag of every command that loads the network.
#[derive(Args, Debug)]
pub struct ModelArgs {
    /// The network: a run directory (its latest checkpoint, else its model.safetensors; config.json),
    /// a .safetensors export (config.json or <stem>.toml next to it) or a .bpk checkpoint record
    /// (RUN/checkpoint/model-N.bpk with RUN/config.json). Default: $LATENTFUSION_MODEL, else
    /// models/default.safetensors.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
}

impl ModelArgs {
    /// The checkpoint these flags name.
    pub fn path(&self) -> anyhow::Result<PathBuf> {
        resolve_checkpoint(self.checkpoint.clone())
    }

    /// The network these flags name, loaded onto `device` with its own config.
    pub fn load(&self, device: &Device) -> anyhow::Result<LoadedModel> {
        let checkpoint = self.path()?;
        load_model(&checkpoint, None, device).with_context(|| format!("loading {}", checkpoint.display()))
    }
}

/// The checkpoint to load.
fn resolve_checkpoint(given: Option<PathBuf>) -> anyhow::Result<PathBuf> {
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
