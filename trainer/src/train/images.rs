//! The image grid written every `image_every` steps (`RUN_DIR/images/step-NNNNNNN.png`), for the
//! first object of the batch: row 0 its input views (colour), then per target view (columns)
//! true depth, predicted depth, true mask, predicted mask (sigmoid). Values in [−1, 1] map to
//! black..white.

use image::{Rgb, RgbImage};

use crate::data::ViewArrays;

/// Gap between cells, pixels.
const GAP: u32 = 2;
/// Most columns drawn.
const MAX_COLUMNS: usize = 8;

/// What a grid shows, all for one object, planes `S²` each.
pub struct GridImages<'a> {
    /// The object's input views (`[V_in, 3, S, S]` colour in [−1, 1]).
    pub input: &'a ViewArrays,
    /// The object's target views.
    pub target: &'a ViewArrays,
    /// Predicted normalised depth, `[V_out, S, S]`.
    pub depth: &'a [f32],
    /// Predicted mask probability in [0, 1], `[V_out, S, S]`.
    pub mask: &'a [f32],
}

fn grey(v: f32) -> Rgb<u8> {
    let g = (((v + 1.0) * 0.5).clamp(0.0, 1.0) * 255.0) as u8;
    Rgb([g, g, g])
}

fn put_cell(img: &mut RgbImage, row: u32, col: u32, s: u32, pixel: impl Fn(usize) -> Rgb<u8>) {
    let (x0, y0) = (col * (s + GAP), row * (s + GAP));
    for i in 0..(s * s) as usize {
        img.put_pixel(x0 + i as u32 % s, y0 + i as u32 / s, pixel(i));
    }
}

/// The grid of one object (object 0 of `input`/`target`).
pub fn prediction_grid(g: &GridImages) -> RgbImage {
    let s = g.target.size as u32;
    let area = (s * s) as usize;
    let (v_in, v_out) = (g.input.views.min(MAX_COLUMNS), g.target.views.min(MAX_COLUMNS));
    let cols = v_in.max(v_out) as u32;
    let mut img = RgbImage::from_pixel(cols * (s + GAP) - GAP, 5 * (s + GAP) - GAP, Rgb([255, 255, 255]));
    for v in 0..v_in {
        let color = &g.input.color[v * 3 * area..(v + 1) * 3 * area];
        put_cell(&mut img, 0, v as u32, s, |i| {
            let c = |k: usize| grey(color[k * area + i]).0[0];
            Rgb([c(0), c(1), c(2)])
        });
    }
    for v in 0..v_out {
        let plane = |data: &'_ [f32]| data[v * area..(v + 1) * area].to_vec();
        let (true_depth, true_mask) = (plane(&g.target.depth), plane(&g.target.mask));
        let (depth, mask) = (plane(g.depth), plane(g.mask));
        let col = v as u32;
        put_cell(&mut img, 1, col, s, |i| grey(true_depth[i]));
        put_cell(&mut img, 2, col, s, |i| grey(depth[i]));
        put_cell(&mut img, 3, col, s, |i| grey(true_mask[i]));
        put_cell(&mut img, 4, col, s, |i| grey(mask[i] * 2.0 - 1.0));
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arrays(views: usize, size: usize, value: f32) -> ViewArrays {
        let n = views * size * size;
        ViewArrays {
            objects: 1,
            views,
            size,
            color: vec![value; 3 * n],
            mask: vec![1.0; n],
            depth: vec![-1.0; n],
            intrinsics: vec![],
            rotation: vec![],
            translation: vec![],
            viewport: vec![],
        }
    }

    #[test]
    fn cells_hold_the_planes_they_claim() {
        let (input, target) = (arrays(2, 4, 1.0), arrays(3, 4, 0.0));
        let depth: Vec<f32> = (0..48).map(|i| if i < 16 { 1.0 } else { -1.0 }).collect();
        let mask = vec![0.0; 48];
        let img = prediction_grid(&GridImages { input: &input, target: &target, depth: &depth, mask: &mask });
        assert_eq!(img.dimensions(), (3 * 6 - 2, 5 * 6 - 2));
        assert_eq!(img.get_pixel(1, 1), &Rgb([255, 255, 255]), "input colour 1.0 is white");
        assert_eq!(img.get_pixel(13, 1), &Rgb([255, 255, 255]), "no third input: background");
        assert_eq!(img.get_pixel(1, 7), &Rgb([0, 0, 0]), "true depth -1 is black");
        assert_eq!(img.get_pixel(1, 13), &Rgb([255, 255, 255]), "predicted depth of view 0 is 1");
        assert_eq!(img.get_pixel(7, 13), &Rgb([0, 0, 0]), "predicted depth of view 1 is -1");
        assert_eq!(img.get_pixel(1, 19), &Rgb([255, 255, 255]), "true mask +1");
        assert_eq!(img.get_pixel(1, 25), &Rgb([0, 0, 0]), "mask probability 0");
    }
}
