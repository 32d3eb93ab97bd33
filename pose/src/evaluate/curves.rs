//! `curves.png`: accuracy-threshold curves over every frame of an evaluation, the percentage of frames
//! whose error is at most τ, in two panels: ADD and ADD-S over τ ∈ [0, 10 cm], Proj.2D over
//! τ ∈ [0, 40 px] (the ranges of the paper's AUCs). Titled with the dataset and the frame count, drawn
//! with plotters (text in the font of `latentfusion_core::figure`).

use std::ops::Range;

use image::{Rgb, RgbImage};
use latentfusion_core::figure::{Area, DrawResult, draw_on, font, legend};
use plotters::prelude::*;

use crate::metrics::FrameErrors;
use crate::metrics::summary::{ADD_AUC_MAX_M, PROJ2D_AUC_MAX_PX};

const SIZE: (u32, u32) = (960, 440);
const CURVE: [RGBColor; 3] = [RGBColor(31, 119, 180), RGBColor(44, 160, 44), RGBColor(214, 39, 40)];

/// One curve: its legend name, the frames' errors (in the panel's unit) and its colour.
struct Curve {
    name: &'static str,
    errors: Vec<f64>,
    color: RGBColor,
}

/// The curves of `frames` of the dataset named `dataset` (no frame: empty axes).
pub fn accuracy_curves(frames: &[FrameErrors], dataset: &str) -> RgbImage {
    draw(frames, dataset).0
}

/// The pixel ranges of each panel's plotting area.
type Panels = [(Range<i32>, Range<i32>); 2];

fn draw(frames: &[FrameErrors], dataset: &str) -> (RgbImage, Panels) {
    let column = |f: fn(&FrameErrors) -> f64| frames.iter().map(f).collect::<Vec<_>>();
    let metric = vec![
        Curve { name: "ADD", errors: column(|f| 100.0 * f.add_m), color: CURVE[0] },
        Curve { name: "ADD-S", errors: column(|f| 100.0 * f.adds_m), color: CURVE[1] },
    ];
    let pixel = vec![Curve { name: "Proj.2D", errors: column(|f| f.proj2d_px), color: CURVE[2] }];
    let title = format!("{dataset}: pose accuracy over {} frames", frames.len());
    let mut image = RgbImage::from_pixel(SIZE.0, SIZE.1, Rgb([255, 255, 255]));
    let panels = draw_on(&mut image, |root| {
        let root = root.titled(&title, font(20.0, BLACK))?;
        let halves = root.split_evenly((1, 2));
        let left = panel(&halves[0], "ADD and ADD-S", "threshold τ (cm)", 100.0 * ADD_AUC_MAX_M, &metric)?;
        let right = panel(&halves[1], "Proj.2D", "threshold τ (px)", PROJ2D_AUC_MAX_PX, &pixel)?;
        Ok([left, right])
    });
    (image, panels)
}

/// One panel over τ ∈ [0, max]; returns its plotting area's pixel ranges.
fn panel(area: &Area, title: &str, x_desc: &str, max: f64, curves: &[Curve]) -> DrawResult<(Range<i32>, Range<i32>)> {
    let mut chart = ChartBuilder::on(area)
        .caption(title, font(16.0, BLACK))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..max, 0.0..100.0)?;
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .x_desc(x_desc)
        .y_desc("frames with error ≤ τ (%)")
        .label_style(font(14.0, BLACK))
        .axis_desc_style(font(15.0, BLACK))
        // Ticks on whole numbers: every cm, every 5 px, every 10 %.
        .x_labels(if max > 20.0 { 9 } else { 11 })
        .y_labels(11)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .draw()?;
    for curve in curves {
        let style = curve.color.stroke_width(2);
        chart
            .draw_series(LineSeries::new(staircase(&curve.errors, max), style))?
            .label(curve.name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style));
    }
    legend(&mut chart, SeriesLabelPosition::LowerRight)?;
    Ok(chart.plotting_area().get_pixel_range())
}

/// The corners of the step function 100·#(e ≤ τ)/n over τ ∈ [0, max]; NaN errors never count. No
/// errors: no point.
fn staircase(errors: &[f64], max: f64) -> Vec<(f64, f64)> {
    if errors.is_empty() {
        return Vec::new();
    }
    let mut sorted: Vec<f64> = errors.iter().copied().filter(|e| !e.is_nan()).collect();
    sorted.sort_by(f64::total_cmp);
    let percent = |count: usize| 100.0 * count as f64 / errors.len() as f64;
    let at_zero = sorted.partition_point(|&e| e <= 0.0);
    let mut points = vec![(0.0, percent(at_zero))];
    let mut count = at_zero;
    while count < sorted.len() && sorted[count] <= max {
        let e = sorted[count];
        points.push((e, percent(count)));
        count = sorted.partition_point(|&x| x <= e);
        points.push((e, percent(count)));
    }
    points.push((max, percent(count)));
    points
}

