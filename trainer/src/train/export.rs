//! `RUN_DIR/model.safetensors`: the weights with PyTorch-style names (dotted module paths,
//! `weight`/`bias`, Linear weights transposed to `[out, in]` by Burn's `BurnToPyTorchAdapter`),
//! loadable with Python's `safetensors`.

use std::path::Path;

use burn::store::{BurnToPyTorchAdapter, ModuleSnapshot, SafetensorsStore};
use latentfusion_core::fsutil::write_atomic;

use super::TrainError;
use crate::latentfusion::LatentFusion;

/// Writes `model` as safetensors to `path` (atomically).
pub fn export_safetensors(model: &LatentFusion, path: &Path) -> Result<(), TrainError> {
    let fail = |reason: String| TrainError::Export { path: path.into(), reason };
    let mut store = SafetensorsStore::from_bytes(None).with_to_adapter(BurnToPyTorchAdapter);
    model.save_into(&mut store).map_err(|e| fail(e.to_string()))?;
    let bytes = store.get_bytes().map_err(|e| fail(e.to_string()))?;
    write_atomic(path, &bytes).map_err(|source| TrainError::Io { path: path.into(), source })
}

#[cfg(test)]
mod tests {
    use std::process::Command;

    use burn::module::Module;
    use burn::tensor::Device;

    use super::*;
    use crate::config::LatentFusionConfig;

    /// Python's `safetensors` must read the file with the module's parameter count. Skips with a
    /// message when `python3 -c "import safetensors"` fails, unless LATENTFUSION_REQUIRE_PYTHON=1.
    #[test]
    fn python_safetensors_loads_the_export() {
        let has_python = Command::new("python3")
            .args(["-c", "import safetensors.numpy"])
            .stderr(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !has_python {
            assert!(
                std::env::var("LATENTFUSION_REQUIRE_PYTHON").as_deref() != Ok("1"),
                "LATENTFUSION_REQUIRE_PYTHON=1 but python3 cannot import safetensors (pip install safetensors numpy)"
            );
            eprintln!("skipping: python3 with the safetensors package is not available");
            return;
        }
        let model = LatentFusionConfig::smoke().init(&Device::flex()).expect("valid preset");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("model.safetensors");
        export_safetensors(&model, &path).unwrap();
        let script = "import sys\nfrom safetensors.numpy import load_file\nt = load_file(sys.argv[1])\n\
                      print(len(t), sum(v.size for v in t.values()))\nprint(' '.join(sorted(t)))";
        let out = Command::new("python3").args(["-c", script]).arg(&path).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let text = String::from_utf8(out.stdout).unwrap();
        let mut lines = text.lines();
        let counts: Vec<usize> = lines.next().unwrap().split(' ').map(|n| n.parse().unwrap()).collect();
        assert_eq!(counts[1], model.num_params(), "{text}");
        let keys: Vec<&str> = lines.next().unwrap().split(' ').collect();
        assert_eq!(keys.len(), counts[0]);
        // Dotted module paths ending in PyTorch's parameter names.
        assert!(keys.iter().all(|k| k.ends_with(".weight") || k.ends_with(".bias")), "{keys:?}");
        for part in ["pixel_encoder.", "fusion.", "heads.depth.", "heads.mask."] {
            assert!(keys.iter().any(|k| k.starts_with(part)), "no {part}* key in {keys:?}");
        }
    }
}
