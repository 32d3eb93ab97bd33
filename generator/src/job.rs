//! The generation job: the shard files this worker owns, each a deterministic function of
//! (config, shard index); complete shards are skipped, so a killed run resumes where it stopped.
//! Per object: mesh → normalise → random materials → BVH → V views → PNG-encoded shard sample.

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::Vec3;
use indicatif::{ProgressBar, ProgressStyle};
use latentfusion_core::fsutil::write_atomic;
use latentfusion_core::seed;
use latentfusion_core::shard::{self, EncodedView, ObjectJson, ShardError, ShardWriter, ViewRecord, encode_view};
use rayon::prelude::*;
use serde::Serialize;
use serde_json::json;

use crate::config::{GenerateConfig, Lighting, Mode};
use crate::fingerprint::{FingerprintError, GENERATOR, check_folder, fingerprint};
use crate::mesh::{MeshError, TriMesh, discover_meshes, load_mesh, mesh_id};
use crate::render::{Light, Object, RenderSettings, render_counted};
use crate::scene::{lights_in_camera_frame, sample_lights, sample_materials, sample_pose, uniform, view_camera};
use crate::texture::{TextureError, TextureLibrary};
use crate::worker::Worker;

/// Why a job could not run (a bad object is not one: it is skipped and reported).
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    /// Writing a shard failed.
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// The mesh folder could not be listed or holds no meshes.
    #[error(transparent)]
    Meshes(#[from] MeshError),
    /// The texture folder could not be used.
    #[error(transparent)]
    Textures(#[from] TextureError),
    /// The output folder holds shards of another dataset.
    #[error(transparent)]
    Fingerprint(#[from] FingerprintError),
    /// Writing the summary failed.
    #[error("{path}: {source}")]
    Io {
        /// File being written.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
}

/// An object's key, record and encoded views, ready for its shard.
type RenderedObject = (String, ObjectJson, Vec<EncodedView>);

/// One rendered view: its shard members, whether its mask is empty, its lights and the rays traced.
struct RenderedView {
    encoded: Result<EncodedView, ShardError>,
    empty: bool,
    lights: Vec<Light>,
    rays: u64,
}

/// An object that was skipped, and why.
#[derive(Clone, Debug, Serialize)]
pub struct Failure {
    /// The object's global index (none for a texture image that failed to load).
    pub object: Option<usize>,
    /// Where its mesh came from.
    pub source: String,
    /// The error.
    pub reason: String,
}

/// What a job did.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Summary {
    /// Shards written by this run.
    pub shards_written: usize,
    /// Shards found complete and skipped.
    pub shards_skipped: usize,
    /// Objects written.
    pub objects: usize,
    /// Views written.
    pub views: usize,
    /// Rays traced.
    pub rays: u64,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// Skipped objects (meshes that failed to load) and unreadable textures.
    pub failures: Vec<Failure>,
}

impl Summary {
    /// Views per second.
    pub fn views_per_s(&self) -> f64 {
        self.views as f64 / self.seconds.max(1e-9)
    }
}

/// Where objects come from: procedural ShapeNet-like objects, or the meshes of a folder (object i uses
/// mesh i mod n of the sorted list).
enum Source {
    Procedural,
    Folder { root: PathBuf, meshes: Vec<PathBuf> },
}

/// A generation run over `out` for one worker.
pub struct Job {
    cfg: GenerateConfig,
    out: PathBuf,
    worker: Worker,
    source: Source,
    textures: TextureLibrary,
    progress: bool,
    /// What decides the shards' bytes (docs/shards.md).
    fingerprint: String,
}

impl Job {
    /// Prepares a job: lists the mesh and texture folders of the config.
    pub fn new(cfg: GenerateConfig, out: &Path, worker: Worker, progress: bool) -> Result<Job, JobError> {
        let source = match &cfg.meshes {
            None => Source::Procedural,
            Some(root) => {
                let meshes = discover_meshes(root)?;
                if meshes.is_empty() {
                    return Err(
                        MeshError::Empty { path: root.clone(), reason: "no mesh files in the folder".into() }.into()
                    );
                }
                Source::Folder { root: root.clone(), meshes }
            }
        };
        let textures = match &cfg.textures {
            None => TextureLibrary::procedural(),
            Some(dir) => TextureLibrary::from_dir(dir)?,
        };
        let fingerprint = fingerprint(&cfg)?;
        Ok(Job { cfg, out: out.to_path_buf(), worker, source, textures, progress, fingerprint })
    }

    /// The shard files this worker owns and that are not complete yet.
    pub fn pending_shards(&self) -> Vec<usize> {
        (0..self.cfg.num_shard_files()).filter(|&s| self.worker.owns(s) && !shard::is_complete(&self.out, s)).collect()
    }

    /// Objects of shard file `shard`, as global indices.
    fn shard_objects(&self, shard: usize) -> std::ops::Range<usize> {
        let per = self.cfg.objects_per_shard;
        shard * per..((shard + 1) * per).min(self.cfg.objects)
    }

    /// Writes every pending shard, then `summary-I-of-N.json` in the output folder. A folder with
    /// complete shards of another dataset (another fingerprint) is an error, and nothing is written.
    pub fn run(&self) -> Result<Summary, JobError> {
        let start = Instant::now();
        check_folder(&self.out, &self.cfg, &self.fingerprint)?;
        let owned = (0..self.cfg.num_shard_files()).filter(|&s| self.worker.owns(s)).count();
        let pending = self.pending_shards();
        let mut summary = Summary { shards_skipped: owned - pending.len(), ..Default::default() };
        let total_views: usize = pending.iter().map(|&s| self.shard_objects(s).len() * self.cfg.views).sum();
        let bar = self.progress_bar(total_views as u64);
        for &s in &pending {
            self.write_shard(s, &bar, &mut summary)?;
        }
        bar.finish_and_clear();
        summary.failures.extend(self.textures.failures().into_iter().map(|(path, reason)| Failure {
            object: None,
            source: path.display().to_string(),
            reason,
        }));
        summary.seconds = start.elapsed().as_secs_f64();
        self.write_summary(&summary)?;
        Ok(summary)
    }

    fn progress_bar(&self, views: u64) -> ProgressBar {
        if !self.progress {
            return ProgressBar::hidden();
        }
        let bar = ProgressBar::new(views);
        let style = ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} views  {per_sec}  ETA {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar());
        bar.set_style(style);
        bar
    }

    fn write_shard(&self, s: usize, bar: &ProgressBar, summary: &mut Summary) -> Result<(), JobError> {
        let shard_seed = seed::derive(self.cfg.seed, &[s as u64]);
        let meta = json!({
            "generator": GENERATOR,
            "seed": self.cfg.seed,
            "shard_seed": shard_seed,
            "config": self.cfg,
        });
        // Opened at the first object kept: a shard whose every object failed is not written, so that
        // a rerun tries it again instead of finding an empty shard complete.
        let mut writer = None;
        // Objects are rendered in parallel (each from its own seed) and written in index order.
        let objects: Vec<usize> = self.shard_objects(s).collect();
        let rendered: Vec<_> = objects.par_iter().map(|&g| (g, self.render_object(shard_seed, g, bar))).collect();
        for (g, (rays, result)) in rendered {
            summary.rays += rays;
            match result {
                Ok((key, object_json, views)) => {
                    if writer.is_none() {
                        let created = ShardWriter::create(&self.out, s, meta.clone())?;
                        writer = Some(created.with_fingerprint(self.fingerprint.clone()));
                    }
                    let writer = writer.as_mut().expect("opened above");
                    writer.add_object(&key, &object_json, &views)?;
                    summary.objects += 1;
                    summary.views += views.len();
                }
                Err(failure) => {
                    tracing::warn!(object = g, source = %failure.source, reason = %failure.reason, "object skipped");
                    bar.inc(self.cfg.views as u64);
                    summary.failures.push(failure);
                }
            }
        }
        match writer {
            Some(writer) => {
                writer.finish()?;
                summary.shards_written += 1;
                tracing::info!(shard = s, objects = summary.objects, views = summary.views, "shard complete");
            }
            None => tracing::warn!(shard = s, "every object of the shard failed: not written"),
        }
        Ok(())
    }

    /// Builds object `g` and renders and encodes its views (in parallel: each view has its own seed);
    /// also the number of rays traced.
    fn render_object(&self, shard_seed: u64, g: usize, bar: &ProgressBar) -> (u64, Result<RenderedObject, Failure>) {
        let mut rng = seed::rng(shard_seed, &[g as u64, 0]);
        let (key, source, mesh) = match self.object_mesh(g, &mut rng) {
            Ok(built) => built,
            Err(failure) => return (0, Err(failure)),
        };
        let fail = |reason: String| Failure { object: Some(g), source: source.clone(), reason };
        let mut mesh = mesh;
        let diameter = uniform(&mut rng, self.cfg.diameter);
        let normalization = mesh.normalize(diameter);
        let materials = sample_materials(&self.cfg, mesh.materials.len(), &self.textures, &mut rng);
        let material_records = materials.iter().map(|m| m.info()).collect();
        let triangles = mesh.triangles.len();
        let object = Object::new(mesh, materials);
        let settings = RenderSettings { spp: self.cfg.spp, bounces: self.cfg.bounces, shadows: self.cfg.shadows };
        let object_lights = (self.cfg.lighting == Lighting::Object)
            .then(|| sample_lights(&self.cfg, Vec3::ZERO, &mut seed::rng(shard_seed, &[g as u64, 3])));
        let full = self.cfg.camera.intrinsics();
        let full_frame = (self.cfg.mode == Mode::Crop).then_some(&full);
        // Each view is encoded as soon as it is rendered, so encoding overlaps other views' rendering.
        let views: Vec<RenderedView> = (0..self.cfg.views)
            .into_par_iter()
            .map(|v| {
                let mut vrng = seed::rng(shard_seed, &[g as u64, 1, v as u64]);
                let pose = sample_pose(&self.cfg, diameter / 2.0, &mut vrng);
                let lights = match &object_lights {
                    Some(lights) => lights_in_camera_frame(lights, &pose),
                    None => sample_lights(&self.cfg, pose.translation, &mut vrng),
                };
                let camera = view_camera(&self.cfg, pose);
                let view_seed = seed::derive(shard_seed, &[g as u64, 2, v as u64]);
                let (view, rays) = render_counted(&object, &camera, &lights, &settings, view_seed);
                bar.inc(1);
                RenderedView { encoded: encode_view(&view, full_frame), empty: view.mask_area() == 0, lights, rays }
            })
            .collect();
        let rays = views.iter().map(|v| v.rays).sum();
        if let Err(reason) = check_masks(&views) {
            return (rays, Err(fail(reason)));
        }
        let (mut view_lights, mut encoded) = (Vec::with_capacity(views.len()), Vec::with_capacity(views.len()));
        for view in views {
            view_lights.push(ViewRecord { lights: view.lights });
            match view.encoded {
                Ok(members) => encoded.push(members),
                Err(e) => return (rays, Err(fail(e.to_string()))),
            }
        }
        let object_json = ObjectJson {
            key: key.clone(),
            index: g as u64,
            source: source.clone(),
            triangles: triangles as u64,
            diameter,
            normalization,
            materials: material_records,
            views: view_lights,
        };
        (rays, Ok((key, object_json, encoded)))
    }

    /// The mesh of object `g` with its key and a description of its source.
    fn object_mesh(&self, g: usize, rng: &mut seed::Rng) -> Result<(String, String, TriMesh), Failure> {
        match &self.source {
            Source::Procedural => {
                let (category, mesh) = crate::procedural::random_object(&self.cfg.categories, rng);
                let name = category.name();
                Ok((format!("{g:06}-{name}"), format!("procedural:{name}"), mesh))
            }
            Source::Folder { root, meshes } => {
                let path = &meshes[g % meshes.len()];
                let source = path.display().to_string();
                let mesh = load_mesh(path).map_err(|e| Failure {
                    object: Some(g),
                    source: source.clone(),
                    reason: e.to_string(),
                })?;
                Ok((format!("{g:06}-{}", mesh_id(root, path)), source, mesh))
            }
        }
    }

    fn write_summary(&self, summary: &Summary) -> Result<(), JobError> {
        let path = self.out.join(format!("summary-{:04}-of-{:04}.json", self.worker.index, self.worker.count));
        let text = serde_json::to_vec_pretty(summary).map_err(std::io::Error::from);
        text.and_then(|t| write_atomic(&path, &t)).map_err(|source| JobError::Io { path, source })
    }
}

/// A kept object is seen in every view: the pose sampler keeps its bounding sphere in frame, so an
/// empty mask means a mesh that normalisation collapsed (an outlying vertex far from the rest).
fn check_masks(views: &[RenderedView]) -> Result<(), String> {
    let empty: Vec<usize> = views.iter().enumerate().filter(|(_, v)| v.empty).map(|(i, _)| i).collect();
    match empty.first() {
        None => Ok(()),
        Some(first) => Err(format!(
            "{} of {} views show nothing (first: view {first}): the normalised mesh covers no pixel",
            empty.len(),
            views.len()
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::CameraConfig;
    use crate::render::Light;

    /// 2 procedural objects in 2 shards, one 32 × 24 view each.
    fn tiny() -> GenerateConfig {
        let camera = CameraConfig { width: 32, height: 24, fx: 30.0, fy: 30.0, cx: 16.0, cy: 12.0 };
        GenerateConfig { objects: 2, objects_per_shard: 1, views: 1, camera, ..GenerateConfig::default() }
    }

    fn run(cfg: GenerateConfig, out: &Path) -> Result<Summary, JobError> {
        Job::new(cfg, out, Worker::SOLE, false)?.run()
    }

    #[test]
    fn a_rerun_resumes_only_the_same_dataset() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(run(tiny(), dir.path()).unwrap().shards_written, 2);
        let again = run(tiny(), dir.path()).unwrap();
        assert_eq!((again.shards_written, again.shards_skipped), (0, 2), "the same config resumes");
        for other in [
            GenerateConfig { seed: 1, ..tiny() },
            GenerateConfig { views: 2, ..tiny() },
            GenerateConfig { mode: Mode::Crop, ..tiny() },
        ] {
            let (theirs, ours) = (fingerprint(&tiny()).unwrap(), fingerprint(&other).unwrap());
            let err = run(other, dir.path()).unwrap_err().to_string();
            assert!(err.contains("shard-000000.json") && err.contains(&theirs) && err.contains(&ours), "{err}");
        }
        // A shard written before fingerprints cannot be checked: the same error.
        let index_path = dir.path().join("shard-000001.json");
        let mut index: serde_json::Value = serde_json::from_slice(&std::fs::read(&index_path).unwrap()).unwrap();
        index.as_object_mut().unwrap().remove("fingerprint");
        std::fs::write(&index_path, index.to_string()).unwrap();
        let err = run(tiny(), dir.path()).unwrap_err().to_string();
        assert!(err.contains("shard-000001.json") && err.contains("none"), "{err}");
        // A tar that lost its index is rewritten, whatever wrote it.
        std::fs::remove_file(&index_path).unwrap();
        assert_eq!(run(tiny(), dir.path()).unwrap().shards_written, 1);
    }

    /// The point lights of every view of the first object, carried back into the object's frame.
    fn object_frame_lights(cfg: GenerateConfig) -> Vec<Vec<[f32; 3]>> {
        let dir = tempfile::tempdir().unwrap();
        run(cfg, dir.path()).unwrap();
        let reader = shard::ShardReader::open(&dir.path().join("shard-000000.tar")).unwrap();
        let key = reader.objects()[0].key.clone();
        let object = reader.read_object(&key).unwrap();
        let back = |v: usize, light: &Light| match light {
            Light::Point { position, .. } => {
                let pose = reader.read_view(&key, v).unwrap().camera.camera_from_object;
                Some(pose.inverse().point(Vec3::from(*position)).to_array())
            }
            Light::Ambient { .. } => None,
        };
        object.views.iter().enumerate().map(|(v, r)| r.lights.iter().filter_map(|l| back(v, l)).collect()).collect()
    }

    #[test]
    fn object_lighting_is_one_set_of_lights_fixed_to_the_object() {
        let views = 3;
        let fixed = object_frame_lights(GenerateConfig { views, lighting: Lighting::Object, ..tiny() });
        for lights in &fixed[1..] {
            assert_eq!(lights.len(), fixed[0].len());
            for (a, b) in lights.iter().zip(&fixed[0]) {
                assert!(Vec3::from(*a).distance(Vec3::from(*b)) < 1e-4, "{a:?} vs {b:?}");
            }
        }
        let drawn = object_frame_lights(GenerateConfig { views, ..tiny() });
        assert_ne!(drawn[0], drawn[1], "per-view lights are drawn anew");
        // The original's per-view lighting keeps the fingerprints of datasets written before the key.
        let written = serde_json::to_value(tiny()).unwrap();
        assert!(written.get("lighting").is_none(), "{written}");
        let object = GenerateConfig { lighting: Lighting::Object, ..tiny() };
        assert_ne!(fingerprint(&object).unwrap(), fingerprint(&tiny()).unwrap());
    }

    #[test]
    fn an_output_path_that_is_a_file_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("out");
        std::fs::write(&file, b"x").unwrap();
        let err = run(tiny(), &file).unwrap_err().to_string();
        assert!(err.contains("out is a file"), "{err}");
    }
}
