//! The plotters backend of the figures: plotters' bitmap backend over an image's pixels, except for
//! text, which is drawn here in DejaVu Sans. Plotters 0.3.7's own ab_glyph text drops each glyph's
//! left side bearing (the letters of "threshold" drift apart); here each glyph is placed by the font's
//! advances, kerning and bearings, and the text's box is the one plotters measures (the advances'
//! sum wide, 0.806·size high), so plotters lays out the charts for the text drawn.

use ab_glyph::{Font, FontRef, GlyphId, PxScale, ScaleFont, point};
use plotters::prelude::BitMapBackend;
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingBackend, DrawingErrorKind};

/// DejaVu Sans (assets/fonts/DejaVuSans.ttf).
pub(super) const DEJAVU_SANS: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// The error of the bitmap backend.
type BitmapError = <BitMapBackend<'static> as DrawingBackend>::ErrorType;

/// An image's pixels, drawn on by plotters.
pub struct Canvas<'a> {
    bitmap: BitMapBackend<'a>,
    font: FontRef<'static>,
}

impl<'a> Canvas<'a> {
    /// A canvas over `pixels`, RGB rows of `size.0` pixels.
    pub fn new(pixels: &'a mut [u8], size: (u32, u32)) -> Canvas<'a> {
        Canvas { bitmap: BitMapBackend::with_buffer(pixels, size), font: dejavu_sans() }
    }
}

/// The compiled-in font.
pub(super) fn dejavu_sans() -> FontRef<'static> {
    FontRef::try_from_slice(DEJAVU_SANS).expect("assets/fonts/DejaVuSans.ttf, compiled in, is a font")
}

/// The ids of `text`'s glyphs, each with its pen position (advances plus kerning) at `size` pixels.
fn layout(font: &FontRef<'static>, text: &str, size: f32) -> Vec<(GlyphId, f32)> {
    let scaled = font.as_scaled(PxScale::from(size));
    let (mut pen, mut previous) = (0.0, None);
    let mut glyphs = Vec::with_capacity(text.len());
    for c in text.chars() {
        let id = scaled.glyph_id(c);
        pen += previous.map_or(0.0, |p| scaled.kern(p, id));
        glyphs.push((id, pen));
        pen += scaled.h_advance(id);
        previous = Some(id);
    }
    glyphs
}

/// The box of `text` at `size` pixels: its advance width and plotters' line height, size / 1.24.
pub(super) fn text_box(font: &FontRef<'static>, text: &str, size: f32) -> (i32, i32) {
    let scaled = font.as_scaled(PxScale::from(size));
    let width = layout(font, text, size).last().map_or(0.0, |&(id, pen)| pen + scaled.h_advance(id));
    (width as i32, (size / 1.24) as i32)
}

/// Each pixel of `text` at `size` pixels with its coverage, in the text's box (x from the pen's start;
/// the baseline where capitals sit centred in the box's height).
fn text_pixels(font: &FontRef<'static>, text: &str, size: f32, mut put: impl FnMut(i32, i32, f32)) {
    let height = text_box(font, text, size).1 as f32;
    let cap = font.outline_glyph(font.glyph_id('H').with_scale(size)).map_or(0.7 * size, |o| -o.px_bounds().min.y);
    let baseline = (height + cap) / 2.0;
    for (id, pen) in layout(font, text, size) {
        if let Some(outline) = font.outline_glyph(id.with_scale_and_position(size, point(pen, baseline))) {
            let min = outline.px_bounds().min;
            outline.draw(|x, y, c| put(min.x as i32 + x as i32, min.y as i32 + y as i32, c));
        }
    }
}

