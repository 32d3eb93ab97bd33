//! `RUN_DIR/loss.png`: the loss curve on a log-scale y axis (decade grid lines labelled `1e-2`,
//! ...), the raw per-step loss in grey and an exponentially smoothed line in blue, drawn with the
//! `image` crate.

use image::{Rgb, RgbImage};

const WIDTH: u32 = 480;
const HEIGHT: u32 = 300;
/// Left, right, top, bottom margins.
const MARGIN: [u32; 4] = [34, 10, 10, 18];
/// Smoothing factor of the exponential moving average.
const EMA: f64 = 0.9;

/// 3×5 glyphs (rows top to bottom, 3 bits each, MSB left) for `0-9`, `e` and `-`.
fn glyph(c: char) -> [u8; 5] {
    match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 3, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        'e' => [0, 7, 7, 4, 7],
        _ => [0, 0, 7, 0, 0],
    }
}

fn text(img: &mut RgbImage, x: u32, y: u32, s: &str, color: Rgb<u8>) {
    for (i, c) in s.chars().enumerate() {
        for (row, bits) in glyph(c).iter().enumerate() {
            for col in 0..3 {
                if bits >> (2 - col) & 1 == 1 {
                    img.put_pixel(x + 4 * i as u32 + col, y + row as u32, color);
                }
            }
        }
    }
}

/// A straight line from `a` to `b` (pixel coordinates), clipped to the image.
fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), color: Rgb<u8>) {
    let n = (b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil().max(1.0) as usize;
    for i in 0..=n {
        let t = i as f64 / n as f64;
        let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
        if x >= 0.0 && y >= 0.0 && (x as u32) < img.width() && (y as u32) < img.height() {
            img.put_pixel(x as u32, y as u32, color);
        }
    }
}

/// The plot of `(step, loss)` points; non-positive or non-finite losses are skipped.
pub fn loss_plot(points: &[(u64, f64)]) -> RgbImage {
    let mut img = RgbImage::from_pixel(WIDTH, HEIGHT, Rgb([255, 255, 255]));
    let [left, right, top, bottom] = MARGIN.map(f64::from);
    let (x1, y1) = (f64::from(WIDTH) - right, f64::from(HEIGHT) - bottom);
    let pts: Vec<(f64, f64)> =
        points.iter().filter(|p| p.1 > 0.0 && p.1.is_finite()).map(|&(s, l)| (s as f64, l.log10())).collect();
    line(&mut img, (left, top), (left, y1), Rgb([0, 0, 0]));
    line(&mut img, (left, y1), (x1, y1), Rgb([0, 0, 0]));
    let Some(&(first, _)) = pts.first() else { return img };
    let last = pts.last().map_or(first, |p| p.0).max(first + 1.0);
    let lo = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min).floor();
    let hi = pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max).ceil().max(lo + 1.0);
    let px = |s: f64| left + (s - first) / (last - first) * (x1 - left);
    let py = |l: f64| y1 - (l - lo) / (hi - lo) * (y1 - top);
    for decade in lo as i32..=hi as i32 {
        let y = py(f64::from(decade));
        line(&mut img, (left + 1.0, y), (x1, y), Rgb([225, 225, 225]));
        text(&mut img, 2, (y as u32).saturating_sub(2).min(HEIGHT - 6), &format!("1e{decade}"), Rgb([0, 0, 0]));
    }
    text(
        &mut img,
        x1 as u32 - 4 * last.to_string().len() as u32,
        y1 as u32 + 6,
        &format!("{}", last as u64),
        Rgb([0, 0, 0]),
    );
    for w in pts.windows(2) {
        line(&mut img, (px(w[0].0), py(w[0].1)), (px(w[1].0), py(w[1].1)), Rgb([190, 190, 190]));
    }
    let mut ema = pts[0].1;
    let mut prev = (px(pts[0].0), py(ema));
    for &(s, l) in &pts[1..] {
        ema = EMA * ema + (1.0 - EMA) * l;
        let next = (px(s), py(ema));
        line(&mut img, prev, next, Rgb([20, 60, 200]));
        prev = next;
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_falling_loss_is_drawn_high_on_the_left_and_low_on_the_right() {
        let points: Vec<(u64, f64)> = (1..=200).map(|s| (s, 10f64.powf(-(s as f64) / 100.0))).collect();
        let img = loss_plot(&points);
        assert_eq!(img.dimensions(), (WIDTH, HEIGHT));
        let blue_rows =
            |x: u32| (0..HEIGHT).filter(|&y| img.get_pixel(x, y) == &Rgb([20, 60, 200])).collect::<Vec<_>>();
        let (early, late) = (blue_rows(MARGIN[0] + 40), blue_rows(WIDTH - MARGIN[1] - 5));
        assert!(!early.is_empty() && !late.is_empty());
        assert!(early[0] + 50 < late[0], "curve must fall: {early:?} vs {late:?}");
        // Decades 1e-2 .. 1e0 are labelled: some dark pixels in the left margin.
        assert!((0..HEIGHT).any(|y| img.get_pixel(3, y) == &Rgb([0, 0, 0])));
    }

    #[test]
    fn empty_and_non_finite_losses_give_bare_axes() {
        let img = loss_plot(&[(1, f64::NAN), (2, -1.0)]);
        assert_eq!(img.get_pixel(MARGIN[0], 20), &Rgb([0, 0, 0]));
    }
}
