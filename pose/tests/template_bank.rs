//! The template bank against brute force on the exact renderer (the generator's ray tracer): for a
//! query posed at one of the lattice's hypotheses, off the optical axis and at another distance than
//! the templates', the bank's best match (templates rendered once on the axis, matched by image
//! rotation) is the hypothesis that rendering every template at every roll at the query's own
//! translation and scoring it with the same cost finds best: the query's own.

#[path = "support/raytracer.rs"]
mod raytracer;

use burn::tensor::Device;
use glam::Vec3;
use latentfusion_core::rotation::angular_distance;
use latentfusion_core::{Intrinsics, Rigid, seed};
use latentfusion_generator::procedural::{Category, object};
use latentfusion_pose::coarse::TemplateBank;
use latentfusion_pose::coarse::bank::matching::QueryCrop;
use latentfusion_pose::coarse::initial_translation;
use latentfusion_pose::frame::PoseBatch;
use latentfusion_pose::renderer::PoseRenderer;
use latentfusion_trainer::transform::CameraBatch;
use rand::Rng;
use raytracer::RayTracer;

/// Crop side of the test renderer (the default model's; 1.4 diameters across at any depth) and the
/// lattice: 100 viewpoints × 24 rolls.
const CROP: usize = 64;
const VIEWS: usize = 100;
const ROLLS: usize = 24;

fn camera() -> Intrinsics {
    Intrinsics { fx: 300.0, fy: 300.0, cx: 160.0, cy: 120.0, width: 320, height: 240 }
}

fn tracer(category: Category, index: u64) -> RayTracer {
    let mut mesh = object(category, &mut seed::rng(2024, &[index]));
    mesh.normalize(1.0);
    RayTracer::new(&mesh, CROP, 1.4 * camera().fx / CROP as f32)
}

/// The cost of every (template, roll) rendered at its own rotation at `t0` into the query's crop.
fn brute_force(tracer: &RayTracer, bank: &TemplateBank, crop: &QueryCrop, t0: Vec3) -> Vec<(f32, usize, usize)> {
    let device = Device::flex();
    let vp = crop.viewport();
    let mut costs = Vec::new();
    for v in 0..bank.len() {
        let poses: Vec<Rigid> = (0..ROLLS).map(|k| Rigid::from_quat(bank.rotation(v, k, ROLLS, t0), t0)).collect();
        let batch = PoseBatch::from_poses(&poses, &device);
        let k = camera().k();
        let intrinsics: Vec<f32> = poses.iter().flat_map(|_| k.into_iter().flatten()).collect();
        let viewport: Vec<f32> = poses.iter().flat_map(|_| [vp.x0, vp.y0, vp.x1, vp.y1]).collect();
        let cameras = CameraBatch {
            intrinsics: burn::tensor::Tensor::from_data(
                burn::tensor::TensorData::new(intrinsics, [ROLLS, 3, 3]),
                &device,
            ),
            rotation: batch.rotation,
            translation: batch.translation,
            viewport: burn::tensor::Tensor::from_data(burn::tensor::TensorData::new(viewport, [ROLLS, 4]), &device),
        };
        let rendered = tracer.render(&cameras);
        let depth = rendered.depth.into_data().convert::<f32>().try_into_vec::<f32>().unwrap();
        let logits = rendered.mask_logits.into_data().convert::<f32>().try_into_vec::<f32>().unwrap();
        let area = CROP * CROP;
        for k in 0..ROLLS {
            let mask: Vec<bool> = logits[k * area..(k + 1) * area].iter().map(|&l| l > 0.0).collect();
            costs.push((crop.cost(&depth[k * area..(k + 1) * area], &mask), v, k));
        }
    }
    costs.sort_by(|a, b| a.0.total_cmp(&b.0));
    costs
}

#[test]
fn the_bank_finds_the_brute_force_best_hypothesis() {
    let mut same = 0;
    let cases =
        [(Category::Chair, 0), (Category::Tool, 1), (Category::Mug, 2), (Category::Assembly, 3), (Category::Lamp, 4)];
    for (i, &(category, index)) in cases.iter().enumerate() {
        let tracer = tracer(category, index);
        let bank = TemplateBank::render(&tracer, &camera(), 2.5, VIEWS);
        let mut rng = seed::rng(5, &[i as u64]);
        let (v, k) = (rng.random_range(0..VIEWS), rng.random_range(0..ROLLS));
        let t = Vec3::new(rng.random_range(-0.3..0.3), rng.random_range(-0.2..0.2), rng.random_range(1.8..3.0));
        let truth = Rigid::from_quat(bank.rotation(v, k, ROLLS, t), t);
        let query = tracer.query(&camera(), &truth);
        let t0 = initial_translation(&query).expect("a visible object");
        let crop = QueryCrop::new(&query, t0, CROP, tracer.camera_dist());
        let found = bank.best_matches(&query, t0, ROLLS, 1, 0.0)[0];
        let brute = brute_force(&tracer, &bank, &crop, t0);
        let by_brute_force = brute.iter().find(|c| (c.1, c.2) == (found.template, found.roll)).expect("every pair").0;
        eprintln!(
            "{category:?} at ({v}, {k}), t {t}: bank ({}, {}) cost {:.3} (brute force {by_brute_force:.3}), brute force \
             ({}, {}) cost {:.3}, {:.1}° from the truth",
            found.template,
            found.roll,
            found.cost,
            brute[0].1,
            brute[0].2,
            brute[0].0,
            angular_distance(truth.quat(), found.pose.quat()).to_degrees()
        );
        assert_eq!((brute[0].1, brute[0].2), (v, k), "{category:?}: brute force finds the query's own hypothesis");
        if (found.template, found.roll) == (v, k) {
            same += 1;
            assert!((found.pose.translation - t).length() < 0.05, "{category:?}: {} vs {t}", found.pose.translation);
        } else {
            // A near-symmetric object (the mug turned about its axis): a tie under brute force too.
            assert!(by_brute_force < brute[0].0 + 0.03, "{category:?}: {by_brute_force} vs {}", brute[0].0);
        }
    }
    assert!(same + 1 >= cases.len(), "{same} of {} agree", cases.len());
}
