//! `RUN_DIR/loss.png`: the training loss over steps on a log-scale y axis, titled with the run's name,
//! drawn with plotters (text in the font of `latentfusion_core::figure`): the weighted total of each
//! step, and exponential moving averages (of log10 loss) of the total and of each loss term (target
//! views solid, input views dashed), one legend entry each.

use std::ops::Range;

use image::RgbImage;
use latentfusion_core::figure::{Area, DrawResult, draw_on, font, legend};
use plotters::coord::combinators::BindKeyPoints;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use super::parallel::LossTerms;

const SIZE: (u32, u32) = (800, 480);
/// Smoothing factor of the exponential moving average.
const EMA: f64 = 0.9;
const RAW: RGBColor = RGBColor(245, 175, 110);
const TOTAL: RGBColor = RGBColor(20, 60, 200);
const DEPTH: RGBColor = RGBColor(30, 150, 60);
const MASK: RGBColor = RGBColor(190, 30, 150);

/// One line of the plot: its legend label, its (step, loss) points, colour, width and whether dashed.
struct Line {
    label: &'static str,
    points: Vec<(u64, f64)>,
    color: RGBColor,
    width: u32,
    dashed: bool,
}

/// The plot of the loss terms of each logged step of the run named `run`; non-positive or non-finite
/// values are skipped (no value left: bare axes).
pub fn loss_plot(points: &[(u64, LossTerms)], run: &str) -> RgbImage {
    draw(&lines(points), run).0
}

/// The lines of `points`; a term no step has (input views without `input_depth`) gives no line.
fn lines(points: &[(u64, LossTerms)]) -> Vec<Line> {
    let series = |term: fn(&LossTerms) -> Option<f64>| -> Vec<(u64, f64)> {
        let values = points.iter().filter_map(|(s, t)| term(t).map(|v| (*s, v)));
        values.filter(|p| p.1 > 0.0 && p.1.is_finite()).collect()
    };
    let line = |label, points, color, width, dashed| Line { label, points, color, width, dashed };
    let total = series(|t| Some(t.total));
    let lines = vec![
        line("total, each step", total.clone(), RAW, 1, false),
        line("total, moving average", smooth(&total), TOTAL, 3, false),
        line("depth, target views", smooth(&series(|t| Some(t.depth))), DEPTH, 2, false),
        line("mask, target views", smooth(&series(|t| Some(t.mask))), MASK, 2, false),
        line("depth, input views", smooth(&series(|t| t.input_depth)), DEPTH, 2, true),
        line("mask, input views", smooth(&series(|t| t.input_mask)), MASK, 2, true),
    ];
    lines.into_iter().filter(|l| !l.points.is_empty()).collect()
}

/// The axis ranges of `lines`: x their steps, y their losses (log scale) with a margin.
fn axes(lines: &[Line]) -> (Range<u64>, Range<f64>) {
    let all = || lines.iter().flat_map(|l| l.points.iter());
    let first = all().map(|p| p.0).min().unwrap_or(0);
    let steps = first..all().map(|p| p.0).max().unwrap_or(first).max(first + 1);
    let (lo, hi) = all().fold((f64::INFINITY, 0.0f64), |(lo, hi), p| (lo.min(p.1), hi.max(p.1)));
    (steps, if hi == 0.0 { 0.1..1.0 } else { lo / 1.15..hi * 1.15 })
}

/// The plot and its plotting area's pixel ranges (x, y).
fn draw(lines: &[Line], run: &str) -> (RgbImage, (Range<i32>, Range<i32>)) {
    let mut img = RgbImage::from_pixel(SIZE.0, SIZE.1, image::Rgb([255, 255, 255]));
    let px = draw_on(&mut img, |area| chart(area, lines, run));
    (img, px)
}

