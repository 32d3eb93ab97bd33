//! Image-based rendering against the exact renderer: reprojected colour matches the ray tracer's, the
//! occlusion test rejects hidden points, the colour term tells a flipped pose from the truth whatever
//! the query's lighting and leads back to it by its gradient, and the novel view of an exactly
//! rendered object takes its colours.

#[path = "support/raytracer.rs"]
#[allow(dead_code)]
mod raytracer;
#[path = "support/textured.rs"]
mod textured;

use burn::tensor::Device;
use glam::{Quat, Vec3};
use latentfusion_core::Rigid;
use latentfusion_generator::procedural::Category;
use latentfusion_pose::frame::{PoseBatch, ScoringFrame};
use latentfusion_pose::ibr::term::ColorTerm;
use latentfusion_pose::ibr::{IbrSettings, ReferenceView, nearest_views, reproject};
use latentfusion_pose::query::Query;
use textured::{CROP, CROP_DIST, looking_from, references, render_view, surface_points, textured_object};

/// The flat values of a tensor.
fn values<const D: usize>(t: burn::tensor::Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_into_vec::<f32>().expect("f32 tensor")
}

#[test]
fn reprojected_colour_matches_the_ray_tracer_inside_the_valid_mask() {
    for (category, index) in [(Category::Primitives, 0), (Category::Mug, 1), (Category::Chair, 2)] {
        let object = textured_object(category, index);
        let refs = references(&object);
        let novel = render_view(&object, looking_from(Vec3::new(0.3, -0.5, 0.8), 0.4));
        let (pixels, points) = surface_points(&novel);
        let eye = novel.camera.camera_from_object.inverse().translation;
        let colours = reproject(&refs, &points, eye, &IbrSettings::default());
        let (mut squared, mut valid) = (0.0f64, 0usize);
        for (&i, c) in pixels.iter().zip(&colours) {
            let Some(c) = c else { continue };
            let truth = novel.color.as_raw()[3 * i..3 * i + 3].iter().map(|&v| f64::from(v));
            squared += truth.zip(c.to_array()).map(|(t, p)| (t - 255.0 * f64::from(p)).powi(2)).sum::<f64>();
            valid += 1;
        }
        let psnr = 10.0 * (255.0f64.powi(2) / (squared / (3 * valid) as f64)).log10();
        let coverage = valid as f32 / pixels.len() as f32;
        eprintln!("{category:?}: PSNR {psnr:.1} dB over {valid} of {} pixels", pixels.len());
        assert!(psnr >= 25.0, "{category:?}: PSNR {psnr:.1} dB");
        assert!(coverage > 0.8, "{category:?}: {coverage} of the object's pixels reprojected");
    }
}

#[test]
fn the_occlusion_test_rejects_hidden_points_and_weights_prefer_near_views() {
    let object = textured_object(Category::Primitives, 0);
    let refs = references(&object);
    let novel = render_view(&object, looking_from(Vec3::new(0.3, -0.5, 0.8), 0.4));
    let (_, points) = surface_points(&novel);
    let eye = novel.camera.camera_from_object.inverse().translation;
    let seen = |view: &ReferenceView| {
        let one = IbrSettings { neighbours: 1, ..IbrSettings::default() };
        reproject(std::slice::from_ref(view), &points, eye, &one).iter().filter(|c| c.is_some()).count() as f32
    };
    // From the far side the object's near side hides them, but for its silhouette.
    let by_angle = nearest_views(&refs, eye, refs.len());
    let (near, far) = (seen(&refs[by_angle[0].0]), seen(&refs[by_angle[refs.len() - 1].0]));
    let n = points.len() as f32;
    eprintln!("{n} points: {near} seen by the nearest reference, {far} by the farthest");
    assert!(near > 0.6 * n && far < 0.1 * n, "{near} and {far} of {n}");
    let nearest = nearest_views(&refs, refs[3].direction(), 3);
    assert_eq!(nearest[0].0, 3);
    assert!((nearest[0].1 - 1.0).abs() < 1e-5 && nearest[1].1 < 1.0 && nearest[2].1 <= nearest[1].1, "{nearest:?}");
}

/// The ray-traced query at `pose` with its colour channels mapped by `gain` and `offset`.
fn query_at(object: &latentfusion_generator::render::Object, pose: Rigid, gain: Vec3, offset: Vec3) -> Query {
    let mut view = render_view(object, pose);
    for p in view.color.pixels_mut() {
        for k in 0..3 {
            p.0[k] = (gain[k] * f32::from(p.0[k]) + offset[k]).round().clamp(0.0, 255.0) as u8;
        }
    }
    Query { intrinsics: view.camera.intrinsics, color: view.color, depth: view.depth, mask: view.mask }
}

fn term_for(query: &Query, views: &[ReferenceView], centre: Vec3) -> ColorTerm {
    let frame = ScoringFrame::new(query, centre, (CROP as usize, CROP_DIST), 128, 1.2);
    ColorTerm::new(query, &frame, views, IbrSettings::default(), 1.0)
}

