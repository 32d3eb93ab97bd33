//! Known-answer tests of the renderer: analytic sphere and box depth and silhouettes, the direct
//! lighting formula, hard shadows, and determinism across thread counts.

use glam::{Quat, Vec2, Vec3};
use latentfusion_core::{Camera, Intrinsics, Rigid};

use super::*;
use crate::mesh::TriMesh;

/// Unit-radius icosphere with `levels` subdivisions (vertices on the sphere).
pub(super) fn icosphere(levels: u32) -> TriMesh {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut p: Vec<Vec3> = [
        [-1., t, 0.],
        [1., t, 0.],
        [-1., -t, 0.],
        [1., -t, 0.],
        [0., -1., t],
        [0., 1., t],
        [0., -1., -t],
        [0., 1., -t],
        [t, 0., -1.],
        [t, 0., 1.],
        [-t, 0., -1.],
        [-t, 0., 1.],
    ]
    .iter()
    .map(|v| Vec3::from(*v).normalize())
    .collect();
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid = std::collections::HashMap::new();
        let mut next = Vec::with_capacity(f.len() * 4);
        for [a, b, c] in f {
            let mut m = |i: u32, j: u32| {
                *mid.entry((i.min(j), i.max(j))).or_insert_with(|| {
                    p.push((p[i as usize] + p[j as usize]).normalize());
                    p.len() as u32 - 1
                })
            };
            let (ab, bc, ca) = (m(a, b), m(b, c), m(c, a));
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = next;
    }
    let normals = p.clone();
    TriMesh { positions: p, normals, triangles: f, ..Default::default() }
}

/// Axis-aligned cube [-h, h]³, 12 triangles.
pub(super) fn cube(h: f32) -> TriMesh {
    let positions = (0..8)
        .map(|i| {
            Vec3::new(if i & 1 == 0 { -h } else { h }, if i & 2 == 0 { -h } else { h }, if i & 4 == 0 { -h } else { h })
        })
        .collect();
    let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
    let triangles = quads.iter().flat_map(|[a, b, c, d]| [[*a, *b, *c], [*a, *c, *d]]).collect();
    TriMesh { positions, triangles, ..Default::default() }
}

fn camera(q: Quat, t: Vec3) -> Camera {
    Camera::new(
        Intrinsics { width: 160, height: 120, fx: 150.0, fy: 151.0, cx: 78.36, cy: 61.54 },
        Rigid::from_quat(q, t),
    )
}

fn gray() -> Vec<Material> {
    vec![Material::plain(Vec3::splat(0.5))]
}

