//! Shadow rays traced as packets: up to 64 rays towards one point light, from neighbouring shading
//! points, walk the object's BVH together. All of a packet's segments lie in the pyramid from the
//! light through the box of their origins' central projections, cut at the farthest origin's depth,
//! so a node is visited once per packet and culled when its box lies outside one of the pyramid's six
//! planes (Reshetov et al. 2005, "Multi-Level Ray Tracing Algorithm": frustum culling of a beam);
//! within it each still-unblocked ray takes the box test its own traversal would, down to the leaves
//! and the ray tracer's own triangle test (obvhs `RtTriangle::intersect`), both four rays at a time
//! in SIMD lanes, and a ray is done at its first hit.
//!
//! A ray tests exactly the boxes and triangles of its own traversal (the pyramid holds every segment,
//! its planes widened by a margin far above rounding, so it culls no box a ray meets), so the answer
//! is the single-ray any-hit answer.

use glam::{Vec3, Vec3A, Vec4};
use obvhs::bvh2::node::Bvh2Node;
use obvhs::ray::Ray;
use obvhs::rt_triangle::RtTriangle;

use super::accel::Accel;

/// Rays per packet: one bit each in a u64.
pub const PACKET: usize = 64;

/// Relative widening of the pyramid.
const MARGIN: f32 = 1e-5;

/// The pyramid from the light around a packet's segments: points x inside have n·(x − light) + c >= 0
/// for all six planes [n, c].
struct Pyramid {
    light: Vec3A,
    planes: [Vec4; 6],
}

impl Pyramid {
    /// The pyramid of segments from `light` to the rays' origins; None when an origin is not in front
    /// of the light along the packet's mean direction (the rays are then traced one by one).
    fn new(light: Vec3, rays: &[Ray]) -> Option<Pyramid> {
        let light = Vec3A::from(light);
        let axis = rays.iter().map(|r| r.origin - light).sum::<Vec3A>().try_normalize()?;
        let (a, b) = axis.any_orthonormal_pair();
        let (mut lo, mut hi, mut far) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2], 0.0f32);
        for r in rays {
            let rel = r.origin - light;
            let depth = rel.dot(axis);
            if depth.is_nan() || depth <= 0.0 {
                return None;
            }
            for (k, e) in [a, b].into_iter().enumerate() {
                let t = rel.dot(e) / depth;
                (lo[k], hi[k]) = (lo[k].min(t), hi[k].max(t));
            }
            far = far.max(depth);
        }
        let m = MARGIN * (1.0 + (hi[0] - lo[0]).max(hi[1] - lo[1]));
        let side = |n: Vec3A| n.extend(0.0);
        let planes = [
            side(a - (lo[0] - m) * axis),
            side((hi[0] + m) * axis - a),
            side(b - (lo[1] - m) * axis),
            side((hi[1] + m) * axis - b),
            axis.extend(MARGIN * far),
            (-axis).extend(far * (1.0 + MARGIN)),
        ];
        Some(Pyramid { light, planes })
    }

    /// Whether the node's box may meet the pyramid (it lies on the inner side of every plane).
    #[inline]
    fn meets(&self, node: &Bvh2Node) -> bool {
        let bounds = node.aabb();
        let (lo, hi) = (bounds.min - self.light, bounds.max - self.light);
        self.planes.iter().all(|p| {
            let n = Vec3A::from(p.truncate());
            (n * lo).max(n * hi).element_sum() + p.w >= 0.0
        })
    }
}

/// A packet's rays in SIMD lanes of four (lane k of group g is ray 4g + k; missing rays repeat ray
/// 0): origins, directions, inverse directions, tmin and tmax, component by component.
struct Lanes {
    origin: [[Vec4; 3]; PACKET / 4],
    direction: [[Vec4; 3]; PACKET / 4],
    inv_direction: [[Vec4; 3]; PACKET / 4],
    tmin: [Vec4; PACKET / 4],
    tmax: [Vec4; PACKET / 4],
    groups: usize,
}