/// Draws the chart; returns the plotting area's pixel ranges.
fn chart(area: &Area, lines: &[Line], run: &str) -> DrawResult<(Range<i32>, Range<i32>)> {
    let (steps, loss) = axes(lines);
    let ticks = log_ticks(loss.start, loss.end);
    let mut chart = ChartBuilder::on(area)
        .caption(format!("training loss: {run}"), font(20.0, BLACK))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d(steps, loss.log_scale().with_key_points(ticks))?;
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .x_desc("optimizer step")
        .y_desc("loss, log scale (terms before weighting)")
        .label_style(font(14.0, BLACK))
        .axis_desc_style(font(15.0, BLACK))
        .y_label_formatter(&|v| tick_label(*v))
        .draw()?;
    for line in lines {
        let style = line.color.stroke_width(line.width);
        let points = line.points.iter().copied();
        let series = if line.dashed {
            chart.draw_series(DashedLineSeries::new(points, 8, 5, style))?
        } else {
            chart.draw_series(LineSeries::new(points, style))?
        };
        let dashed = line.dashed;
        series.label(line.label).legend(move |(x, y)| {
            let sample = [(x, y), (x + 20, y)];
            if dashed {
                DashedPathElement::new(sample, 6, 4, style).into_dyn()
            } else {
                PathElement::new(sample, style).into_dyn()
            }
        });
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    Ok(chart.plotting_area().get_pixel_range())
}

/// The exponential moving average of log10 loss, as losses.
fn smooth(pts: &[(u64, f64)]) -> Vec<(u64, f64)> {
    let mut ema = pts.first().map_or(0.0, |p| p.1.log10());
    pts.iter()
        .map(|&(s, l)| {
            ema = EMA * ema + (1.0 - EMA) * l.log10();
            (s, 10f64.powf(ema))
        })
        .collect()
}

/// Mantissas of the tick values, coarse to fine.
const MANTISSAS: [&[f64]; 4] = [
    &[1.0],
    &[1.0, 2.0, 5.0],
    &[1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0],
    &[1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 6.0, 7.0, 8.0, 9.0],
];

/// Tick values in `[lo, hi]`: mantissa times a power of ten, from the coarsest set of mantissas that
/// gives at least 4 ticks with no gap (ends included) over half the range in log scale.
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let decades = lo.log10().floor() as i32..=hi.log10().ceil() as i32;
    let pick = |mantissas: &[f64]| -> Vec<f64> {
        decades
            .clone()
            // Division by an exact power of ten rounds once: 3 / 10 is the f64 nearest 0.3.
            .flat_map(|d| mantissas.iter().map(move |m| if d < 0 { m / 10f64.powi(-d) } else { m * 10f64.powi(d) }))
            .filter(|v| (lo..=hi).contains(v))
            .collect()
    };
    let spread = |ticks: &[f64]| {
        let ends: Vec<f64> = [lo].iter().chain(ticks).chain([hi].iter()).map(|v| v.ln()).collect();
        ticks.len() >= 4 && ends.windows(2).all(|w| w[1] - w[0] <= 0.5 * (hi.ln() - lo.ln()))
    };
    MANTISSAS.iter().map(|m| pick(m)).find(|t| spread(t)).unwrap_or_else(|| pick(MANTISSAS[3]))
}

/// `0.05`, `2`, `300`; `1e-4` and `2e4` outside [0.001, 10000).
fn tick_label(v: f64) -> String {
    // The ticks are one digit times a power of ten: 3 significant digits print them exactly.
    let v = format!("{v:.2e}").parse::<f64>().unwrap_or(v);
    if (1e-3..1e4).contains(&v) { format!("{v}") } else { format!("{v:e}") }
}

#[cfg(test)]
mod tests {
    use image::Rgb;
    use latentfusion_core::figure::{dark_pixels, legend_box};

    use super::*;

