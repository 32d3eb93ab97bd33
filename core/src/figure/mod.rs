//! Text in the pictures the tool writes (`loss.png`, `curves.png`, prediction grids, contact sheets):
//! plotters draws on an [`RgbImage`]'s pixels ([`Canvas`]), in DejaVu Sans, which ships in
//! `assets/fonts` (its licence beside it) and is compiled in, so no system font is looked up. Image
//! grids get a header row naming each column ([`with_header`]).

mod canvas;

use std::ops::Range;
use std::sync::Once;

pub use canvas::Canvas;
use image::{Rgb, RgbImage, imageops};
use plotters::coord::{CoordTranslate, Shift};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// The family name of the font, for plotters' text styles.
pub const FONT: &str = "sans-serif";

/// Largest and smallest font size of a header row, pixels.
const HEADER_SIZE: [f64; 2] = [14.0, 8.0];
/// Space above and below a header's text, pixels.
const HEADER_PAD: u32 = 4;
/// Narrowest cell of a grid with a header, pixels.
const MIN_CELL: u32 = 64;

/// A plotters drawing area over an image's pixels.
pub type Area<'a> = DrawingArea<Canvas<'a>, Shift>;

/// What plotters' drawing returns.
pub type DrawResult<T> = Result<T, DrawingAreaErrorKind<<Canvas<'static> as DrawingBackend>::ErrorType>>;

/// Registers [`FONT`] with plotters (once per process), which measures legends with it; every
/// function here calls it.
pub fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let loaded = plotters::style::register_font(FONT, FontStyle::Normal, canvas::DEJAVU_SANS).is_ok();
        assert!(loaded, "assets/fonts/DejaVuSans.ttf, compiled in, is not a font");
    });
}

/// Runs `draw` on a plotters area covering `image`, and returns what it returns.
///
/// # Panics
/// If plotters fails, which drawing into memory with the compiled-in font does not do: its only errors
/// are a missing font and a failing output file.
pub fn draw_on<T>(image: &mut RgbImage, draw: impl FnOnce(&Area) -> DrawResult<T>) -> T {
    register_font();
    let size = image.dimensions();
    let area = Canvas::new(image.as_mut(), size).into_drawing_area();
    draw(&area).expect("plotters draws into a memory buffer with the compiled-in font")
}

/// A text style of [`FONT`] at `size` pixels in `color`.
pub fn font(size: f64, color: RGBColor) -> TextStyle<'static> {
    register_font();
    TextStyle { color: color.to_backend_color(), ..TextStyle::from((FONT, size).into_font()) }
}

/// Width in pixels of `text` at `size`.
fn text_width(text: &str, size: f64) -> u32 {
    canvas::text_box(&canvas::dejavu_sans(), text, size as f32).0.max(0) as u32
}

/// `grid` under a white header row that names its columns: `labels[i]` (lines split at `\n`) centred
/// over column i, which starts at x = i·(`cell` + `gap`) and is `cell` wide; columns past the grid's
/// width are not labelled. A grid of cells narrower than 64 px is first enlarged by the smallest
/// integer factor that makes them 64 px or wider (nearest neighbour: each pixel becomes a block).
/// The font shrinks (down to 8 px) until the widest line fits a cell.
pub fn with_header(grid: &RgbImage, labels: &[&str], cell: u32, gap: u32) -> RgbImage {
    let k = MIN_CELL.div_ceil(cell.max(1));
    let grid = imageops::resize(grid, grid.width() * k, grid.height() * k, imageops::FilterType::Nearest);
    let (cell, gap) = (cell * k, gap * k);
    let widest = labels.iter().flat_map(|l| l.lines()).map(|l| text_width(l, HEADER_SIZE[0])).max().unwrap_or(0);
    let fit = HEADER_SIZE[0] * f64::from(cell.saturating_sub(4)) / f64::from(widest.max(1));
    let size = fit.clamp(HEADER_SIZE[1], HEADER_SIZE[0]).floor();
    let lines = labels.iter().map(|l| l.lines().count()).max().unwrap_or(0).max(1) as u32;
    let line_height = (size * 1.2).ceil() as u32;
    let height = lines * line_height + 2 * HEADER_PAD;
    let mut out = RgbImage::from_pixel(grid.width(), grid.height() + height, Rgb([255, 255, 255]));
    imageops::replace(&mut out, &grid, 0, i64::from(height));
    let style = font(size, BLACK).pos(Pos::new(HPos::Center, VPos::Top));
    let width = grid.width();
    draw_on(&mut out, |area| {
        for (i, label) in labels.iter().enumerate() {
            let x0 = i as u32 * (cell + gap);
            if x0 >= width {
                break;
            }
            for (k, line) in label.lines().enumerate() {
                let y = HEADER_PAD + k as u32 * line_height;
                area.draw(&Text::new(line, ((x0 + cell / 2) as i32, y as i32), style.clone()))?;
            }
        }
        Ok(())
    });
    out
}

/// The legend of `chart`'s labelled series at `position`: the plots' font, on white, framed.
pub fn legend<'a, 'b: 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, Canvas<'b>, CT>,
    position: SeriesLabelPosition,
) -> DrawResult<()> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(font(14.0, BLACK))
        .draw()
}

