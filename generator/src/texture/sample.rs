//! Texture lookups: bilinear filtering with wrap (repeat) addressing in the OBJ UV convention, and
//! triplanar projection for meshes without UVs. Both are allocation-free (they run per pixel sample).

use glam::{Vec2, Vec3};

use super::Texture;

impl Texture {
    /// Bilinear lookup with wrap addressing. OBJ convention: u = 0 is the left edge, v = 0 the bottom
    /// of the image (glTF's v runs top-down: pass `(u, 1 - v)`). Texel (x, y), row y from the top,
    /// has its centre at `((x + 0.5) / w, 1 - (y + 0.5) / h)`. A NaN coordinate gives NaN, never a panic.
    pub fn sample(&self, uv: Vec2) -> Vec3 {
        let (x0, x1, tx) = wrap(uv.x, self.width);
        let (y0, y1, ty) = wrap(1.0 - uv.y, self.height);
        let w = self.width as usize;
        let row0 = &self.texels[y0 * w..(y0 + 1) * w];
        let row1 = &self.texels[y1 * w..(y1 + 1) * w];
        let top = row0[x0].lerp(row0[x1], tx);
        let bottom = row1[x0].lerp(row1[x1], tx);
        top.lerp(bottom, ty)
    }

    /// Triplanar lookup at object-space point `p` with normal `n` (need not be unit): the three axis
    /// projections of `p * scale` (yz, xz, xy) blended by |n|^4, normalised. A zero or NaN normal uses
    /// the xy projection.
    pub fn triplanar(&self, p: Vec3, n: Vec3, scale: f32) -> Vec3 {
        let q = p * scale;
        let n2 = n * n;
        let w = n2 * n2; // |n|^k with k = 4
        let sum = w.x + w.y + w.z;
        if !(sum > 0.0 && sum.is_finite()) {
            return self.sample(Vec2::new(q.x, q.y));
        }
        let w = w / sum;
        let mut c = Vec3::ZERO;
        for (weight, uv) in [(w.x, Vec2::new(q.y, q.z)), (w.y, Vec2::new(q.x, q.z)), (w.z, Vec2::new(q.x, q.y))] {
            if weight > 0.0 {
                c += weight * self.sample(uv);
            }
        }
        c
    }
}

/// Texel-space coordinate `t * n - 0.5` wrapped into `[0, n)`: the two neighbouring texel indices and
/// the blend weight of the second.
fn wrap(t: f32, n: u32) -> (usize, usize, f32) {
    let f = (t - t.floor()) * n as f32 - 0.5;
    let i = f.floor();
    let frac = f - i;
    // `i` is in [-1, n - 1] (n - 1 only if rounding pushed `t - floor(t)` to 1); NaN casts to 0.
    let i0 = if i < 0.0 { n - 1 } else { (i as u32).min(n - 1) };
    let i1 = if i0 + 1 == n { 0 } else { i0 + 1 };
    (i0 as usize, i1 as usize, frac)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 2x2 texture: top row red, green; bottom row blue, white.
    fn two_by_two() -> Texture {
        Texture::from_texels(2, 2, vec![Vec3::X, Vec3::Y, Vec3::Z, Vec3::ONE])
    }

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).abs().max_element() < 1e-5
    }

    #[test]
    fn bilinear_hits_texel_centres_and_averages_at_the_midpoint() {
        let t = two_by_two();
        // OBJ convention: v = 0.75 is the top row, v = 0.25 the bottom row.
        assert!(close(t.sample(Vec2::new(0.25, 0.75)), Vec3::X));
        assert!(close(t.sample(Vec2::new(0.75, 0.75)), Vec3::Y));
        assert!(close(t.sample(Vec2::new(0.25, 0.25)), Vec3::Z));
        assert!(close(t.sample(Vec2::new(0.75, 0.25)), Vec3::ONE));
        let mean = (Vec3::X + Vec3::Y + Vec3::Z + Vec3::ONE) / 4.0;
        assert!(close(t.sample(Vec2::new(0.5, 0.5)), mean));
        // Halfway between the two top texels.
        assert!(close(t.sample(Vec2::new(0.5, 0.75)), (Vec3::X + Vec3::Y) / 2.0));
        // The edge u = 0 lies between the last and the first column (wrap), on the bottom row.
        assert!(close(t.sample(Vec2::new(0.0, 0.25)), (Vec3::Z + Vec3::ONE) / 2.0));
    }

    #[test]
    fn wrap_addressing_repeats_with_period_one() {
        let t = Texture::from_texels(3, 5, (0..15).map(|i| Vec3::new(i as f32, (i * 7 % 5) as f32, 1.0)).collect());
        for uv in [Vec2::new(0.1, 0.2), Vec2::new(0.93, 0.01), Vec2::new(0.5, 0.99), Vec2::new(-0.3, 0.7)] {
            let (a, b) = (t.sample(uv), t.sample(uv + Vec2::new(1.0, -2.0)));
            assert!((a - b).abs().max_element() < 1e-3, "{uv}: {a} vs {b}");
        }
    }

    #[test]
    fn bad_coordinates_never_panic() {
        let t = two_by_two();
        for uv in [Vec2::NAN, Vec2::INFINITY, Vec2::NEG_INFINITY, Vec2::splat(1e30), Vec2::splat(-1e-30)] {
            let _ = t.sample(uv);
            let _ = t.triplanar(uv.extend(1.0), Vec3::NAN, 1.0);
        }
    }

    #[test]
    fn triplanar_on_a_z_face_is_the_xy_projection() {
        let t = Texture::from_texels(4, 3, (0..12).map(|i| Vec3::splat(i as f32 / 11.0)).collect());
        for p in [Vec3::new(0.1, 0.7, 0.3), Vec3::new(-0.4, 0.2, -0.9)] {
            for n in [Vec3::Z, -Vec3::Z * 3.0] {
                assert_eq!(t.triplanar(p, n, 2.5), t.sample(Vec2::new(p.x, p.y) * 2.5));
            }
        }
        // A diagonal normal blends the three projections equally.
        let p = Vec3::new(0.1, 0.7, 0.3);
        let mean =
            (t.sample(Vec2::new(0.7, 0.3)) + t.sample(Vec2::new(0.1, 0.3)) + t.sample(Vec2::new(0.1, 0.7))) / 3.0;
        assert!(close(t.triplanar(p, Vec3::ONE, 1.0), mean));
    }
}
