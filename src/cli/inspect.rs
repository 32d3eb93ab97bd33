//! `latentfusion inspect`: what a shard holds, and a contact sheet (colour, colour-mapped depth,
//! mask) of some of its views.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use image::{Rgb, RgbImage, imageops};
use latentfusion_core::View;
use latentfusion_core::figure::with_header;
use latentfusion_core::fsutil::write_atomic;
use latentfusion_core::shard::ShardReader;

#[derive(Args, Debug)]
pub struct InspectArgs {
    /// A shard-NNNNNN.tar (or its .json index).
    shard: PathBuf,
    /// Write a contact sheet PNG here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Objects on the contact sheet.
    #[arg(long, default_value_t = 4)]
    objects: usize,
    /// Views per object on the contact sheet.
    #[arg(long, default_value_t = 6)]
    views: usize,
    /// Height of one cell of the sheet, pixels.
    #[arg(long, default_value_t = 120)]
    cell: u32,
}

/// Lists the shard and writes the sheet.
pub fn run(args: InspectArgs) -> anyhow::Result<()> {
    let reader = ShardReader::open(&args.shard)?;
    let objects = reader.objects();
    let views: usize = objects.iter().map(|o| o.views).sum();
    println!("{}: {} objects, {} views", reader.tar_path().display(), objects.len(), views);
    if reader.index_rebuilt() {
        println!("index file missing: rebuilt from the tar headers");
    }
    if let Some(fingerprint) = &reader.index().fingerprint {
        println!("fingerprint {fingerprint}");
    }
    println!("{:<36} {:>5} {:>9} {:>9}  source", "key", "views", "diameter", "triangles");
    for o in objects {
        let meta = reader.read_object(&o.key)?;
        println!("{:<36} {:>5} {:>9.3} {:>9}  {}", o.key, o.views, meta.diameter, meta.triangles, meta.source);
    }
    if let Some(out) = &args.out {
        let mut rows = Vec::new();
        for o in objects.iter().take(args.objects) {
            let views: Vec<View> =
                (0..o.views.min(args.views)).map(|v| reader.read_view(&o.key, v)).collect::<Result<_, _>>()?;
            rows.push(views);
        }
        let sheet = contact_sheet(&rows, args.cell);
        let mut png = Vec::new();
        sheet.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)?;
        write_atomic(out, &png).with_context(|| format!("writing {}", out.display()))?;
        println!("contact sheet: {}", out.display());
    }
    Ok(())
}

/// One row per object: for each view, colour, depth (turbo colour map) and mask side by side, each
/// cropped to a square around the object so small objects in full frames stay visible; a header row
/// names the columns.
fn contact_sheet(rows: &[Vec<View>], cell_h: u32) -> RgbImage {
    let cell_w = cell_h;
    let cols = rows.iter().map(Vec::len).max().unwrap_or(0) as u32 * 3;
    let gap = 2;
    let mut sheet = RgbImage::from_pixel(
        cols.max(1) * (cell_w + gap),
        rows.len().max(1) as u32 * (cell_h + gap),
        Rgb([32, 32, 32]),
    );
    for (r, views) in rows.iter().enumerate() {
        for (c, view) in views.iter().enumerate() {
            let [x, y, side] = object_square(view);
            let cells = [view.color.clone(), depth_colormap(view), gray_to_rgb(&view.mask)];
            for (k, img) in cells.iter().enumerate() {
                let square = imageops::crop_imm(img, x, y, side, side).to_image();
                let small = imageops::resize(&square, cell_w, cell_h, imageops::FilterType::Triangle);
                let x = (c as u32 * 3 + k as u32) * (cell_w + gap);
                imageops::replace(&mut sheet, &small, x as i64, (r as u32 * (cell_h + gap)) as i64);
            }
        }
    }
    let names: Vec<String> =
        (0..cols / 3).flat_map(|v| ["colour", "depth", "mask"].map(|k| format!("view {v}\n{k}"))).collect();
    with_header(&sheet, &names.iter().map(String::as_str).collect::<Vec<_>>(), cell_w, gap)
}