/// How many pixels of `image` in columns `xs` and rows `ys` are text-dark (luma below 100 of 255):
/// for tests that look for text.
pub fn dark_pixels(image: &RgbImage, xs: Range<u32>, ys: Range<u32>) -> usize {
    let dark = |p: &Rgb<u8>| {
        let [r, g, b] = p.0.map(u32::from);
        (299 * r + 587 * g + 114 * b) / 1000 < 100
    };
    ys.flat_map(|y| xs.clone().map(move |x| (x, y))).filter(|&(x, y)| dark(image.get_pixel(x, y))).count()
}

/// The box (columns, rows) of a legend's black frame inside `xs` × `ys`: from the first to the last
/// row holding a run of 40 or more black pixels, over that run's columns. For tests.
pub fn legend_box(image: &RgbImage, xs: Range<u32>, ys: Range<u32>) -> Option<(Range<u32>, Range<u32>)> {
    let longest_run = |y: u32| {
        let (mut best, mut start) = (0..0, None);
        for x in xs.start..=xs.end {
            match (x < xs.end && image.get_pixel(x, y).0 == [0, 0, 0], start) {
                (true, None) => start = Some(x),
                (false, Some(s)) => {
                    if x - s > best.end - best.start {
                        best = s..x;
                    }
                    start = None;
                }
                _ => {}
            }
        }
        (best.end - best.start >= 40).then_some(best)
    };
    let rows: Vec<(u32, Range<u32>)> = ys.filter_map(|y| longest_run(y).map(|r| (y, r))).collect();
    let (first, last) = (rows.first()?, rows.last()?);
    (last.0 > first.0).then(|| (first.1.clone(), first.0..last.0 + 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_compiled_in_font_loads_and_measures_text() {
        let (w1, w2) = (text_width("depth", 14.0), text_width("depth depth", 14.0));
        assert!(w1 > 20 && w1 < 60, "'depth' at 14 px is {w1} px wide");
        assert!(w2 > 2 * w1, "a longer text is wider: {w2} vs {w1}");
        assert!(text_width("depth", 28.0) > w1 * 3 / 2, "a larger size is wider");
    }

    /// Dark pixels of `img` in the columns `x0..x1` of rows `y0..y1`.
    fn dark(img: &RgbImage, [x0, x1]: [u32; 2], [y0, y1]: [u32; 2]) -> usize {
        dark_pixels(img, x0..x1, y0..y1)
    }

    #[test]
    fn the_header_names_each_column_above_the_unchanged_grid() {
        let grid = RgbImage::from_fn(3 * 66 - 2, 50, |x, _| Rgb([(x % 256) as u8, 7, 9]));
        let out = with_header(&grid, &["true\ndepth", "mask", "predicted\ndepth"], 64, 2);
        let header = out.height() - grid.height();
        assert!(header >= 2 * 8 + 2 * HEADER_PAD, "two lines of text: header {header} px");
        assert_eq!(out.width(), grid.width());
        assert!(
            (0..grid.height()).all(|y| (0..grid.width()).all(|x| out.get_pixel(x, y + header) == grid.get_pixel(x, y)))
        );
        for (c, lines) in [2, 1, 2].into_iter().enumerate() {
            let x0 = c as u32 * 66;
            let first = dark(&out, [x0, x0 + 64], [0, header / 2]);
            let second = dark(&out, [x0, x0 + 64], [header / 2, header]);
            assert!(first > 15, "column {c}: text in the first line ({first} dark pixels)");
            assert_eq!(second > 15, lines == 2, "column {c}: a second line only where the label has one");
            // The text stays inside its column and clear of the column edges.
            assert_eq!(dark(&out, [x0, x0 + 1], [0, header]), 0, "column {c} text reaches its left edge");
        }
        assert_eq!(dark(&out, [0, out.width()], [0, 1]), 0, "text is not clipped at the top");
    }

    #[test]
    fn long_labels_shrink_to_fit_their_cells() {
        assert!(text_width("predicted depth", HEADER_SIZE[0]) > 64, "the label would not fit at full size");
        let out = with_header(&RgbImage::new(2 * 66 - 2, 4), &["predicted depth", "x"], 64, 2);
        let header = out.height() - 4;
        assert!(dark(&out, [0, 64], [0, header]) > 10, "the label is drawn");
        assert_eq!(dark(&out, [64, 66], [0, header]) + dark(&out, [0, 1], [0, header]), 0, "and stays in its cell");
    }

    #[test]
    fn small_cells_are_enlarged_pixel_for_pixel() {
        let grid = RgbImage::from_fn(2 * 18 - 2, 16, |x, y| Rgb([x as u8, y as u8, 0]));
        let out = with_header(&grid, &["a", "b"], 16, 2);
        assert_eq!(out.width(), 4 * grid.width(), "16 px cells become 64 px");
        let header = out.height() - 4 * grid.height();
        for (x, y) in [(0, 0), (5, 3), (33, 15)] {
            for (dx, dy) in [(0, 0), (3, 3)] {
                assert_eq!(out.get_pixel(4 * x + dx, header + 4 * y + dy), grid.get_pixel(x, y));
            }
        }
    }
}
