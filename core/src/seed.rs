//! Seed derivation: every random stream (shard, object, view, pixel, sample) is a hash of the global
//! seed and its indices, so results never depend on scheduling (pbrt's IndependentSampler idea).

use rand::SeedableRng;

/// The RNG every stage uses: portable ChaCha8, seeded from a derived 64-bit seed.
pub type Rng = rand_chacha::ChaCha8Rng;

/// SplitMix64 finaliser: a bijective 64-bit mix.
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Seed of the stream named by `path` under `seed`, e.g. `derive(seed, &[shard, object])`.
pub fn derive(seed: u64, path: &[u64]) -> u64 {
    path.iter().fold(mix64(seed), |h, &i| mix64(h ^ mix64(i)))
}

/// An RNG for the stream `path` under `seed`.
pub fn rng(seed: u64, path: &[u64]) -> Rng {
    Rng::seed_from_u64(derive(seed, path))
}

/// A uniform f32 in [0, 1) from a hash, for per-pixel sampling without RNG state.
pub fn unit_f32(hash: u64) -> f32 {
    (hash >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_differ_and_repeat() {
        assert_eq!(derive(1, &[2, 3]), derive(1, &[2, 3]));
        assert_ne!(derive(1, &[2, 3]), derive(1, &[3, 2]));
        assert_ne!(derive(1, &[2]), derive(2, &[2]));
        assert_ne!(derive(1, &[0]), derive(1, &[0, 0]));
        let u = unit_f32(u64::MAX);
        assert!(u < 1.0 && unit_f32(0) == 0.0);
    }
}
