//! The acceleration structure: one obvhs BVH2 per object, built in object space once and reused for
//! all of its views (BVH2 with `fast_build` measured fastest on object-sized meshes).

use std::time::Duration;

use glam::{Vec2, Vec3, Vec3A};
use obvhs::BvhBuildParams;
use obvhs::bvh2::node::Bvh2Node;
use obvhs::bvh2::{Bvh2, builder::build_bvh2_from_tris};
use obvhs::ray::{Ray, RayHit};
use obvhs::rt_triangle::RtTriangle;
use obvhs::triangle::Triangle;

use crate::mesh::TriMesh;

/// The closest hit of a ray: the source triangle, ray parameter and barycentrics.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    /// Index of the triangle in the source mesh.
    pub triangle: u32,
    /// Ray parameter (in units of the ray direction's length).
    pub t: f32,
    /// (u, v) with P = (1 − u − v)·v0 + u·v1 + v·v2.
    pub bary: Vec2,
}

/// BVH over a mesh's triangles, reordered into leaf order so traversal ids index them directly.
pub struct Accel {
    bvh: Bvh2,
    tris: Vec<RtTriangle>,
    /// Leaf-order position → source triangle index.
    source: Vec<u32>,
}

impl Accel {
    /// Builds the BVH (obvhs `fast_build`) over `mesh`'s triangles.
    pub fn build(mesh: &TriMesh) -> Accel {
        let p = |i: u32| Vec3A::from(mesh.positions[i as usize]);
        let tris: Vec<Triangle> =
            mesh.triangles.iter().map(|t| Triangle { v0: p(t[0]), v1: p(t[1]), v2: p(t[2]) }).collect();
        let bvh = build_bvh2_from_tris(&tris, BvhBuildParams::fast_build(), &mut Duration::default());
        let source: Vec<u32> = bvh.primitive_indices.clone();
        let tris = source.iter().map(|&i| RtTriangle::from(&tris[i as usize])).collect();
        Accel { bvh, tris, source }
    }

    /// Closest hit along `origin + t·dir` for t in (tmin, tmax).
    #[inline]
    pub fn intersect(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> Option<Hit> {
        let ray = Ray::new(origin.into(), dir.into(), tmin, tmax);
        let mut hit = RayHit::none();
        if !self.bvh.ray_traverse(ray, &mut hit, |r, id| self.tris[id].intersect(r)) {
            return None;
        }
        let id = hit.primitive_id as usize;
        // RtTriangle's barycentrics are correct; Triangle::compute_barycentric in obvhs 0.4.0 is not.
        let bary = self.tris[id].compute_barycentric(&ray);
        Some(Hit { triangle: self.source[id], t: hit.t, bary })
    }

    /// True when something blocks `origin + t·dir` for t in (tmin, tmax) (shadow rays).
    #[inline]
    pub fn occluded(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> bool {
        self.occluded_ray(&Ray::new(origin.into(), dir.into(), tmin, tmax))
    }

    /// True when something blocks `ray` within (tmin, tmax): obvhs' any-hit traversal.
    #[inline]
    pub fn occluded_ray(&self, ray: &Ray) -> bool {
        !self.bvh.ray_traverse_miss(*ray, |r, id| self.tris[id].intersect(r))
    }

    /// The BVH's nodes (the root first), for traversals of ray packets.
    pub fn nodes(&self) -> &[Bvh2Node] {
        &self.bvh.nodes
    }

    /// The triangles of leaf `node` (the leaf step of [`Accel::occluded_ray`] tests each of them).
    #[inline]
    pub fn leaf_triangles(&self, node: &Bvh2Node) -> &[RtTriangle] {
        &self.tris[node.first_index as usize..(node.first_index + node.prim_count) as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hit_point_matches_barycentrics_and_source_index() {
        let mesh = TriMesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 1.0)],
            triangles: vec![[0, 1, 2], [3, 4, 0]],
            ..Default::default()
        };
        let accel = Accel::build(&mesh);
        let origin = Vec3::new(0.2, 0.3, 5.0);
        let hit = accel.intersect(origin, -Vec3::Z, 0.0, f32::INFINITY).unwrap();
        assert_eq!(hit.triangle, 0);
        assert!((hit.t - 5.0).abs() < 1e-5);
        let [a, b, c] = mesh.triangles[0].map(|i| mesh.positions[i as usize]);
        let p = (1.0 - hit.bary.x - hit.bary.y) * a + hit.bary.x * b + hit.bary.y * c;
        assert!((p - (origin - 5.0 * Vec3::Z)).length() < 1e-5);
        assert!(accel.occluded(origin, -Vec3::Z, 0.0, 10.0));
        assert!(!accel.occluded(origin, -Vec3::Z, 0.0, 4.0));
        assert!(accel.intersect(Vec3::new(2.0, 2.0, 5.0), -Vec3::Z, 0.0, f32::INFINITY).is_none());
    }
}
