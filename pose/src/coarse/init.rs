//! The initial translation (original `pose/initialization.py: estimate_translation`): z is the middle
//! of the mask's depth range after MAD outlier rejection, x and y back-project the mask's bounding-box
//! centre at z. (The original's disk-3 erosion is disabled by a length-check bug and left out here.)

use glam::Vec3;

use crate::query::Query;

/// The MAD rejection threshold: depths with |d − median| / MAD ≥ 3 are outliers (the original's m = 3).
const MAD_THRESHOLD: f32 = 3.0;

/// Why no initial translation can be estimated from a query.
#[derive(Debug, thiserror::Error)]
pub enum InitError {
    /// The mask selects no pixel.
    #[error("query mask is empty")]
    EmptyMask,
    /// No pixel on the mask has a depth.
    #[error("query has no valid depth on its mask")]
    NoValidDepth,
    /// Depth and mask images differ in size.
    #[error("query depth is {depth:?} px but its mask is {mask:?} px")]
    SizeMismatch {
        /// Depth image (width, height).
        depth: (u32, u32),
        /// Mask image (width, height).
        mask: (u32, u32),
    },
}

/// The object-centre estimate of `query` in its camera frame.
pub fn initial_translation(query: &Query) -> Result<Vec3, InitError> {
    let (w, h) = query.mask.dimensions();
    if query.depth.dimensions() != (w, h) {
        return Err(InitError::SizeMismatch { depth: query.depth.dimensions(), mask: (w, h) });
    }
    let on_mask: Vec<(u32, u32)> =
        (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).filter(|&(x, y)| query.on_mask(x, y)).collect();
    let (x0, x1) = min_max(on_mask.iter().map(|p| p.0 as f32)).ok_or(InitError::EmptyMask)?;
    let (y0, y1) = min_max(on_mask.iter().map(|p| p.1 as f32)).ok_or(InitError::EmptyMask)?;
    let depths: Vec<f32> = on_mask.iter().map(|&(x, y)| query.depth_at(x, y)).filter(|&d| d > 0.0).collect();
    let (z0, z1) = min_max(mad_inliers(depths).into_iter()).ok_or(InitError::NoValidDepth)?;
    let z = 0.5 * (z0 + z1);
    // Pixel centres sit at index + 0.5 (core convention).
    Ok(query.unproject(0.5 * (x0 + x1) + 0.5, 0.5 * (y0 + y1) + 0.5, z))
}

/// The values within [`MAD_THRESHOLD`] median absolute deviations of the median (all of them when the
/// MAD is 0). Medians are the lower middle element, like `torch.median`.
pub fn mad_inliers(values: Vec<f32>) -> Vec<f32> {
    let Some(median) = lower_median(values.clone()) else { return values };
    let mad = lower_median(values.iter().map(|v| (v - median).abs()).collect()).unwrap_or(0.0);
    if mad <= 0.0 {
        return values;
    }
    values.into_iter().filter(|v| (v - median).abs() / mad < MAD_THRESHOLD).collect()
}

/// The lower middle value, like `torch.median` (None when empty).
pub(super) fn lower_median(mut values: Vec<f32>) -> Option<f32> {
    if values.is_empty() {
        return None;
    }
    let mid = (values.len() - 1) / 2;
    Some(*values.select_nth_unstable_by(mid, f32::total_cmp).1)
}

fn min_max(values: impl Iterator<Item = f32>) -> Option<(f32, f32)> {
    values.fold(None, |acc, v| Some(acc.map_or((v, v), |(lo, hi): (f32, f32)| (lo.min(v), hi.max(v)))))
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{GrayImage, Luma, RgbImage};
    use latentfusion_core::Intrinsics;
    use latentfusion_core::view::DepthImage;

    fn query(depth: DepthImage, mask: GrayImage) -> Query {
        let intrinsics = Intrinsics { fx: 100.0, fy: 120.0, cx: 20.0, cy: 15.0, width: 40, height: 30 };
        let color = RgbImage::new(depth.width(), depth.height());
        Query { intrinsics, color, depth, mask }
    }

    #[test]
    fn mad_rejection_keeps_the_bulk() {
        // median 2.0, deviations [0, .1, .1, .2, .2, 5, 8] → MAD 0.1: 7 and 10 are 50σ and 80σ out.
        let kept = mad_inliers(vec![2.0, 2.1, 1.9, 2.2, 1.8, 7.0, 10.0]);
        assert_eq!(kept.len(), 5);
        assert!(kept.iter().all(|&d| (1.8..=2.2).contains(&d)));
        // MAD 0 keeps everything (the original would reject all of them).
        assert_eq!(mad_inliers(vec![1.0, 1.0, 1.0, 4.0]).len(), 4);
        assert!(mad_inliers(Vec::new()).is_empty());
    }

    #[test]
    fn translation_of_a_synthetic_depth_image_with_outliers() {
        let (w, h) = (40, 30);
        let mut mask = GrayImage::new(w, h);
        let mut depth = DepthImage::new(w, h);
        // A mask over x ∈ [10, 25], y ∈ [5, 14] with depths 1.8 ..= 2.2 ramping along x.
        for y in 5..=14 {
            for x in 10..=25 {
                mask.put_pixel(x, y, Luma([255]));
                depth.put_pixel(x, y, Luma([1.8 + 0.4 * (x - 10) as f32 / 15.0]));
            }
        }
        // Outliers: a far background pixel and a near speck on the mask, a hole with no depth.
        depth.put_pixel(12, 6, Luma([9.0]));
        depth.put_pixel(20, 10, Luma([0.3]));
        depth.put_pixel(21, 10, Luma([0.0]));
        // Depth off the mask is ignored.
        depth.put_pixel(0, 0, Luma([50.0]));
        let t = initial_translation(&query(depth, mask)).expect("valid query");
        let z = 0.5 * (1.8 + 2.2);
        assert!((t.z - z).abs() < 1e-5, "{t}");
        // Bounding-box centre (17.5, 9.5) + 0.5 back-projected at z.
        assert!((t.x - (18.0 - 20.0) / 100.0 * z).abs() < 1e-5, "{t}");
        assert!((t.y - (10.0 - 15.0) / 120.0 * z).abs() < 1e-5, "{t}");
    }

    #[test]
    fn empty_mask_missing_depth_and_size_mismatch_are_errors() {
        let empty = query(DepthImage::new(4, 4), GrayImage::new(4, 4));
        assert!(matches!(initial_translation(&empty), Err(InitError::EmptyMask)));
        let mut mask = GrayImage::new(4, 4);
        mask.put_pixel(1, 1, Luma([1]));
        let no_depth = query(DepthImage::new(4, 4), mask.clone());
        assert!(matches!(initial_translation(&no_depth), Err(InitError::NoValidDepth)));
        let mismatch = query(DepthImage::new(5, 4), mask);
        assert!(matches!(initial_translation(&mismatch), Err(InitError::SizeMismatch { .. })));
    }
}