/// Analytic ray-sphere and ray-box z-depths of the pixel-centre rays (object at camera-frame `t`).
fn analytic_depth(cam: &Camera, x: u32, y: u32, hit: impl Fn(Vec3, Vec3) -> Option<(f32, f32)>) -> Option<(f32, f32)> {
    let d_cam = cam.intrinsics.ray_direction(Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
    let inv = cam.camera_from_object.inverse();
    hit(inv.translation, inv.vector(d_cam))
}

/// z-depth (the ray's z is 1) and cosine of incidence of the first hit.
fn sphere_hit(r: f32) -> impl Fn(Vec3, Vec3) -> Option<(f32, f32)> {
    move |o, d| {
        let (a, b, c) = (d.dot(d), 2.0 * o.dot(d), o.dot(o) - r * r);
        let disc = b * b - 4.0 * a * c;
        (disc >= 0.0).then(|| {
            let t = (-b - disc.sqrt()) / (2.0 * a);
            (t, (o + t * d).normalize().dot(-d.normalize()))
        })
    }
}

/// Slab test; planar faces are exact, so the cosine is reported as 1.
fn box_hit(h: f32) -> impl Fn(Vec3, Vec3) -> Option<(f32, f32)> {
    move |o, d| {
        let t0 = (Vec3::splat(-h) - o) / d;
        let t1 = (Vec3::splat(h) - o) / d;
        let (near, far) = (t0.min(t1).max_element(), t0.max(t1).min_element());
        (near <= far && near > 0.0).then_some((near, 1.0))
    }
}

/// Depth within `tol` where both hit and the surface is not grazing (cos > 0.3: a tessellated curved
/// surface's depth error grows as sagitta / cos); mask disagreements only where the analytic
/// silhouette passes within one pixel (some 8-neighbour is on the other side).
fn check_against_analytic(view: &latentfusion_core::View, hit: impl Fn(Vec3, Vec3) -> Option<(f32, f32)>, tol: f32) {
    let cam = view.camera;
    let (w, h) = (cam.intrinsics.width, cam.intrinsics.height);
    let truth: Vec<Option<(f32, f32)>> = (0..w * h).map(|i| analytic_depth(&cam, i % w, i / w, &hit)).collect();
    let (mut mismatched, mut covered) = (0, 0);
    for y in 0..h {
        for x in 0..w {
            let rendered = view.mask.get_pixel(x, y).0[0] > 0;
            let expected = truth[(y * w + x) as usize];
            covered += expected.is_some() as usize;
            if let (true, Some((z, cos))) = (rendered, expected) {
                let err = (view.depth.get_pixel(x, y).0[0] - z).abs();
                assert!(err <= tol || cos < 0.3, "depth error {err} at ({x}, {y})");
            } else if rendered != expected.is_some() {
                mismatched += 1;
                let near_edge = (-1i32..=1).flat_map(|dy| (-1i32..=1).map(move |dx| (dx, dy))).any(|(dx, dy)| {
                    let (nx, ny) = (x as i32 + dx, y as i32 + dy);
                    nx >= 0
                        && ny >= 0
                        && nx < w as i32
                        && ny < h as i32
                        && truth[(ny as u32 * w + nx as u32) as usize].is_some() == rendered
                });
                assert!(near_edge, "mask wrong away from the silhouette at ({x}, {y})");
            }
        }
    }
    assert!(covered > 1000, "object too small in the test image: {covered} pixels");
    assert!(mismatched * 100 < covered, "{mismatched} mask mismatches of {covered}");
}

#[test]
fn sphere_depth_and_silhouette_match_the_analytic_sphere() {
    let object = Object::new(icosphere(6), gray());
    for (q, t) in [(Quat::IDENTITY, Vec3::new(0.0, 0.0, 2.5)), (Quat::from_rotation_x(0.7), Vec3::new(0.3, -0.2, 3.0))]
    {
        let cam = camera(q, t);
        let view = render(&object, &cam, &[], &RenderSettings::default(), 0);
        // Diameter 2: depth within 1e-4 · diameter (the tessellation's sagitta is ~3e-5 · r).
        check_against_analytic(&view, sphere_hit(1.0), 2e-4);
        // Everywhere, grazing pixels included, the hit point lies on the tessellated sphere's shell.
        for (x, y, z) in view.depth.enumerate_pixels().filter(|p| p.2.0[0] > 0.0).map(|(x, y, z)| (x, y, z.0[0])) {
            let p_cam = cam.intrinsics.unproject(Vec2::new(x as f32 + 0.5, y as f32 + 0.5), z);
            let radius = cam.camera_from_object.inverse().point(p_cam).length();
            assert!((0.9999..=1.00001).contains(&radius), "hit off the sphere: radius {radius} at ({x}, {y})");
        }
    }
}

#[test]
fn box_depth_and_silhouette_match_the_analytic_box() {
    let object = Object::new(cube(0.5), gray());
    let q = Quat::from_euler(glam::EulerRot::XYZ, 0.4, 0.9, -0.3);
    let view = render(&object, &camera(q, Vec3::new(-0.2, 0.1, 2.2)), &[], &RenderSettings::default(), 0);
    check_against_analytic(&view, box_hit(0.5), 1e-4 * 3f32.sqrt());
}

#[test]
fn direct_lighting_matches_the_formula_at_the_centre_pixel() {
    // Face z = -0.5 of the cube faces the camera head-on; a light at the camera centre.
    let object = Object::new(cube(0.5), gray());
    let cam = Camera::new(
        Intrinsics { width: 41, height: 41, fx: 100.0, fy: 100.0, cx: 20.5, cy: 20.5 },
        Rigid::from_quat(Quat::IDENTITY, Vec3::Z * 2.0),
    );
    let (intensity, ambient) = (Vec3::new(3.0, 2.0, 1.0), Vec3::splat(0.05));
    let lights =
        [Light::Point { position: [0.0; 3], intensity: intensity.into() }, Light::Ambient { radiance: ambient.into() }];
    let view = render(&object, &cam, &lights, &RenderSettings::default(), 0);
    let material = &object.materials[0];
    let up = Vec3::Z; // local frame: wo = wi = normal
    let expected = material.bsdf(Vec3::splat(0.5)).f(up, up) * intensity / (1.5 * 1.5) + ambient * 0.5;
    let got = view.color.get_pixel(20, 20).0;
    for c in 0..3 {
        let want = (film::linear_to_srgb(expected[c]) * 255.0).round() as u8;
        assert!(got[c].abs_diff(want) <= 1, "channel {c}: {} vs {want}", got[c]);
    }
    assert!((view.depth.get_pixel(20, 20).0[0] - 1.5).abs() < 1e-5);
}

#[test]
fn shadows_block_point_lights_but_not_ambient() {
    // A plate at z = 0 facing the camera, a small cube at z = -0.5 in front of it, a light off-axis:
    // the plate point seen through pixel (29, 32) lies in the cube's shadow (worked out by hand).
    let mut mesh = cube(1.0);
    for p in &mut mesh.positions {
        *p *= Vec3::new(1.0, 1.0, 0.01);
    }
    let mut blocker = cube(0.1);
    for p in &mut blocker.positions {
        *p += Vec3::new(0.0, 0.0, -0.5);
    }
    mesh.append(blocker);
    let object = Object::new(mesh, vec![Material::plain(Vec3::splat(0.5)); 2]);
    let k = Intrinsics { width: 64, height: 64, fx: 40.0, fy: 40.0, cx: 32.0, cy: 32.0 };
    let cam = Camera::new(k, Rigid::from_quat(Quat::IDENTITY, Vec3::Z * 3.0));
    let lights =
        [Light::Point { position: [1.0, 0.0, 0.0], intensity: [5.0; 3] }, Light::Ambient { radiance: [0.1; 3] }];
    let lit = |shadows| render(&object, &cam, &lights, &RenderSettings { shadows, ..Default::default() }, 0);
    let (with, without) = (lit(true), lit(false));
    let ambient_only = (film::linear_to_srgb(0.1 * 0.5) * 255.0).round() as u8;
    assert_eq!(with.color.get_pixel(29, 32).0, [ambient_only; 3]);
    assert!(without.color.get_pixel(29, 32).0[0] > ambient_only + 20);
    // Far from the shadow, on the plate: both agree and are lit.
    assert_eq!(with.color.get_pixel(40, 32), without.color.get_pixel(40, 32));
    assert!(with.color.get_pixel(40, 32).0[0] > ambient_only + 20);
}

#[test]
fn output_is_identical_for_any_thread_count() {
    let object = Object::new(icosphere(3), gray());
    let cam = camera(Quat::from_rotation_y(0.3), Vec3::new(0.1, 0.0, 2.5));
    let lights = [Light::Point { position: [1.0, -1.0, 0.0], intensity: [4.0; 3] }];
    let settings = RenderSettings { spp: 4, bounces: 2, shadows: true };
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| render(&object, &cam, &lights, &settings, 42))
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.color.as_raw(), b.color.as_raw());
    assert_eq!(a.depth.as_raw(), b.depth.as_raw());
    assert_ne!(run(2).color.as_raw(), render(&object, &cam, &lights, &settings, 43).color.as_raw());
}

