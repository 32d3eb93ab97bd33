//! The rasteriser against the ray tracer it replaces for primary visibility: on procedural objects
//! and the shared meshes, mask IoU >= 0.999, median |Δz| <= 1e-5 diameters and colour PSNR >= 40 dB
//! between the two renders of the same view; plus exact watertightness on shared edges.

use std::path::Path;

use glam::{Quat, Vec3};
use latentfusion_core::{Camera, Intrinsics, Rigid, View, seed};

use super::integrator::{Primary, render_with};
use super::raster::Raster;
use super::tests::{cube, icosphere};
use super::*;
use crate::config::GenerateConfig;
use crate::mesh::{TriMesh, load_mesh};
use crate::procedural::{Category, random_object};
use crate::scene::{sample_lights, sample_materials, sample_pose, view_camera};
use crate::texture::TextureLibrary;

/// Mask IoU, median |Δz| over pixels both hit, and colour PSNR (dB) of two views of one camera.
fn agreement(a: &View, b: &View) -> (f64, f32, f64) {
    let (ma, mb) = (a.mask.as_raw(), b.mask.as_raw());
    let both = ma.iter().zip(mb).filter(|(x, y)| **x > 0 && **y > 0).count();
    let either = ma.iter().zip(mb).filter(|(x, y)| **x > 0 || **y > 0).count();
    let mut dz: Vec<f32> = (0..ma.len())
        .filter(|&i| ma[i] > 0 && mb[i] > 0)
        .map(|i| (a.depth.as_raw()[i] - b.depth.as_raw()[i]).abs())
        .collect();
    dz.sort_by(f32::total_cmp);
    let se: f64 =
        a.color.as_raw().iter().zip(b.color.as_raw()).map(|(x, y)| (f64::from(*x) - f64::from(*y)).powi(2)).sum();
    let mse = se / a.color.as_raw().len() as f64;
    let psnr = if mse == 0.0 { f64::INFINITY } else { 10.0 * (255.0f64 * 255.0 / mse).log10() };
    (both as f64 / either.max(1) as f64, dz.get(dz.len() / 2).copied().unwrap_or(0.0), psnr)
}

/// Renders `views` random views of `mesh` (normalised to `diameter`, random materials and lights as
/// `generate` draws them) with rasterised and with traced primary visibility, and checks agreement.
fn check_agreement(name: &str, mut mesh: TriMesh, views: u64, mode: crate::config::Mode) {
    let cfg = GenerateConfig { mode, ..Default::default() };
    let mut rng = seed::rng(17, &[views]);
    let diameter = 0.75;
    mesh.normalize(diameter);
    let materials = sample_materials(&cfg, mesh.materials.len(), &TextureLibrary::procedural(), &mut rng);
    let object = Object::new(mesh, materials);
    let settings = RenderSettings::default();
    let mut covered = 0;
    for v in 0..views {
        let pose = sample_pose(&cfg, diameter / 2.0, &mut rng);
        let lights = sample_lights(&cfg, pose.translation, &mut rng);
        let camera = view_camera(&cfg, pose);
        assert!(Raster::new(&object.mesh, &camera, object.screen_bounds(&camera)).is_some());
        let raster = render_with(&object, &camera, &lights, &settings, v, Primary::Raster).0;
        let traced = render_with(&object, &camera, &lights, &settings, v, Primary::Trace).0;
        let (iou, dz, psnr) = agreement(&raster, &traced);
        covered += traced.mask.as_raw().iter().filter(|m| **m > 0).count();
        assert!(iou >= 0.999, "{name} view {v}: mask IoU {iou}");
        assert!(dz <= 1e-5 * diameter, "{name} view {v}: median |dz| {dz}");
        assert!(psnr >= 40.0, "{name} view {v}: colour PSNR {psnr} dB");
    }
    assert!(covered as u64 > 200 * views, "{name}: objects too small in the test views ({covered} pixels)");
}

#[test]
fn rasterised_visibility_agrees_with_the_ray_tracer_on_procedural_objects() {
    let mut rng = seed::rng(23, &[]);
    for (i, category) in Category::ALL.iter().enumerate() {
        let (_, mesh) = random_object(&[*category], &mut rng);
        let mode = if i % 2 == 0 { crate::config::Mode::Full } else { crate::config::Mode::Crop };
        check_agreement(category.name(), mesh, 3, mode);
    }
}