impl DrawingBackend for Canvas<'_> {
    type ErrorType = BitmapError;

    fn get_size(&self) -> (u32, u32) {
        self.bitmap.get_size()
    }

    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<BitmapError>> {
        self.bitmap.ensure_prepared()
    }

    fn present(&mut self) -> Result<(), DrawingErrorKind<BitmapError>> {
        self.bitmap.present()
    }

    fn draw_pixel(&mut self, point: BackendCoord, color: BackendColor) -> Result<(), DrawingErrorKind<BitmapError>> {
        self.bitmap.draw_pixel(point, color)
    }

    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<BitmapError>> {
        self.bitmap.draw_line(from, to, style)
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<BitmapError>> {
        self.bitmap.draw_rect(upper_left, bottom_right, style, fill)
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<BitmapError>> {
        self.bitmap.draw_path(path, style)
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<BitmapError>> {
        self.bitmap.draw_circle(center, radius, style, fill)
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<BitmapError>> {
        self.bitmap.fill_polygon(vert, style)
    }

    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<BitmapError>> {
        self.bitmap.blit_bitmap(pos, size, src)
    }

    /// `text` in DejaVu Sans (whatever family `style` names) at `style`'s size, colour, anchor and
    /// rotation, like plotters' default text drawing.
    fn draw_text<S: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<BitmapError>> {
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        let size = style.size() as f32;
        let (width, height) = text_box(&self.font, text, size);
        let dx = match style.anchor().h_pos {
            HPos::Left => 0,
            HPos::Right => -width,
            HPos::Center => -width / 2,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0,
            VPos::Center => -height / 2,
            VPos::Bottom => -height,
        };
        let (transform, (w, h)) = (style.transform(), self.get_size());
        let Canvas { bitmap, font } = self;
        let mut result = Ok(());
        text_pixels(font, text, size, |x, y, coverage| {
            let (x, y) = transform.transform(x + dx, y + dy);
            let (x, y) = (pos.0 + x, pos.1 + y);
            if result.is_ok() && (0..w as i32).contains(&x) && (0..h as i32).contains(&y) {
                let ink = BackendColor { alpha: color.alpha * f64::from(coverage), rgb: color.rgb };
                result = bitmap.draw_pixel((x, y), ink);
            }
        });
        result
    }

    fn estimate_text_size<S: BackendTextStyle>(
        &self,
        text: &str,
        style: &S,
    ) -> Result<(u32, u32), DrawingErrorKind<BitmapError>> {
        let (width, height) = text_box(&self.font, text, style.size() as f32);
        Ok((width.max(0) as u32, height.max(0) as u32))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first column of each run of inked columns of `text` at `size`.
    fn ink_starts(text: &str, size: f32) -> Vec<i32> {
        let mut columns = std::collections::BTreeSet::new();
        text_pixels(&dejavu_sans(), text, size, |x, _, c| {
            if c > 0.5 {
                columns.insert(x);
            }
        });
        let columns: Vec<i32> = columns.into_iter().collect();
        let starts = columns.windows(2).filter(|w| w[1] > w[0] + 1).map(|w| w[1]);
        columns.first().copied().into_iter().chain(starts).collect()
    }

    #[test]
    fn each_glyph_starts_at_its_pen_position_plus_its_left_side_bearing() {
        // At 100 px, 'o' and 'l' have bearings of several pixels, which plotters' own text drops.
        let (font, size) = (dejavu_sans(), 100.0);
        let scaled = font.as_scaled(PxScale::from(size));
        let glyphs = layout(&font, "olo", size);
        let expected: Vec<f32> = glyphs.iter().map(|&(id, pen)| pen + scaled.h_side_bearing(id)).collect();
        assert!(expected[0] > 3.0, "a bearing to find: {}", expected[0]);
        let found = ink_starts("olo", size);
        assert_eq!(found.len(), 3, "three separate glyphs: {found:?}");
        for (f, e) in found.iter().zip(&expected) {
            assert!((*f as f32 - e).abs() <= 1.0, "glyph ink at {f}, its metrics say {e}");
        }
    }

    #[test]
    fn the_text_box_is_the_advance_width_and_the_capitals_sit_inside_it() {
        let font = dejavu_sans();
        let (width, height) = text_box(&font, "HH", 40.0);
        let advance = font.as_scaled(PxScale::from(40.0)).h_advance(font.glyph_id('H'));
        assert_eq!(width, (2.0 * advance) as i32);
        assert_eq!(height, (40.0 / 1.24) as i32);
        let (mut top, mut bottom) = (i32::MAX, i32::MIN);
        text_pixels(&font, "HH", 40.0, |_, y, c| {
            if c > 0.5 {
                (top, bottom) = (top.min(y), bottom.max(y));
            }
        });
        assert!(top >= 0 && bottom < height, "capitals in rows {top}..={bottom} of a {height} px box");
        assert!((top - (height - 1 - bottom)).abs() <= 1, "and centred: {top} above, {} below", height - 1 - bottom);
    }
}