/// The square [x, y, side] around the mask's bounding box with a 15% margin, inside the image.
fn object_square(view: &View) -> [u32; 3] {
    let (w, h) = view.mask.dimensions();
    let on = view.mask.enumerate_pixels().filter(|p| p.2.0[0] > 0);
    let (x0, y0, x1, y1) =
        on.fold((w, h, 0, 0), |(a, b, c, d), (x, y, _)| (a.min(x), b.min(y), c.max(x + 1), d.max(y + 1)));
    if x0 >= x1 {
        let side = w.min(h);
        return [(w - side) / 2, (h - side) / 2, side];
    }
    let side = (((x1 - x0).max(y1 - y0) as f32 * 1.3) as u32).clamp(1, w.min(h));
    let clamp = |c: u32, limit: u32| c.saturating_sub(side / 2).min(limit - side);
    [clamp((x0 + x1) / 2, w), clamp((y0 + y1) / 2, h), side]
}

fn gray_to_rgb(img: &image::GrayImage) -> RgbImage {
    RgbImage::from_fn(img.width(), img.height(), |x, y| Rgb([img.get_pixel(x, y).0[0]; 3]))
}

/// Foreground depth mapped near (red) to far (blue) with Google's Turbo; background black.
fn depth_colormap(view: &View) -> RgbImage {
    let fg = view.depth.pixels().map(|p| p.0[0]).filter(|&z| z > 0.0);
    let (lo, hi) = fg.fold((f32::INFINITY, 0.0f32), |(lo, hi), z| (lo.min(z), hi.max(z)));
    RgbImage::from_fn(view.depth.width(), view.depth.height(), |x, y| {
        let z = view.depth.get_pixel(x, y).0[0];
        if z <= 0.0 { Rgb([0, 0, 0]) } else { turbo(1.0 - (z - lo) / (hi - lo).max(1e-9)) }
    })
}

/// Turbo colour map, polynomial approximation (Mikhailov 2019), t in [0, 1].
fn turbo(t: f32) -> Rgb<u8> {
    let t = t.clamp(0.0, 1.0);
    let poly = |c: [f32; 6]| c.iter().rev().fold(0.0, |acc, k| acc * t + k);
    let r = poly([0.1357, 4.6154, -42.6603, 132.1311, -152.9424, 59.2864]);
    let g = poly([0.0914, 2.1942, 4.8430, -14.1850, 4.2773, 2.8296]);
    let b = poly([0.1067, 12.6419, -60.5821, 110.3628, -89.9031, 27.3482]);
    Rgb([r, g, b].map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8))
}

#[cfg(test)]
mod tests {
    use image::{GrayImage, ImageBuffer, Luma};
    use latentfusion_core::figure::dark_pixels;
    use latentfusion_core::{Camera, Intrinsics, Rigid};

    use super::*;

    /// A 40×40 view of a red square (depth 2) on black.
    fn view() -> View {
        let inside = |x: u32, y: u32| (10..30).contains(&x) && (10..30).contains(&y);
        let k = Intrinsics { fx: 40.0, fy: 40.0, cx: 20.0, cy: 20.0, width: 40, height: 40 };
        View {
            color: RgbImage::from_fn(40, 40, |x, y| if inside(x, y) { Rgb([200, 0, 0]) } else { Rgb([0, 0, 0]) }),
            depth: ImageBuffer::from_fn(40, 40, |x, y| Luma([if inside(x, y) { 2.0 } else { 0.0 }])),
            mask: GrayImage::from_fn(40, 40, |x, y| Luma([if inside(x, y) { 255 } else { 0 }])),
            camera: Camera::new(k, Rigid::IDENTITY),
        }
    }

    #[test]
    fn the_sheet_names_each_column_above_the_cells() {
        let (cell, gap) = (100, 2);
        let sheet = contact_sheet(&[vec![view(), view()], vec![view()]], cell);
        assert_eq!(sheet.width(), 6 * (cell + gap));
        let header = sheet.height() - 2 * (cell + gap);
        assert!(header >= 20, "a header row of {header} px");
        // Under the header: the square, cropped and enlarged, fills the cells (colour red, mask white).
        let centre =
            |col: u32, row: u32| sheet.get_pixel(col * (cell + gap) + cell / 2, header + row * (cell + gap) + cell / 2);
        assert_eq!(centre(0, 0), &Rgb([200, 0, 0]));
        assert_eq!(centre(5, 0), &Rgb([255, 255, 255]));
        assert_eq!(centre(3, 1), &Rgb([32, 32, 32]), "the second object has one view");
        for col in 0..6 {
            let dark = dark_pixels(&sheet, col * (cell + gap)..col * (cell + gap) + cell, 0..header);
            assert!(dark > 30, "column {col} is named");
        }
    }
}
