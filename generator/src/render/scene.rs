//! A renderable object: the normalised mesh, one material per slot and its BVH, plus what shading
//! needs at a hit (surface frame, facing normals, ray offsets). Two-sided, like the original's
//! SKIP_CULL_FACES: normals are flipped towards the viewer.

use glam::Vec3;
use latentfusion_core::Camera;

use super::accel::{Accel, Hit};
use super::material::{Material, SurfacePoint};
use crate::bsdf::{Bsdf, Frame};
use crate::mesh::{Aabb, TriMesh};

/// A mesh with materials and its acceleration structure, built once for all views.
pub struct Object {
    /// The mesh (object space).
    pub mesh: TriMesh,
    /// One material per mesh slot.
    pub materials: Vec<Material>,
    /// BVH over the mesh.
    pub accel: Accel,
    bounds: Aabb,
    /// Ray offset along the geometric normal, relative to the object's size.
    epsilon: f32,
}

/// Everything the integrator needs at one hit.
pub struct Shading {
    /// Hit point, object space.
    pub p: Vec3,
    /// Geometric normal facing the incoming ray's origin.
    pub ng: Vec3,
    /// Shading frame (z = shading normal, facing the viewer).
    pub frame: Frame,
    /// Direction to the viewer in the local frame.
    pub wo: Vec3,
    /// Base colour at the hit.
    pub albedo: Vec3,
    /// The BSDF at the hit.
    pub bsdf: Bsdf,
    epsilon: f32,
}

impl Shading {
    /// A ray origin just off the surface, on the side `dir` leaves towards.
    #[inline]
    pub fn offset_origin(&self, dir: Vec3) -> Vec3 {
        let side = if dir.dot(self.ng) >= 0.0 { 1.0 } else { -1.0 };
        self.p + self.ng * (side * self.epsilon)
    }
}

impl Object {
    /// Builds the BVH. `materials` must have one entry per mesh slot (extra slots reuse the last).
    pub fn new(mut mesh: TriMesh, materials: Vec<Material>) -> Object {
        assert!(!materials.is_empty(), "an object needs at least one material");
        mesh.slots.resize(mesh.triangles.len(), 0);
        let accel = Accel::build(&mesh);
        let bounds = mesh.bounds();
        let epsilon = 1e-5 * (bounds.max - bounds.min).length().max(1e-6) + 1e-7 * bounds.max.abs().max_element();
        Object { mesh, materials, accel, bounds, epsilon }
    }

    /// Object-space bounding box.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Pixel rectangle [x0, y0, x1, y1) that can see the object: the bounding box of the projected
    /// vertices plus one pixel; the whole image when the object reaches behind the camera.
    pub fn screen_bounds(&self, camera: &Camera) -> [usize; 4] {
        let k = &camera.intrinsics;
        let full = [0, 0, k.width as usize, k.height as usize];
        let corners = self.bounds.corners().map(|c| camera.camera_from_object.point(c));
        if corners.iter().any(|c| c.z <= 1e-6) {
            return full;
        }
        let (mut lo, mut hi) = (glam::Vec2::splat(f32::INFINITY), glam::Vec2::splat(f32::NEG_INFINITY));
        for &p in &self.mesh.positions {
            let px = k.project(camera.camera_from_object.point(p));
            lo = lo.min(px);
            hi = hi.max(px);
        }
        let clamp = |v: f32, max: u32| v.clamp(0.0, max as f32) as usize;
        [
            clamp(lo.x.floor() - 1.0, k.width),
            clamp(lo.y.floor() - 1.0, k.height),
            clamp(hi.x.ceil() + 1.0, k.width),
            clamp(hi.y.ceil() + 1.0, k.height),
        ]
    }

    /// Surface data at `hit` for a ray travelling along unit `dir`.
    #[inline]
    pub fn shade(&self, hit: &Hit, dir: Vec3) -> Shading {
        let m = &self.mesh;
        let t = hit.triangle as usize;
        let [i0, i1, i2] = m.triangles[t].map(|i| i as usize);
        let (u, v) = (hit.bary.x, hit.bary.y);
        let w = 1.0 - u - v;
        let [a, b, c] = [m.positions[i0], m.positions[i1], m.positions[i2]];
        let p = w * a + u * b + v * c;
        let mut ng = (b - a).cross(c - a).normalize_or_zero();
        if ng.dot(dir) > 0.0 {
            ng = -ng;
        }
        let mut n = ng;
        if !m.normals.is_empty() {
            let ns = (w * m.normals[i0] + u * m.normals[i1] + v * m.normals[i2]).normalize_or_zero();
            let ns = if ns.dot(ng) < 0.0 { -ns } else { ns };
            // Keep the viewer above the shading hemisphere, or fall back to the geometric normal.
            if ns.dot(-dir) > 1e-4 {
                n = ns;
            }
        }
        let uv = (!m.uvs.is_empty()).then(|| w * m.uvs[i0] + u * m.uvs[i1] + v * m.uvs[i2]);
        let slot = (m.slots[t] as usize).min(self.materials.len() - 1);
        let material = &self.materials[slot];
        let albedo = material.albedo(&SurfacePoint { p, n, uv });
        let frame = Frame::from_normal(n);
        Shading { p, ng, wo: frame.to_local(-dir), frame, albedo, bsdf: material.bsdf(albedo), epsilon: self.epsilon }
    }
}
