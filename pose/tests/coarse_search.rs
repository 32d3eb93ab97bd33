//! The coarse search recovers known poses through an exact renderer: the generator's ray tracer
//! behind the renderer trait, full-frame queries of asymmetric procedural objects at random poses.

#[path = "support/raytracer.rs"]
mod raytracer;

use glam::Vec3;
use latentfusion_core::rotation::{angular_distance, random_rotation};
use latentfusion_core::{Intrinsics, Rigid, seed};
use latentfusion_generator::procedural::{Category, object};
use latentfusion_generator::scene::sphere_in_frame;
use latentfusion_pose::coarse::{CoarseConfig, coarse_search};
use rand::Rng;
use rayon::prelude::*;
use raytracer::RayTracer;

/// Crop side S of the test renderer.
const CROP: usize = 32;
/// Object units the crop spans at any depth (the object's diameter is 1).
const CROP_SPAN: f32 = 1.4;

/// The original camera at half resolution (320 × 240).
fn query_camera() -> Intrinsics {
    let k = Intrinsics::ORIGINAL;
    Intrinsics { fx: k.fx / 2.0, fy: k.fy / 2.0, cx: k.cx / 2.0, cy: k.cy / 2.0, width: 320, height: 240 }
}

/// A renderer of object `index`: chairs and random assemblies, normalised to diameter 1.
fn tracer(index: u64) -> RayTracer {
    let mut rng = seed::rng(2024, &[index]);
    let chairs_only = std::env::var("LF_CHAIRS").is_ok();
    let category = if index % 2 == 0 || chairs_only { Category::Chair } else { Category::Assembly };
    let mut mesh = object(category, &mut rng);
    mesh.normalize(1.0);
    // The zoom box is S·d′/z px wide: CROP_SPAN units at depth z for the query camera's focal length.
    let crop = std::env::var("LF_CROP").ok().and_then(|v| v.parse().ok()).unwrap_or(CROP);
    let span = std::env::var("LF_SPAN").ok().and_then(|v| v.parse().ok()).unwrap_or(CROP_SPAN);
    RayTracer::new(&mesh, crop, span * query_camera().fx / crop as f32)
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

/// (rotation error in degrees, translation error) of the best candidate for each query.
fn errors(config: &CoarseConfig, objects: u64, poses: u64) -> Vec<(f32, f32)> {
    let tracers: Vec<RayTracer> = (0..objects).map(tracer).collect();
    let jobs: Vec<(u64, u64)> = (0..objects).flat_map(|o| (0..poses).map(move |p| (o, p))).collect();
    jobs.par_iter()
        .map(|&(o, p)| {
            let truth = random_pose(&mut seed::rng(7, &[o, p]));
            let query = tracers[o as usize].query(&query_camera(), &truth);
            let config = CoarseConfig { seed: o * 1000 + p, ..config.clone() };
            let best = coarse_search(&tracers[o as usize], &query, &config).expect("valid query")[0];
            if std::env::var("LF_TRUTH").is_ok() {
                let mut c2 = config.clone();
                c2.num_iters = 0;
                let truth_loss = diag_loss(&tracers[o as usize], &query, &config, &[truth, best.pose]);
                eprintln!("  truth loss {:?}", truth_loss);
            }
            let rot = angular_distance(best.pose.quat(), truth.quat()).to_degrees();
            let trans = (best.pose.translation - truth.translation).length();
            eprintln!("object {o} pose {p}: {rot:6.2}° {trans:.4} loss {:.5}", best.loss);
            (rot, trans)
        })
        .collect()
}

/// The search settings the test uses.
fn test_config() -> CoarseConfig {
    CoarseConfig { frame_size: 64, ..CoarseConfig::quick() }
}

#[test]
fn recovers_known_poses_of_asymmetric_objects() {
    let errs = errors(&test_config(), 5, 10);
    let hits = errs.iter().filter(|(r, t)| *r < 5.0 && *t < 0.05).count();
    eprintln!("within (5°, 5 cm): {hits}/{}", errs.len());
    assert!(hits * 100 >= 95 * errs.len(), "{hits}/{} within (5°, 0.05)", errs.len());
}

#[test]
fn diag_explore() {
    let env = |k: &str, d: f64| std::env::var(k).ok().and_then(|v| v.parse().ok()).unwrap_or(d);
    let base = if env("LF_SLOW", 0.0) > 0.0 { CoarseConfig::slow() } else { CoarseConfig::quick() };
    let config = CoarseConfig {
        frame_size: env("LF_FRAME", 32.0) as usize,
        num_iters: env("LF_ITERS", base.num_iters as f64) as usize,
        num_samples: env("LF_SAMPLES", base.num_samples as f64) as usize,
        num_elites: env("LF_ELITES", base.num_elites as f64) as usize,
        quaternion_std: env("LF_QSTD", base.quaternion_std as f64) as f32,
        translation_std: env("LF_TSTD", base.translation_std as f64) as f32,
        learning_rate: env("LF_LR", base.learning_rate as f64) as f32,
        batch_size: env("LF_BS", 32.0) as usize,
        frame_margin: env("LF_MARGIN", 1.5) as f32,
        sample_flipped: env("LF_FLIP", 1.0) > 0.0,
        ..base
    };
    let start = std::time::Instant::now();
    let errs = errors(&config, env("LF_OBJ", 2.0) as u64, env("LF_POSES", 5.0) as u64);
    let hits = errs.iter().filter(|(r, t)| *r < 5.0 && *t < 0.05).count();
    let rot = errs.iter().filter(|(r, _)| *r < 5.0).count();
    let tr = errs.iter().filter(|(_, t)| *t < 0.05).count();
    eprintln!("{config:?}\nhits {hits}/{} rot {rot} trans {tr} in {:?}", errs.len(), start.elapsed());
}

#[test]
fn diag_loss_landscape() {
    use burn::tensor::Device;
    use latentfusion_pose::coarse::initial_translation;
    use latentfusion_pose::frame::{PoseBatch, ScoringFrame};
    use latentfusion_pose::losses::{LossWeights, frame_losses};
    use latentfusion_pose::renderer::PoseRenderer;
    for o in 0..2u64 {
        let tr = tracer(o);
        for p in 0..3u64 {
            let truth = random_pose(&mut seed::rng(7, &[o, p]));
            let query = tr.query(&query_camera(), &truth);
            let t0 = initial_translation(&query).unwrap();
            let cfg = test_config();
            let margin = cfg.frame_margin * tr.size() as f32 / cfg.frame_size as f32;
            let frame = ScoringFrame::new(&query, t0, cfg.frame_size, tr.camera_dist(), margin);
            let device = Device::flex();
            let target = frame.target(&device);
            let mut poses = vec![truth];
            for deg in [2.0f32, 5.0, 10.0, 20.0] {
                poses.push(Rigid::from_quat(truth.quat() * glam::Quat::from_rotation_y(deg.to_radians()), truth.translation));
            }
            for d in [0.01f32, 0.03, 0.1] {
                poses.push(Rigid::from_quat(truth.quat(), truth.translation + Vec3::new(0.0, 0.0, d)));
                poses.push(Rigid::from_quat(truth.quat(), truth.translation + Vec3::new(d, 0.0, 0.0)));
            }
            poses.push(Rigid::from_quat(truth.quat(), t0));
            let batch = PoseBatch::from_poses(&poses, &device);
            let pred = frame.predict(&tr, &batch);
            let l = frame_losses(&pred, &target, &LossWeights { depth: 1.0, ..Default::default() });
            let v: Vec<f32> = l.into_data().convert::<f32>().to_vec().unwrap();
            eprintln!("o{o} p{p} t {:?} t0 {:?}\n  losses {:?}", truth.translation, t0, v);
        }
    }
}

#[test]
fn diag_timing() {
    use burn::tensor::Device;
    use latentfusion_pose::coarse::initial_translation;
    use latentfusion_pose::frame::{PoseBatch, ScoringFrame};
    use latentfusion_pose::losses::{LossWeights, frame_losses};
    use latentfusion_pose::renderer::PoseRenderer;
    use std::time::Instant;
    let tr = tracer(0);
    let truth = random_pose(&mut seed::rng(7, &[0, 0]));
    let query = tr.query(&query_camera(), &truth);
    let t0 = initial_translation(&query).unwrap();
    let cfg = CoarseConfig { frame_size: std::env::var("LF_FRAME").ok().and_then(|v| v.parse().ok()).unwrap_or(64), ..test_config() };
    let margin = cfg.frame_margin * tr.size() as f32 / cfg.frame_size as f32;
    let frame = ScoringFrame::new(&query, t0, cfg.frame_size, tr.camera_dist(), margin);
    let device = Device::flex();
    let target = frame.target(&device);
    let mut rng = seed::rng(1, &[]);
    let poses: Vec<Rigid> = (0..256).map(|_| Rigid::from_quat(random_rotation(&mut rng), t0)).collect();
    for bs in [32usize, 128, 256] {
        let start = Instant::now();
        for chunk in poses.chunks(bs) {
            let batch = PoseBatch::from_poses(chunk, &device);
            let cams = latentfusion_trainer::transform::CameraBatch {
                intrinsics: burn::tensor::Tensor::zeros([chunk.len(), 3, 3], &device) + burn::tensor::Tensor::<2>::from_floats(frame.intrinsics.k(), &device).unsqueeze::<3>(),
                rotation: batch.rotation.clone(),
                translation: batch.translation.clone(),
                viewport: latentfusion_pose::frame::zoom_viewports(&frame.intrinsics, batch.translation.clone(), tr.size(), tr.camera_dist()),
            };
            let _ = tr.render(&cams).depth.into_data();
        }
        let render = start.elapsed();
        let start = Instant::now();
        for chunk in poses.chunks(bs) {
            let batch = PoseBatch::from_poses(chunk, &device);
            let pred = frame.predict(&tr, &batch);
            let l = frame_losses(&pred, &target, &LossWeights { depth: 1.0, ..Default::default() });
            let _ = l.into_data();
        }
        eprintln!("bs {bs}: render {:?} total {:?}", render, start.elapsed());
    }
}

fn diag_loss(tr: &RayTracer, query: &latentfusion_pose::query::Query, cfg: &CoarseConfig, poses: &[Rigid]) -> Vec<f32> {
    use burn::tensor::Device;
    use latentfusion_pose::coarse::initial_translation;
    use latentfusion_pose::frame::{PoseBatch, ScoringFrame};
    use latentfusion_pose::losses::frame_losses;
    use latentfusion_pose::renderer::PoseRenderer;
    let t0 = initial_translation(query).unwrap();
    let margin = cfg.frame_margin * tr.size() as f32 / cfg.frame_size as f32;
    let frame = ScoringFrame::new(query, t0, cfg.frame_size, tr.camera_dist(), margin);
    let device = Device::flex();
    let target = frame.target(&device);
    let batch = PoseBatch::from_poses(poses, &device);
    let pred = frame.predict(tr, &batch);
    frame_losses(&pred, &target, &cfg.weights).into_data().convert::<f32>().to_vec().unwrap()
}

#[test]
fn diag_dump() {
    let k = query_camera();
    for o in 0..6u64 {
        let tr = tracer(o);
        let mut imgs = Vec::new();
        for p in 0..4u64 {
            let truth = random_pose(&mut seed::rng(7, &[o, p]));
            imgs.push(tr.query(&k, &truth));
        }
        let (w, h) = (k.width, k.height);
        let mut out = image::GrayImage::new(w * 4, h);
        for (i, q) in imgs.iter().enumerate() {
            for y in 0..h {
                for x in 0..w {
                    let d = q.depth_at(x, y);
                    let v = if d > 0.0 { (255.0 - (d - 1.0) * 100.0).clamp(30.0, 255.0) as u8 } else { 0 };
                    out.put_pixel(i as u32 * w + x, y, image::Luma([v]));
                }
            }
        }
        out.save(format!("/tmp/obj{o}.png")).unwrap();
    }
}

#[test]
fn diag_scan() {
    let env = |k: &str, d: f64| std::env::var(k).ok().and_then(|v| v.parse().ok()).unwrap_or(d);
    let o = env("LF_O", 0.0) as u64;
    let p = env("LF_P", 1.0) as u64;
    let tr = tracer(o);
    let truth = random_pose(&mut seed::rng(7, &[o, p]));
    let query = tr.query(&query_camera(), &truth);
    let cfg = CoarseConfig { frame_size: env("LF_FRAME", 32.0) as usize, frame_margin: env("LF_MARGIN", 1.5) as f32, ..CoarseConfig::quick() };
    eprintln!("truth {:?} t0 {:?}", truth.translation, latentfusion_pose::coarse::initial_translation(&query).unwrap());
    for axis in 0..3 {
        let poses: Vec<Rigid> = [-0.04f32, -0.02, -0.01, 0.0, 0.01, 0.02, 0.04].iter().map(|&d| {
            let mut t = truth.translation;
            t[axis] += d;
            Rigid::from_quat(truth.quat(), t)
        }).collect();
        eprintln!("t axis {axis}: {:?}", diag_loss(&tr, &query, &cfg, &poses));
    }
    for axis in [Vec3::X, Vec3::Y, Vec3::Z] {
        let poses: Vec<Rigid> = [-6.0f32, -3.0, -1.0, 0.0, 1.0, 3.0, 6.0].iter().map(|&d| {
            Rigid::from_quat(glam::Quat::from_axis_angle(axis, d.to_radians()) * truth.quat(), truth.translation)
        }).collect();
        eprintln!("r axis {axis}: {:?}", diag_loss(&tr, &query, &cfg, &poses));
    }
}

#[test]
fn diag_pixels() {
    use burn::tensor::Device;
    use latentfusion_pose::coarse::initial_translation;
    use latentfusion_pose::frame::{PoseBatch, ScoringFrame};
    use latentfusion_pose::renderer::PoseRenderer;
    let env = |k: &str, d: f64| std::env::var(k).ok().and_then(|v| v.parse().ok()).unwrap_or(d);
    let (o, p) = (env("LF_O", 0.0) as u64, env("LF_P", 1.0) as u64);
    let tr = tracer(o);
    let truth = random_pose(&mut seed::rng(7, &[o, p]));
    let query = tr.query(&query_camera(), &truth);
    let r = env("LF_FRAME", 32.0) as usize;
    let t0 = initial_translation(&query).unwrap();
    let margin = 1.5 * tr.size() as f32 / r as f32;
    let frame = ScoringFrame::new(&query, t0, r, tr.camera_dist(), margin);
    let device = Device::flex();
    let target = frame.target(&device);
    let dz = env("LF_DZ", 0.0) as f32;
    let pose = Rigid::from_quat(truth.quat(), truth.translation + Vec3::new(0.0, 0.0, dz));
    let pred = frame.predict(&tr, &PoseBatch::from_poses(&[pose], &device));
    let v = |t: burn::tensor::Tensor<4>| t.into_data().convert::<f32>().to_vec::<f32>().unwrap();
    let (dh, mh, ds, ms) = (v(pred.depth), v(pred.mask), v(target.depth), v(target.mask));
    let mut rows = String::new();
    let (mut inner, mut ni, mut edge) = (0.0, 0, 0.0);
    for j in 0..r {
        for i in 0..r {
            let k = j * r + i;
            let e = (dh[k] - ds[k]).abs();
            if mh[k] > 0.99 && ms[k] > 0.5 { inner += e; ni += 1; } else { edge += e; }
            rows.push(if ms[k] > 0.5 { if mh[k] > 0.5 { '#' } else { 'q' } } else if mh[k] > 0.5 { 'r' } else if mh[k] > 0.01 { '.' } else { ' ' });
        }
        rows.push('\n');
    }
    eprintln!("{rows}\ninner mean {} over {ni}, inner sum/R² {}, edge sum/R² {}", inner / ni as f32, inner / (r * r) as f32, edge / (r * r) as f32);
    let ctr = (r / 2) * r + r / 2;
    eprintln!("centre pred {} target {}", dh[ctr], ds[ctr]);
}