    /// The pixel (column, row) where the plot of `lines` with plotting area `px` shows (step, loss).
    fn to_pixel(lines: &[Line], px: &(Range<i32>, Range<i32>), step: u64, loss: f64) -> (i32, i32) {
        let ((x, y), (steps, range)) = (px, axes(lines));
        let fx = (step - steps.start) as f64 / (steps.end - steps.start) as f64;
        let fy = (loss.ln() - range.start.ln()) / (range.end.ln() - range.start.ln());
        let px = x.start as f64 + fx * f64::from(x.end - x.start - 1);
        let py = (y.end - 1) as f64 - fy * f64::from(y.end - y.start - 1);
        (px.round() as i32, py.round() as i32)
    }

    /// Whether `p` is `color` blended with white at an opacity of 0.3 or more (the line or its
    /// antialiased edge).
    fn near(p: &Rgb<u8>, color: RGBColor) -> bool {
        let (ink, paper) =
            ([color.0, color.1, color.2].map(|c| 255.0 - f64::from(c)), p.0.map(|c| 255.0 - f64::from(c)));
        let k = (0..3).max_by(|&i, &j| ink[i].total_cmp(&ink[j])).unwrap_or(0);
        let alpha = paper[k] / ink[k];
        alpha >= 0.3 && (0..3).all(|i| (paper[i] - alpha * ink[i]).abs() <= 20.0)
    }

    /// The distance from `row` to the nearest pixel of `color` in column `x`.
    fn nearest(img: &RgbImage, x: i32, row: i32, color: RGBColor) -> i32 {
        let rows = 0..img.height() as i32;
        rows.filter(|&y| near(img.get_pixel(x as u32, y as u32), color))
            .map(|y| (y - row).abs())
            .min()
            .unwrap_or(i32::MAX)
    }

    fn dark_in(img: &RgbImage, xs: Range<i32>, ys: Range<i32>) -> usize {
        dark_pixels(img, xs.start as u32..xs.end as u32, ys.start as u32..ys.end as u32)
    }

    /// Terms of a run whose total falls 10× every 100 steps, depth is half of it and mask a tenth.
    fn run(steps: u64, input: bool) -> Vec<(u64, LossTerms)> {
        let terms = |s: u64| {
            let total = 10f64.powf(-(s as f64) / 100.0);
            let (depth, mask) = (total / 2.0, total / 10.0);
            let (input_depth, input_mask) = if input { (Some(depth / 3.0), Some(mask / 3.0)) } else { (None, None) };
            LossTerms { total, depth, mask, input_depth, input_mask }
        };
        (1..=steps).map(|s| (s, terms(s))).collect()
    }

    #[test]
    fn the_lines_lie_where_the_losses_say() {
        let points = run(200, false);
        let lines = lines(&points);
        let labels: Vec<&str> = lines.iter().map(|l| l.label).collect();
        assert_eq!(labels, ["total, each step", "total, moving average", "depth, target views", "mask, target views"]);
        let (img, px) = draw(&lines, "runs/smoke");
        assert_eq!(img.dimensions(), SIZE);
        assert_eq!(axes(&lines).0, 1..200);
        // Left of the legend (upper right) and clear of the other lines, each line is where it says.
        for s in [20, 60, 100] {
            for line in &lines {
                let (x, y) = to_pixel(&lines, &px, s, line.points[s as usize - 1].1);
                assert!(nearest(&img, x, y, line.color) <= 2, "step {s}: {} not at ({x}, {y})", line.label);
            }
        }
        // The average of log10 loss, falling 0.01 a step, lags 0.9 / 0.1 = 9 steps behind.
        let total = points[190].1.total;
        assert!((lines[1].points[199].1 / total - 1.0).abs() < 1e-6, "smoothed {}", lines[1].points[199].1);
        assert!((lines[3].points[199].1 / (total / 10.0) - 1.0).abs() < 1e-6, "a term is smoothed alike");
    }