#[cfg(test)]
mod tests {
    use latentfusion_core::figure::{dark_pixels, legend_box};

    use super::*;

    fn frame(add_m: f64, adds_m: f64, proj2d_px: f64) -> FrameErrors {
        FrameErrors {
            obj_id: "1".into(),
            add_m,
            adds_m,
            add_zflip_m: add_m,
            proj2d_px,
            rot_deg: 0.0,
            trans_m: 0.0,
            mssd_m: 0.0,
            mspd_px: 0.0,
            diameter_m: 1.0,
        }
    }

    /// The pixel where a panel with plotting area `px` over [0, max] × [0, 100] shows (τ, percent).
    fn to_pixel(px: &(Range<i32>, Range<i32>), max: f64, tau: f64, percent: f64) -> (u32, i32) {
        let (x, y) = px;
        let fx = x.start as f64 + tau / max * f64::from(x.end - x.start - 1);
        let fy = (y.end - 1) as f64 - percent / 100.0 * f64::from(y.end - y.start - 1);
        (fx.round() as u32, fy.round() as i32)
    }

    /// The distance from `row` to the nearest pixel of `color` (within 40 per channel) in column `x`.
    fn nearest(image: &RgbImage, x: u32, row: i32, color: RGBColor) -> i32 {
        let near = |p: &Rgb<u8>| p.0.iter().zip([color.0, color.1, color.2]).all(|(&a, b)| a.abs_diff(b) <= 40);
        let rows = 0..image.height() as i32;
        rows.filter(|&y| near(image.get_pixel(x, y as u32))).map(|y| (y - row).abs()).min().unwrap_or(i32::MAX)
    }

    #[test]
    fn the_curves_step_up_at_each_error_where_the_axes_say() {
        // ADD 5 cm and 1 m: 0 % below 5 cm, 50 % from 5 cm; ADD-S 2.5 cm and 8 cm: 50 % from 2.5 cm, 100 %
        // from 8 cm; Proj.2D 10 px and 30 px: 50 % from 10 px, 100 % from 30 px. (Where two curves
        // coincide, ADD-S is drawn over ADD.)
        let (image, panels) = draw(&[frame(0.05, 0.025, 10.0), frame(1.0, 0.08, 30.0)], "shards/val");
        assert_eq!(image.dimensions(), SIZE);
        let checks = [
            (0, 10.0, 4.0, 0.0, CURVE[0]),
            (0, 10.0, 9.0, 50.0, CURVE[0]),
            (0, 10.0, 1.5, 0.0, CURVE[1]),
            (0, 10.0, 4.0, 50.0, CURVE[1]),
            (0, 10.0, 9.0, 100.0, CURVE[1]),
            (1, 40.0, 5.0, 0.0, CURVE[2]),
            (1, 40.0, 20.0, 50.0, CURVE[2]),
            (1, 40.0, 35.0, 100.0, CURVE[2]),
        ];
        for (panel, max, tau, percent, color) in checks {
            let (x, y) = to_pixel(&panels[panel], max, tau, percent);
            assert!(nearest(&image, x, y, color) <= 2, "panel {panel}, τ {tau}: no curve at {percent} % (row {y})");
        }
    }

    #[test]
    fn the_plot_has_a_title_labelled_axes_and_legends() {
        let (image, panels) = draw(&[frame(0.02, 0.01, 3.0)], "shards/val");
        let dark = |xs: Range<i32>, ys: Range<i32>| {
            dark_pixels(&image, xs.start as u32..xs.end as u32, ys.start as u32..ys.end as u32)
        };
        assert!(dark(0..SIZE.0 as i32, 0..20) > 150, "title at the top");
        for (x, y) in &panels {
            assert!(dark(x.clone(), y.end + 2..SIZE.1 as i32) > 100, "tick labels and axis title below");
            assert!(dark(x.start - 56..x.start - 2, y.clone()) > 100, "tick labels and axis title on the left");
            let legend = legend_box(&image, x.start as u32 + 2..x.end as u32, y.start as u32..y.end as u32 - 2);
            let (cols, rows) = legend.expect("a framed legend");
            assert!(cols.end + 20 > x.end as u32 && rows.end + 20 > y.end as u32, "lower right: {cols:?} {rows:?}");
            let text = dark(cols.start as i32 + 2..cols.end as i32 - 2, rows.start as i32 + 2..rows.end as i32 - 2);
            assert!(text > 60, "legend text ({text} dark pixels)");
        }
    }

    #[test]
    fn the_staircase_counts_nan_as_failure_and_ties_once() {
        let corners = staircase(&[0.0, 2.0, 2.0, f64::NAN, 20.0], 10.0);
        assert_eq!(corners, vec![(0.0, 20.0), (2.0, 20.0), (2.0, 60.0), (10.0, 60.0)]);
        assert!(staircase(&[], 10.0).is_empty());
    }
}