impl Lanes {
    fn new(rays: &[Ray]) -> Lanes {
        let groups = rays.len().div_ceil(4);
        let mut lanes = Lanes {
            origin: [[Vec4::ZERO; 3]; PACKET / 4],
            direction: [[Vec4::ZERO; 3]; PACKET / 4],
            inv_direction: [[Vec4::ZERO; 3]; PACKET / 4],
            tmin: [Vec4::ZERO; PACKET / 4],
            tmax: [Vec4::ZERO; PACKET / 4],
            groups,
        };
        for i in 0..4 * groups {
            let (g, k, r) = (i / 4, i % 4, rays.get(i).unwrap_or(&rays[0]));
            for c in 0..3 {
                lanes.origin[g][c][k] = r.origin[c];
                lanes.direction[g][c][k] = r.direction[c];
                lanes.inv_direction[g][c][k] = r.inv_direction[c];
            }
            lanes.tmin[g][k] = r.tmin;
            lanes.tmax[g][k] = r.tmax;
        }
        lanes
    }

    /// The rays of `open` that meet the box of `node` before their tmax: obvhs `Aabb::intersect_ray`
    /// (the box step of [`Accel::occluded_ray`]) four rays at a time, with the same operations on
    /// each lane, so the same answer.
    #[inline]
    fn meet(&self, node: &Bvh2Node, open: u64) -> u64 {
        let bounds = node.aabb();
        let (lo, hi) = (bounds.min.to_array().map(Vec4::splat), bounds.max.to_array().map(Vec4::splat));
        let mut met = 0;
        for g in 0..self.groups {
            let want = (open >> (4 * g)) & 0xf;
            if want == 0 {
                continue;
            }
            let (o, inv) = (&self.origin[g], &self.inv_direction[g]);
            let t = |c: usize| ((lo[c] - o[c]) * inv[c], (hi[c] - o[c]) * inv[c]);
            let ((x1, x2), (y1, y2), (z1, z2)) = (t(0), t(1), t(2));
            let near = x1.min(x2).max(y1.min(y2)).max(z1.min(z2));
            let far = x1.max(x2).min(y1.max(y2)).min(z1.max(z2));
            let hit = far.cmpge(near) & far.cmpge(Vec4::ZERO) & near.cmplt(self.tmax[g]);
            met |= (u64::from(hit.bitmask()) & want) << (4 * g);
        }
        met
    }

