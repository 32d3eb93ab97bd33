//! A scale's config file checked end to end: every command that reads one validates all of its sections,
//! so a key put into the wrong section (say `render_depth` under `[generate]`) fails on the first command
//! that reads the file, not on whichever later stage owns that section.

use std::path::Path;

use latentfusion_core::config_file::ConfigFile;
use latentfusion_generator::config::GenerateConfig;
use latentfusion_pose::config::PoseConfig;
use latentfusion_trainer::train::RunConfig;

/// Validates each section present in the file at `path` with the stage that owns it.
pub fn check(path: &Path) -> anyhow::Result<()> {
    let file: ConfigFile = ConfigFile::read(path)?;
    if file.generate.is_some() {
        GenerateConfig::load(path)?;
    }
    if file.model.is_some() || file.train.is_some() {
        RunConfig::load(path)?;
    }
    if file.pose.is_some() {
        PoseConfig::load(path)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_text(text: &str) -> anyhow::Result<()> {
        let dir = tempfile::tempdir()?;
        let path = dir.path().join("scale.toml");
        std::fs::write(&path, text)?;
        check(&path)
    }

    #[test]
    fn every_shipped_config_is_valid_in_all_its_sections() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let mut checked = 0;
        for dir in ["configs", "configs/pose", "models"] {
            for entry in std::fs::read_dir(root.join(dir)).expect("config folder") {
                let path = entry.expect("entry").path();
                if path.extension().is_some_and(|e| e == "toml") {
                    check(&path).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
                    checked += 1;
                }
            }
        }
        assert!(checked >= 9, "found only {checked} configs");
    }

    #[test]
    fn the_paper_configs_are_their_presets_in_every_section() {
        use latentfusion_trainer::config::LatentFusionConfig;
        use latentfusion_trainer::train::TrainConfig;
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        for (file, model, train) in [
            ("paper-128.toml", LatentFusionConfig::paper_128(), TrainConfig::paper()),
            ("original-256.toml", LatentFusionConfig::original_256(), TrainConfig::default()),
        ] {
            let path = root.join(file);
            let run = RunConfig::load(&path).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(run.model, model, "{file} [model]");
            assert_eq!(run.train, train, "{file} [train]");
            assert_eq!(PoseConfig::load(&path).unwrap(), PoseConfig::default(), "{file} [pose]");
        }
    }

    #[test]
    fn a_key_in_another_stages_section_is_an_error_for_every_command() {
        let smoke = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/smoke.toml")).unwrap();
        check_text(&smoke).expect("smoke.toml is valid");
        let misplaced = smoke.replacen("[generate]\n", "[generate]\nrender_depth = 8\n", 1);
        assert_ne!(misplaced, smoke, "smoke.toml has a [generate] section");
        let message = format!("{:#}", check_text(&misplaced).expect_err("misplaced key"));
        assert!(message.contains("scale.toml") && message.contains("render_depth"), "{message}");
    }

    #[test]
    fn each_section_is_checked_by_its_own_stage() {
        for (text, needle) in [
            ("[generate]\nobjects = 0\n", "objects"),
            ("[train]\nsteps = 10\n", "[model]"),
            ("[pose]\nref_views = 0\n", "ref_views"),
        ] {
            let message = format!("{:#}", check_text(text).expect_err(text));
            assert!(message.contains(needle), "{text}: {message}");
        }
        check_text("[pose]\n").expect("a pose-only file is valid");
    }
}