    #[test]
    fn input_view_terms_are_dashed_lines_of_their_own() {
        let lines = lines(&run(200, true));
        assert_eq!(lines.len(), 6);
        assert_eq!((lines[4].label, lines[4].dashed, lines[4].color), ("depth, input views", true, DEPTH));
        assert_eq!((lines[5].label, lines[5].dashed, lines[5].color), ("mask, input views", true, MASK));
        let (img, px) = draw(&lines, "r");
        // Along the dashed line, some columns hold it and some (the gaps) do not.
        let hits: Vec<bool> = (10..80)
            .map(|s| {
                let (x, y) = to_pixel(&lines, &px, s, lines[5].points[s as usize - 1].1);
                nearest(&img, x, y, MASK) <= 1
            })
            .collect();
        assert!(hits.iter().filter(|&&h| h).count() > 20 && hits.iter().any(|&h| !h), "dashes: {hits:?}");
    }

    #[test]
    fn the_plot_has_a_title_tick_labels_axis_titles_and_a_legend() {
        let (img, (x, y)) = draw(&lines(&run(50, true)), "runs/smoke");
        let h = img.height() as i32;
        assert!(dark_in(&img, x.clone(), 0..y.start - 2) > 100, "title above the plot");
        assert!(dark_in(&img, 0..x.start - 2, y.clone()) > 100, "tick labels and title left of the plot");
        assert!(dark_in(&img, x.clone(), y.end + 2..h) > 100, "tick labels and title below the plot");
        // The legend, framed in the upper right: a sample of each line's colour, and text.
        let legend = legend_box(&img, x.start as u32 + 2..x.end as u32, y.start as u32..y.end as u32 - 2);
        let (cols, rows) = legend.expect("a framed legend");
        assert!(cols.end + 20 > x.end as u32 && rows.start < y.start as u32 + 20, "upper right: {cols:?} {rows:?}");
        let inside = |color| rows.clone().any(|r| cols.clone().any(|q| near(img.get_pixel(q, r), color)));
        assert!([RAW, TOTAL, DEPTH, MASK].into_iter().all(inside), "a sample of each line");
        let (cols, rows) = (cols.start + 2..cols.end - 2, rows.start + 2..rows.end - 2);
        let text = rows.flat_map(|r| cols.clone().map(move |q| (q, r))).filter(|&(q, r)| {
            let p = img.get_pixel(q, r).0;
            p.iter().max().unwrap() - p.iter().min().unwrap() < 20 && p[0] < 100
        });
        assert!(text.count() > 300, "legend text");
    }

    #[test]
    fn ticks_are_round_numbers_inside_the_range() {
        assert_eq!(log_ticks(0.8, 2.3), vec![0.8, 0.9, 1.0, 1.5, 2.0]);
        assert_eq!(log_ticks(0.58, 1.7), vec![0.6, 0.7, 0.8, 0.9, 1.0, 1.5]);
        assert_eq!(log_ticks(1e-5, 3.0), vec![1e-5, 1e-4, 1e-3, 0.01, 0.1, 1.0]);
        assert_eq!(log_ticks(0.004, 2.0), vec![0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0]);
        assert_eq!(tick_label(0.05), "0.05");
        assert_eq!(tick_label(3.0 * 10f64.powi(-1)), "0.3");
        assert_eq!(tick_label(1e-4), "1e-4");
    }

    #[test]
    fn no_finite_loss_gives_bare_axes() {
        let bad =
            LossTerms { total: f64::NAN, depth: -1.0, mask: 0.0, input_depth: Some(f64::INFINITY), input_mask: None };
        let lines = lines(&[(1, bad), (2, bad)]);
        assert!(lines.is_empty(), "no line of no finite positive value");
        let (img, (x, y)) = draw(&lines, "r");
        let coloured = |p: &Rgb<u8>| p.0.iter().max().unwrap() - p.0.iter().min().unwrap() > 40;
        let area = (x.start..x.end).flat_map(|q| y.clone().map(move |r| (q as u32, r as u32)));
        assert!(area.clone().all(|(q, r)| !coloured(img.get_pixel(q, r))), "no line drawn");
        assert!(dark_in(&img, 0..x.start - 2, y.clone()) > 50, "the axes are labelled");
    }
}