    /// The rays of `open` that hit one of `tris` with t in [tmin, tmax): obvhs
    /// `RtTriangle::intersect` (the leaf step of [`Accel::occluded_ray`]) four rays at a time, with
    /// the same operations in the same order on each lane, so the same answer.
    #[inline]
    fn leaf(&self, tris: &[RtTriangle], open: u64) -> u64 {
        let mut hit = 0;
        for tri in tris {
            let [v0, e1, e2, ng] = [tri.v0, tri.e1, tri.e2, tri.ng].map(|v| v.to_array().map(Vec4::splat));
            for g in 0..self.groups {
                let want = (open & !hit) >> (4 * g) & 0xf;
                if want == 0 {
                    continue;
                }
                let (o, d) = (&self.origin[g], &self.direction[g]);
                let c = [0, 1, 2].map(|k| v0[k] - o[k]);
                // r = d × c and the dot products summed as glam's Vec3A does: (x + y) + z.
                let r = [d[1] * c[2] - c[1] * d[2], d[2] * c[0] - c[2] * d[0], d[0] * c[1] - c[0] * d[1]];
                let dot = |a: &[Vec4; 3], b: &[Vec4; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
                let inv_det = Vec4::ONE / dot(&ng, d);
                let u = dot(&r, &e2) * inv_det;
                let v = dot(&r, &e1) * inv_det;
                let w = Vec4::ONE - u - v;
                let t = dot(&ng, &c) * inv_det;
                let signs = u.is_negative_bitmask() | v.is_negative_bitmask() | w.is_negative_bitmask();
                let ok = inv_det.cmpne(Vec4::ZERO) & t.cmpge(self.tmin[g]) & t.cmplt(self.tmax[g]);
                hit |= (u64::from(ok.bitmask() & !signs) & want) << (4 * g);
            }
        }
        hit
    }
}

/// Bit mask of the rays (bit i for `rays[i]`, at most [`PACKET`] of them) that something blocks,
/// every ray running towards `light` with t in (tmin, tmax). `stack` is scratch space.
pub fn occluded_packet(accel: &Accel, light: Vec3, rays: &[Ray], stack: &mut Vec<(u32, u64)>) -> u64 {
    assert!(rays.len() <= PACKET, "at most {PACKET} rays per packet");
    let all = if rays.len() == PACKET { u64::MAX } else { (1u64 << rays.len()) - 1 };
    let Some(pyramid) = Pyramid::new(light, rays) else {
        return (0..rays.len()).filter(|&i| accel.occluded_ray(&rays[i])).fold(0, |m, i| m | 1 << i);
    };
    let (nodes, lanes) = (accel.nodes(), Lanes::new(rays));
    let mut blocked = 0u64;
    stack.clear();
    if !nodes.is_empty() {
        stack.push((0, all));
    }
    // Each stack entry carries the rays that met every box above it; a node keeps those of them that
    // are still open and meet its own box.
    while let Some((i, open)) = stack.pop() {
        let node = &nodes[i as usize];
        if !pyramid.meets(node) {
            continue;
        }
        let open = lanes.meet(node, open & !blocked);
        if open == 0 {
            continue;
        }
        if !node.is_leaf() {
            stack.extend([(node.first_index, open), (node.first_index + 1, open)]);
            continue;
        }
        blocked |= lanes.leaf(accel.leaf_triangles(node), open);
        if blocked == all {
            break;
        }
    }
    blocked
}

#[cfg(test)]
mod tests {
    use latentfusion_core::rotation::random_direction;
    use latentfusion_core::seed;
    use rand::Rng;

    use super::*;
    use crate::procedural::{Category, random_object};

    #[test]
    fn packets_answer_as_single_rays() {
        let mut rng = seed::rng(31, &[]);
        let (mut blocked, mut total) = (0, 0);
        let mut stack = Vec::new();
        for category in Category::ALL {
            let (_, mut mesh) = random_object(&[category], &mut rng);
            mesh.normalize(0.75);
            let accel = Accel::build(&mesh);
            for _ in 0..40 {
                let light = random_direction(&mut rng) * rng.random_range(0.2..3.0);
                // A packet from one small patch of the surface, as a tile of pixels gives.
                let t0 = rng.random_range(0..mesh.triangles.len());
                let rays: Vec<Ray> = (0..rng.random_range(1..=PACKET))
                    .map(|_| {
                        let t = (t0 + rng.random_range(0..8)) % mesh.triangles.len();
                        let [a, b, c] = mesh.triangles[t].map(|i| mesh.positions[i as usize]);
                        let (u, v): (f32, f32) = (rng.random(), rng.random());
                        let (u, v) = if u + v > 1.0 { (1.0 - u, 1.0 - v) } else { (u, v) };
                        let n = (b - a).cross(c - a).normalize_or_zero();
                        let p = a + u * (b - a) + v * (c - a);
                        let origin = p + n * (1e-5 * n.dot(light - p).signum());
                        let dir = (light - origin).normalize();
                        Ray::new(origin.into(), dir.into(), 0.0, light.distance(origin))
                    })
                    .collect();
                let mask = occluded_packet(&accel, light, &rays, &mut stack);
                for (i, ray) in rays.iter().enumerate() {
                    let expected = accel.occluded_ray(ray);
                    assert_eq!(mask >> i & 1 == 1, expected, "{category:?} ray {i}");
                    (blocked, total) = (blocked + expected as usize, total + 1);
                }
                assert_eq!(mask.checked_shr(rays.len() as u32).unwrap_or(0), 0);
            }
        }
        assert!(blocked * 10 > total && blocked * 10 < total * 9, "{blocked} of {total} rays blocked");
    }
}
