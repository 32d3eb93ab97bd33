//! `curves.png`: accuracy-threshold curves, the fraction of frames whose error is at most τ, in three
//! panels left to right: ADD and ADD-S over τ ∈ [0, 10 cm], Proj.2D over [0, 40 px] (the ranges of
//! the paper's AUCs). Grid lines every 25 % and every quarter of the range.

use image::{Rgb, RgbImage};

use crate::metrics::FrameErrors;
use crate::metrics::summary::{ADD_AUC_MAX_M, PROJ2D_AUC_MAX_PX};

const PANEL: u32 = 220;
const MARGIN: u32 = 12;
const GRID: Rgb<u8> = Rgb([225, 225, 225]);
const AXIS: Rgb<u8> = Rgb([90, 90, 90]);
const CURVE: [Rgb<u8>; 3] = [Rgb([31, 119, 180]), Rgb([44, 160, 44]), Rgb([214, 39, 40])];

/// The three panels for `frames` (an empty list draws empty axes).
pub fn accuracy_curves(frames: &[FrameErrors]) -> RgbImage {
    let panels: [(Vec<f64>, f64); 3] = [
        (frames.iter().map(|f| f.add_m).collect(), ADD_AUC_MAX_M),
        (frames.iter().map(|f| f.adds_m).collect(), ADD_AUC_MAX_M),
        (frames.iter().map(|f| f.proj2d_px).collect(), PROJ2D_AUC_MAX_PX),
    ];
    let mut image = RgbImage::from_pixel(3 * (PANEL + MARGIN) + MARGIN, PANEL + 2 * MARGIN, Rgb([255, 255, 255]));
    for (i, (errors, max)) in panels.iter().enumerate() {
        let x0 = MARGIN + i as u32 * (PANEL + MARGIN);
        draw_panel(&mut image, x0, errors, *max, CURVE[i]);
    }
    image
}

/// One panel with its top-left corner at (x0, MARGIN).
fn draw_panel(image: &mut RgbImage, x0: u32, errors: &[f64], max: f64, color: Rgb<u8>) {
    let y0 = MARGIN;
    for q in 0..=4 {
        let offset = q * (PANEL - 1) / 4;
        for t in 0..PANEL {
            image.put_pixel(x0 + offset, y0 + t, GRID);
            image.put_pixel(x0 + t, y0 + offset, GRID);
        }
    }
    for t in 0..PANEL {
        image.put_pixel(x0, y0 + t, AXIS);
        image.put_pixel(x0 + t, y0 + PANEL - 1, AXIS);
    }
    let mut sorted: Vec<f64> = errors.iter().copied().filter(|e| !e.is_nan()).collect();
    sorted.sort_by(f64::total_cmp);
    let n = errors.len().max(1) as f64;
    for px in 0..PANEL {
        let tau = max * f64::from(px) / f64::from(PANEL - 1);
        let accuracy = sorted.partition_point(|&e| e <= tau) as f64 / n;
        let py = ((1.0 - accuracy) * f64::from(PANEL - 1)).round() as u32;
        for dy in 0..2 {
            image.put_pixel(x0 + px, (y0 + py + dy).min(y0 + PANEL - 1), color);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(add_m: f64) -> FrameErrors {
        FrameErrors {
            obj_id: "1".into(),
            add_m,
            adds_m: add_m,
            add_zflip_m: add_m,
            proj2d_px: 0.0,
            rot_deg: 0.0,
            trans_m: 0.0,
            mssd_m: 0.0,
            mspd_px: 0.0,
            diameter_m: 1.0,
        }
    }

    /// The row of the curve's pixel in column `px` of panel `panel`.
    fn curve_row(image: &RgbImage, panel: u32, px: u32) -> u32 {
        let x = MARGIN + panel * (PANEL + MARGIN) + px;
        (MARGIN..MARGIN + PANEL).find(|&y| *image.get_pixel(x, y) == CURVE[panel as usize]).expect("curve drawn")
    }

    #[test]
    fn the_curve_steps_up_at_each_error() {
        // Half the frames at 5 cm: accuracy 0.5 from τ = 5 cm, 1.0 only for the perfect Proj.2D.
        let image = accuracy_curves(&[frame(0.05), frame(1.0)]);
        let (left, right) = (curve_row(&image, 0, 10), curve_row(&image, 0, PANEL - 1));
        assert_eq!(left, MARGIN + PANEL - 1, "accuracy 0 below 5 cm");
        assert_eq!(right, MARGIN + (PANEL - 1) / 2 + 1, "accuracy 0.5 at 10 cm");
        assert_eq!(curve_row(&image, 2, 0), MARGIN, "Proj.2D errors of 0 give accuracy 1 from τ = 0");
    }
}