fn losses(term: &ColorTerm, poses: &[Rigid]) -> Vec<f32> {
    values(term.losses(&PoseBatch::from_poses(poses, &Device::flex())))
}

/// The pose turned 180° about the camera's axis `axis` through the object's centre.
fn flipped(pose: Rigid, axis: Vec3) -> Rigid {
    Rigid::from_quat(Quat::from_axis_angle(axis, std::f32::consts::PI) * pose.quat(), pose.translation)
}

#[test]
fn a_flipped_pose_scores_worse_than_the_truth_whatever_the_query_lighting() {
    for (category, index) in [(Category::Primitives, 0), (Category::Bottle, 3)] {
        let object = textured_object(category, index);
        let views = references(&object);
        let truth = looking_from(Vec3::new(-0.4, 0.6, 0.5), 1.1);
        let plain = term_for(&query_at(&object, truth, Vec3::ONE, Vec3::ZERO), &views, truth.translation);
        assert!(plain.len() > 300, "{} points", plain.len());
        let poses = [truth, flipped(truth, Vec3::X), flipped(truth, Vec3::Y), flipped(truth, Vec3::Z)];
        let scores = losses(&plain, &poses);
        eprintln!("{category:?}: truth and flips {scores:?}");
        assert!(scores[0] < 0.35, "{category:?}: {scores:?}");
        assert!(scores[1..].iter().all(|&s| s > scores[0] + 0.25), "{category:?}: {scores:?}");
        // Another lighting of the query: each channel scaled and offset.
        let lit = query_at(&object, truth, Vec3::new(0.6, 0.8, 0.7), Vec3::new(40.0, 10.0, 25.0));
        let relit = losses(&term_for(&lit, &views, truth.translation), &poses);
        for (a, b) in scores.iter().zip(&relit) {
            assert!((a - b).abs() < 0.03, "{category:?}: {scores:?} vs {relit:?}");
        }
    }
}

#[test]
fn gradients_lead_back_to_the_truth() {
    let object = textured_object(Category::Primitives, 0);
    let views = references(&object);
    let truth = looking_from(Vec3::new(-0.4, 0.6, 0.5), 1.1);
    let term = term_for(&query_at(&object, truth, Vec3::ONE, Vec3::ZERO), &views, truth.translation);
    let off =
        Rigid::from_quat(Quat::from_rotation_y(0.04) * truth.quat(), truth.translation + Vec3::new(0.02, -0.01, 0.0));
    let device = Device::flex().autodiff();
    let mut batch = PoseBatch::from_poses(&[off], &device);
    batch.translation = batch.translation.require_grad();
    let loss = term.losses(&batch);
    let grad = values(batch.translation.grad(&loss.clone().sum().backward()).expect("gradient w.r.t. t"));
    assert!(grad.iter().all(|g| g.is_finite()) && grad.iter().any(|g| g.abs() > 1e-4), "{grad:?}");
    let step = Vec3::from_slice(&grad).normalize() * 0.005;
    let moved = Rigid { translation: off.translation - step, ..off };
    let [before, after] = losses(&term, &[off, moved])[..] else { unreachable!() };
    assert!(after < before, "{before} -> {after}");
    assert!(losses(&term, &[truth])[0] < before, "the truth scores best");
}

#[test]
fn the_novel_view_of_an_exactly_rendered_object_takes_its_colours() {
    let object = textured_object(Category::Primitives, 0);
    let refs = references(&object);
    // The exact renderer's 64 px crops of 1.4 diameters, upsampled to the full frame.
    let tracer = raytracer::RayTracer::new(&object.mesh, 64, 1.4 * textured::K.fx / 64.0);
    let pose = looking_from(Vec3::new(0.3, -0.5, 0.8), 0.4);
    let truth = render_view(&object, pose);
    let camera = latentfusion_core::Camera::new(textured::K, pose);
    let novel = latentfusion_pose::ibr::novel::novel_view(&tracer, &refs, &camera, &IbrSettings::default());
    let (mut squared, mut seen) = (0.0f64, 0usize);
    for (i, v) in novel.valid.as_raw().iter().enumerate() {
        if *v == 255 {
            let (a, b) = (&novel.color.as_raw()[3 * i..3 * i + 3], &truth.color.as_raw()[3 * i..3 * i + 3]);
            squared += a.iter().zip(b).map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2)).sum::<f64>();
            seen += 1;
        }
    }
    let psnr = 10.0 * (255.0f64.powi(2) / (squared / (3 * seen) as f64)).log10();
    let object_pixels = truth.mask_area();
    eprintln!(
        "novel view: PSNR {psnr:.1} dB over {seen} pixels, coverage {:.3}, object {object_pixels}",
        novel.coverage()
    );
    assert!(psnr >= 22.0, "{psnr}");
    assert!(novel.coverage() > 0.8 && seen as f32 > 0.8 * object_pixels as f32, "{} {seen}", novel.coverage());
    assert_eq!(novel.nearest, nearest_views(&refs, pose.inverse().translation, 1)[0].0);
    assert_eq!(novel.side_by_side(&refs, 2).dimensions(), (4 * CROP, 2 * CROP));
}