#[test]
fn rasterised_visibility_agrees_with_the_ray_tracer_on_the_shared_meshes() {
    let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data/meshes"));
    if !dir.exists() {
        eprintln!("skipping: {} absent", dir.display());
        return;
    }
    for name in ["bunny.obj", "duck/duck.obj", "teddy.obj", "soccerball.obj"] {
        let mesh = load_mesh(&dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        check_agreement(name, mesh, 4, crate::config::Mode::Full);
    }
}

/// A camera looking down +z at the plane z = 1 with pixel centres on dyadic rationals, so that edge
/// functions through pixel centres evaluate to exactly zero.
fn exact_camera() -> Camera {
    let k = Intrinsics { width: 32, height: 32, fx: 16.0, fy: 16.0, cx: 16.0, cy: 16.0 };
    Camera::new(k, Rigid::IDENTITY)
}

#[test]
fn pixel_centres_on_shared_edges_go_to_exactly_one_triangle() {
    // A fan of 8 triangles around the image centre on z = 1 whose edges pass through pixel centres
    // (the diagonals and the centre row and column), both windings mixed: every pixel centre inside
    // the square, edges and the shared vertex included, is covered by exactly one triangle.
    let c = 0.5 / 16.0; // pixel (16, 16)'s centre
    let r = 12.0 / 16.0;
    let ring: Vec<Vec3> = (0..8)
        .map(|i| {
            let (dx, dy) = [(1., 0.), (1., 1.), (0., 1.), (-1., 1.), (-1., 0.), (-1., -1.), (0., -1.), (1., -1.)][i];
            Vec3::new(c + r * dx, c + r * dy, 1.0)
        })
        .collect();
    let mut positions = vec![Vec3::new(c, c, 1.0)];
    positions.extend(ring);
    let triangles =
        (0..8u32).map(|i| if i % 2 == 0 { [0, 1 + i, 1 + (i + 1) % 8] } else { [0, 1 + (i + 1) % 8, 1 + i] });
    let mesh = TriMesh { positions, triangles: triangles.collect(), ..Default::default() };
    let counts = super::raster::coverage_counts(&mesh, &exact_camera());
    // The fan spans pixel centres 4..=28; its outer edges go through centres too (top-left rule:
    // the left and top ones are in), so check the interior, and nothing outside.
    for y in 0..32 {
        for x in 0..32 {
            let expected = match (x, y) {
                (5..=27, 5..=27) => 1,
                (4..=28, 4..=28) => counts[y * 32 + x].min(1),
                _ => 0,
            };
            assert_eq!(counts[y * 32 + x], expected, "pixel ({x}, {y})");
        }
    }
}

#[test]
fn views_reaching_behind_the_camera_are_traced() {
    let object = Object::new(cube(0.5), vec![Material::plain(Vec3::splat(0.5))]);
    // Off-centre principal point: no pixel centre's ray meets a face diagonal (the ray tracer's
    // triangle test is not watertight).
    let k = Intrinsics { width: 64, height: 48, fx: 40.0, fy: 40.0, cx: 32.3, cy: 24.1 };
    let inside = Camera::new(k, Rigid::from_quat(Quat::IDENTITY, Vec3::new(0.0, 0.0, 0.2)));
    assert!(Raster::new(&object.mesh, &inside, object.screen_bounds(&inside)).is_none());
    // The camera sits inside the cube: every pixel sees a face, the one ahead 0.7 deep.
    let view = render(&object, &inside, &[], &RenderSettings::default(), 0);
    assert!(view.mask.as_raw().iter().all(|m| *m == 255));
    assert!((view.depth.get_pixel(32, 24).0[0] - 0.7).abs() < 1e-5);
}

#[test]
fn rasterised_output_is_identical_for_any_thread_count() {
    let object = Object::new(icosphere(4), vec![Material::plain(Vec3::splat(0.5))]);
    let k = Intrinsics { width: 160, height: 120, fx: 150.0, fy: 151.0, cx: 78.36, cy: 61.54 };
    let cam = Camera::new(k, Rigid::from_quat(Quat::from_rotation_y(0.3), Vec3::new(0.1, 0.0, 2.5)));
    let lights = [Light::Point { position: [1.0, -1.0, 0.0], intensity: [4.0; 3] }];
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| render(&object, &cam, &lights, &RenderSettings::default(), 42))
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.color.as_raw(), b.color.as_raw());
    assert_eq!(a.depth.as_raw(), b.depth.as_raw());
    assert_eq!(a.mask.as_raw(), b.mask.as_raw());
}

#[test]
fn band_shading_with_shadow_packets_gives_the_per_pixel_bytes() {
    // Procedural objects under their random materials and 3-8 lights: the band path (packets of
    // shadow rays) and the per-pixel path (one traversal per shadow ray) give the same bytes.
    let cfg = GenerateConfig::default();
    let mut rng = seed::rng(41, &[]);
    for category in [Category::Chair, Category::Lamp, Category::Assembly] {
        let (_, mut mesh) = random_object(&[category], &mut rng);
        mesh.normalize(0.75);
        let materials = sample_materials(&cfg, mesh.materials.len(), &TextureLibrary::procedural(), &mut rng);
        let object = Object::new(mesh, materials);
        for v in 0..2 {
            let pose = sample_pose(&cfg, 0.375, &mut rng);
            let lights = sample_lights(&cfg, pose.translation, &mut rng);
            let camera = view_camera(&cfg, pose);
            let settings = RenderSettings::default();
            let run = |batched| {
                super::integrator::render_view(&object, &camera, &lights, &settings, (v, Primary::Raster, batched))
            };
            let ((a, rays_a), (b, rays_b)) = (run(true), run(false));
            assert_eq!(a.color.as_raw(), b.color.as_raw(), "{category:?} view {v}");
            assert_eq!((a.depth.as_raw(), rays_a), (b.depth.as_raw(), rays_b), "{category:?} view {v}");
        }
    }
}
