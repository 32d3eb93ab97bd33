//! The image grid written every `image_every` steps (`RUN_DIR/images/step-NNNNNNN.png`), for the
//! first object of the batch: a header row naming the columns, then one row per view v: input view v
//! (colour), and for target view v its true depth, predicted depth, true mask and predicted mask
//! (sigmoid). Values in [−1, 1] map to black..white.

use image::{Rgb, RgbImage};
use latentfusion_core::figure::with_header;

use crate::data::ViewArrays;

/// Gap between cells, pixels.
const GAP: u32 = 2;
/// Most rows drawn.
const MAX_ROWS: usize = 8;
/// The columns, left to right.
const COLUMNS: [&str; 5] = ["input\ncolour", "true\ndepth", "predicted\ndepth", "true\nmask", "predicted\nmask"];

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

/// The grid of one object (object 0 of `input`/`target`), under its header row.
pub fn prediction_grid(g: &GridImages) -> RgbImage {
    let s = g.target.size as u32;
    let area = (s * s) as usize;
    let (v_in, v_out) = (g.input.views.min(MAX_ROWS), g.target.views.min(MAX_ROWS));
    let rows = v_in.max(v_out) as u32;
    let cols = COLUMNS.len() as u32;
    let mut img = RgbImage::from_pixel(cols * (s + GAP) - GAP, rows * (s + GAP) - GAP, Rgb([255, 255, 255]));
    for v in 0..v_in {
        let color = &g.input.color[v * 3 * area..(v + 1) * 3 * area];
        put_cell(&mut img, v as u32, 0, s, |i| {
            let c = |k: usize| grey(color[k * area + i]).0[0];
            Rgb([c(0), c(1), c(2)])
        });
    }
    for v in 0..v_out {
        let plane = |data: &'_ [f32]| data[v * area..(v + 1) * area].to_vec();
        let (true_depth, true_mask) = (plane(&g.target.depth), plane(&g.target.mask));
        let (depth, mask) = (plane(g.depth), plane(g.mask));
        let row = v as u32;
        put_cell(&mut img, row, 1, s, |i| grey(true_depth[i]));
        put_cell(&mut img, row, 2, s, |i| grey(depth[i]));
        put_cell(&mut img, row, 3, s, |i| grey(true_mask[i]));
        put_cell(&mut img, row, 4, s, |i| grey(mask[i] * 2.0 - 1.0));
    }
    with_header(&img, &COLUMNS, s, GAP)
}

#[cfg(test)]
mod tests {
    use latentfusion_core::figure::dark_pixels;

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
    fn cells_hold_the_planes_they_claim_under_a_header() {
        // 16 px cells, enlarged 4 times (to 64 px) under the header row.
        let (s, k) = (16, 4);
        let (input, target) = (arrays(2, s, 0.5), arrays(3, s, 0.0));
        let area = s * s;
        let depth: Vec<f32> = (0..3 * area).map(|i| if i < area { 1.0 } else { -1.0 }).collect();
        let mask = vec![0.0; 3 * area];
        let img = prediction_grid(&GridImages { input: &input, target: &target, depth: &depth, mask: &mask });
        let pitch = k * (s as u32 + GAP);
        assert_eq!(img.width(), 5 * pitch - k * GAP);
        let header = img.height() - (3 * pitch - k * GAP);
        assert!(header > 10, "a header row of {header} px");
        let at = |row: u32, col: u32| img.get_pixel(col * pitch + 5, header + row * pitch + 5);
        assert_eq!(at(0, 0), &Rgb([191, 191, 191]), "input colour 0.5");
        assert_eq!(at(2, 0), &Rgb([255, 255, 255]), "no third input: background");
        assert_eq!(at(0, 1), &Rgb([0, 0, 0]), "true depth -1 is black");
        assert_eq!(at(0, 2), &Rgb([255, 255, 255]), "predicted depth of view 0 is 1");
        assert_eq!(at(1, 2), &Rgb([0, 0, 0]), "predicted depth of view 1 is -1");
        assert_eq!(at(2, 3), &Rgb([255, 255, 255]), "true mask +1");
        assert_eq!(at(2, 4), &Rgb([0, 0, 0]), "mask probability 0");
        for col in 0..5 {
            let dark = dark_pixels(&img, col * pitch..col * pitch + k * s as u32, 0..header);
            assert!(dark > 20, "column {col} is named in the header ({dark} dark pixels)");
        }
    }
}
