//! The coarse search recovers known poses through an exact renderer: the generator's ray tracer
//! behind the renderer trait, full-frame queries of procedural chairs at random poses, coarse search
//! only (no gradients).

#[path = "support/raytracer.rs"]
mod raytracer;
#[path = "../../tests/common/slow.rs"]
mod slow;

use glam::Vec3;
use latentfusion_core::rotation::{angular_distance, random_rotation};
use latentfusion_core::{Intrinsics, Rigid, seed};
use latentfusion_generator::procedural::{Category, object};
use latentfusion_generator::scene::sphere_in_frame;
use latentfusion_pose::coarse::{CoarseConfig, coarse_search};
use rand::Rng;
use rayon::prelude::*;
use raytracer::RayTracer;

/// As the CLI's: glibc malloc page-faults the large frame tensors back in on every batch.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Crop side S of the test renderer.
const CROP: usize = 48;
/// Object units the crop spans at any depth (the object's diameter is 1).
const CROP_SPAN: f32 = 1.4;
/// The bar: 95% within (5°, 5 cm). This config measured 49/50 (the miss: 6.8°). Without
/// `align_translation` (6 starts) it was 34/50: z errors over 5 cm, 90° / 180° turns of the chairs and
/// 5-12° near misses.
const MIN_RATE: f32 = 0.95;

/// The original camera at half resolution (320 × 240).
fn query_camera() -> Intrinsics {
    let k = Intrinsics::ORIGINAL;
    Intrinsics { fx: k.fx / 2.0, fy: k.fy / 2.0, cx: k.cx / 2.0, cy: k.cy / 2.0, width: 320, height: 240 }
}

/// A renderer of procedural chair `index` (asymmetric: the back), normalised to diameter 1.
fn tracer(index: u64) -> RayTracer {
    let mut mesh = object(Category::Chair, &mut seed::rng(2024, &[index]));
    mesh.normalize(1.0);
    // The zoom box is S·d′/z px wide: CROP_SPAN units at depth z for the query camera's focal length.
    RayTracer::new(&mesh, CROP, CROP_SPAN * query_camera().fx / CROP as f32)
}

/// A uniform rotation and a translation in the generator's ranges that keeps the object in frame.
fn random_pose(rng: &mut impl Rng) -> Rigid {
    let k = query_camera();
    let q = random_rotation(rng);
    loop {
        let t = Vec3::new(rng.random_range(-0.4..0.4), rng.random_range(-0.2..0.2), rng.random_range(1.5..3.0));
        if sphere_in_frame(&k, t, 0.5) {
            return Rigid::from_quat(q, t);
        }
    }
}

/// The multi-start search (`num_starts`) with `align_translation`: a lattice of 1536 rotations scored
/// twice (at the initial translation, then at the suggested ones), searches of 8 iterations x 64 draws
/// (64 → 6 elites) from its 10 best distinct rotations, then a final one around the best; noise of
/// 1.7° (half-angle ω) and 2 cm; a 64 px scoring frame.
fn test_config() -> CoarseConfig {
    CoarseConfig {
        num_samples: 64,
        num_gmm_components: 24,
        num_iters: 8,
        num_elites: 6,
        num_starts: 10,
        align_translation: true,
        sample_flipped: false,
        quaternion_std: 0.03,
        translation_std: 0.02,
        frame_size: 64,
        batch_size: 64,
        ..CoarseConfig::quick()
    }
}

#[test]
fn recovers_known_poses_of_asymmetric_objects() {
    if !slow::slow_tests_enabled("recovers_known_poses_of_asymmetric_objects") {
        return;
    }
    let tracers: Vec<RayTracer> = (0..5).map(tracer).collect();
    let jobs: Vec<(u64, u64)> = (0..5).flat_map(|o| (0..10).map(move |p| (o, p))).collect();
    let errors: Vec<(f32, f32)> = jobs
        .par_iter()
        .map(|&(o, p)| {
            let truth = random_pose(&mut seed::rng(7, &[o, p]));
            let tracer = &tracers[o as usize];
            let config = CoarseConfig { seed: 1000 * o + p, ..test_config() };
            let best = coarse_search(tracer, &tracer.query(&query_camera(), &truth), &config).expect("valid query")[0];
            let rotation = angular_distance(best.pose.quat(), truth.quat()).to_degrees();
            (rotation, (best.pose.translation - truth.translation).length())
        })
        .collect();
    let hits = errors.iter().filter(|(r, t)| *r < 5.0 && *t < 0.05).count();
    eprintln!("within (5°, 5 cm): {hits}/{}; (degrees, units): {errors:?}", errors.len());
    assert!(hits as f32 >= MIN_RATE * errors.len() as f32, "{hits}/{} within (5°, 0.05)", errors.len());
}

#[test]
fn search_is_deterministic_and_ranked() {
    let tracer = tracer(0);
    let query = tracer.query(&query_camera(), &random_pose(&mut seed::rng(7, &[0, 0])));
    let config = CoarseConfig { num_samples: 16, num_iters: 3, num_elites: 6, ranking_size: 5, ..test_config() };
    let config = CoarseConfig { sample_flipped: true, num_gmm_components: 3, num_starts: 0, frame_size: 16, ..config };
    let first = coarse_search(&tracer, &query, &config).expect("valid query");
    assert_eq!(first.len(), 5);
    assert!(first.windows(2).all(|w| w[0].loss <= w[1].loss) && first[0].loss.is_finite());
    assert_eq!(coarse_search(&tracer, &query, &config).expect("valid query"), first);
    let other = coarse_search(&tracer, &query, &CoarseConfig { seed: 9, ..config.clone() }).expect("valid query");
    assert_ne!(other, first);
    // The multi-start search is as deterministic and ranked.
    let multi = CoarseConfig { num_starts: 2, ..config };
    let found = coarse_search(&tracer, &query, &multi).expect("valid query");
    assert_eq!(found.len(), 5);
    assert!(found.windows(2).all(|w| w[0].loss <= w[1].loss));
    assert_eq!(coarse_search(&tracer, &query, &multi).expect("valid query"), found);
}