#[test]
fn bounces_only_add_light_and_light_up_concave_corners() {
    // An open "V" of two plates facing the camera; one light. The first vertex's direct light uses no
    // random numbers, so with the centre ray (spp 1) every pixel with bounces is at least as bright
    // as without, and pixels near the fold get interreflected light.
    let mut mesh = cube(1.0);
    for p in &mut mesh.positions {
        *p *= Vec3::new(1.0, 1.0, 0.01);
    }
    let mut other = mesh.clone();
    for (a, b) in mesh.positions.iter_mut().zip(other.positions.iter_mut()) {
        *a = Quat::from_rotation_y(0.8) * (*a + Vec3::X) - Vec3::X * 0.7;
        *b = Quat::from_rotation_y(-0.8) * (*b - Vec3::X) + Vec3::X * 0.7;
    }
    mesh.append(other);
    let object = Object::new(mesh, vec![Material::plain(Vec3::splat(0.9)); 2]);
    let k = Intrinsics { width: 48, height: 48, fx: 30.0, fy: 30.0, cx: 24.0, cy: 24.0 };
    let cam = Camera::new(k, Rigid::from_quat(Quat::IDENTITY, Vec3::Z * 4.0));
    let lights = [Light::Point { position: [0.0, -1.0, 0.0], intensity: [8.0; 3] }];
    let at = |bounces| render(&object, &cam, &lights, &RenderSettings { spp: 1, bounces, shadows: true }, 5).color;
    let (direct, indirect) = (at(0), at(3));
    let mut brighter = 0;
    for (d, i) in direct.pixels().zip(indirect.pixels()) {
        assert!((0..3).all(|c| i.0[c] >= d.0[c]), "bounces removed light: {d:?} -> {i:?}");
        brighter += (i.0[0] > d.0[0] + 2) as usize;
    }
    assert!(brighter > 20, "only {brighter} pixels gained interreflected light");
}
