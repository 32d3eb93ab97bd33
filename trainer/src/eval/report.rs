//! `eval-recon`'s outputs: `report.json` (the means, the baselines and one entry per object) and
//! `predictions.png`, a grid under a header row naming its columns, with one row per shown target
//! view and the columns reference colour (the nearest reference view), true depth, predicted depth,
//! sphere depth, nearest-view depth, true mask, predicted mask. Depth is drawn bright (near,
//! t_z − d/2) to dark (far, t_z + d/2), black off the mask.

use std::io::Cursor;
use std::path::Path;

use image::{ImageFormat, Rgb, RgbImage};
use latentfusion_core::figure::with_header;
use latentfusion_core::fsutil::write_atomic;
use latentfusion_core::shard::SkippedShard;
use serde::Serialize;

use super::EvalError;
use super::metrics::{DepthMask, Metrics};
use crate::data::Planar;

/// The baselines' metrics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Baselines {
    /// The bounding sphere.
    pub sphere: Metrics,
    /// The nearest reference view, reprojected.
    pub nearest_view: Metrics,
}

/// The metrics of one object, means over its target views.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ObjectReport {
    /// Object key.
    pub key: String,
    /// Its shard file.
    pub shard: String,
    /// Diameter in the shard's units.
    pub diameter: f32,
    /// The reference views, in sampling order.
    pub reference_views: Vec<usize>,
    /// How many target views were rendered.
    pub target_views: usize,
    /// How many of them have an empty true mask: they are left out of the means (nothing to score).
    pub empty_views: usize,
    /// The network's metrics.
    #[serde(flatten)]
    pub model: Metrics,
    /// The baselines on the same views.
    pub baselines: Baselines,
}

/// `report.json`: means over objects of the per-object means.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    /// The network's metrics (`depth_l1`, `mask_iou`).
    #[serde(flatten)]
    pub model: Metrics,
    /// Objects evaluated.
    pub objects: usize,
    /// Target views with an empty true mask, all objects together, left out of the means.
    pub empty_views: usize,
    /// Reference views per object.
    pub ref_views: usize,
    /// The baselines.
    pub baselines: Baselines,
    /// One entry per object.
    pub per_object: Vec<ObjectReport>,
    /// The weights evaluated.
    pub checkpoint: String,
    /// The shard folder (or shard).
    pub data: String,
    /// The shards of the folder that could not be read (truncated, a bad index, ...) and were skipped.
    pub skipped_shards: Vec<SkippedShard>,
    /// Crop side S of the model.
    pub image_size: usize,
}

impl Report {
    /// The report of these objects (means of their means) of the shards in `data` (`skipped` could not be read).
    pub fn new(
        per_object: Vec<ObjectReport>,
        ref_views: usize,
        checkpoint: &Path,
        data: &Path,
        skipped: &[SkippedShard],
        size: usize,
    ) -> Report {
        let mean = |f: fn(&ObjectReport) -> Metrics| Metrics::mean(&per_object.iter().map(f).collect::<Vec<_>>());
        Report {
            model: mean(|o| o.model),
            objects: per_object.len(),
            empty_views: per_object.iter().map(|o| o.empty_views).sum(),
            ref_views,
            baselines: Baselines {
                sphere: mean(|o| o.baselines.sphere),
                nearest_view: mean(|o| o.baselines.nearest_view),
            },
            checkpoint: checkpoint.display().to_string(),
            data: data.display().to_string(),
            skipped_shards: skipped.to_vec(),
            image_size: size,
            per_object,
        }
    }

    /// Writes `report.json` into `dir` atomically.
    pub fn write(&self, dir: &Path) -> Result<(), EvalError> {
        let path = dir.join("report.json");
        let json = serde_json::to_vec_pretty(self).expect("the report serialises");
        write_atomic(&path, &json).map_err(|source| EvalError::Io { path, source })
    }
}

/// One row of `predictions.png`: a target view with every method's depth and mask.
#[derive(Clone, Debug)]
pub struct GridRow {
    /// `[3, S, S]` colour in [0, 1] of the nearest reference view.
    pub reference: Planar,
    /// Object-centre depth t_z of the target view.
    pub t_z: f32,
    /// Object diameter.
    pub diameter: f32,
    /// Ground truth.
    pub truth: DepthMask,
    /// The network.
    pub predicted: DepthMask,
    /// The sphere baseline.
    pub sphere: DepthMask,
    /// The nearest-view baseline.
    pub nearest_view: DepthMask,
}

/// Gap between cells, pixels.
const GAP: u32 = 2;
/// The columns' names, left to right.
const COLUMNS: [&str; 7] = [
    "reference\ncolour",
    "true\ndepth",
    "predicted\ndepth",
    "sphere\ndepth",
    "nearest view\ndepth",
    "true\nmask",
    "predicted\nmask",
];

/// The grid of `rows` (cells of side `size`) under its header row (`with_header` enlarges small cells).
pub fn predictions_grid(rows: &[GridRow], size: usize) -> RgbImage {
    let s = size as u32;
    let height = (rows.len().max(1) as u32) * (s + GAP) - GAP;
    let mut img = RgbImage::from_pixel(COLUMNS.len() as u32 * (s + GAP) - GAP, height, Rgb([255, 255, 255]));
    for (r, row) in rows.iter().enumerate() {
        let depth = |m: &DepthMask| {
            let near = row.t_z - 0.5 * row.diameter;
            let shade = |i: usize| 1.0 - 0.8 * ((m.depth[i] - near) / row.diameter).clamp(0.0, 1.0);
            (0..m.mask.len()).map(|i| if m.mask[i] { [shade(i); 3] } else { [0.0; 3] }).collect::<Vec<_>>()
        };
        let mask = |m: &DepthMask| m.mask.iter().map(|&b| [f32::from(u8::from(b)); 3]).collect::<Vec<_>>();
        let area = size * size;
        let color: Vec<[f32; 3]> =
            (0..area).map(|i| std::array::from_fn(|c| row.reference.data[c * area + i])).collect();
        let cells = [
            color,
            depth(&row.truth),
            depth(&row.predicted),
            depth(&row.sphere),
            depth(&row.nearest_view),
            mask(&row.truth),
            mask(&row.predicted),
        ];
        for (c, cell) in cells.iter().enumerate() {
            let (x0, y0) = (c as u32 * (s + GAP), r as u32 * (s + GAP));
            for (i, rgb) in cell.iter().enumerate() {
                let px = Rgb(rgb.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8));
                img.put_pixel(x0 + i as u32 % s, y0 + i as u32 / s, px);
            }
        }
    }
    with_header(&img, &COLUMNS, s, GAP)
}

/// Writes `image` as a PNG to `path` atomically.
pub fn write_png(image: &RgbImage, path: &Path) -> Result<(), EvalError> {
    let mut bytes = Vec::new();
    image
        .write_to(&mut Cursor::new(&mut bytes), ImageFormat::Png)
        .map_err(|e| EvalError::Io { path: path.into(), source: std::io::Error::other(e) })?;
    write_atomic(path, &bytes).map_err(|source| EvalError::Io { path: path.into(), source })
}

#[cfg(test)]
mod tests {
    use latentfusion_core::figure::dark_pixels;

    use super::*;

    fn object(key: &str, model: f64, sphere: f64) -> ObjectReport {
        let m = |v: f64| Metrics { depth_l1: v, mask_iou: 1.0 - v };
        ObjectReport {
            key: key.into(),
            shard: "s.tar".into(),
            diameter: 0.7,
            reference_views: vec![0, 3],
            target_views: 4,
            empty_views: 1,
            model: m(model),
            baselines: Baselines { sphere: m(sphere), nearest_view: m(0.5) },
        }
    }

    #[test]
    fn report_json_has_the_documented_keys_and_means() {
        let skipped = [SkippedShard { path: "d/shard-000001.tar".into(), reason: "truncated".into() }];
        let report = Report::new(
            vec![object("a", 0.1, 0.2), object("b", 0.3, 0.4)],
            2,
            Path::new("run"),
            Path::new("d"),
            &skipped,
            32,
        );
        let json = serde_json::to_value(&report).unwrap();
        assert!((json["depth_l1"].as_f64().unwrap() - 0.2).abs() < 1e-12);
        assert!((json["mask_iou"].as_f64().unwrap() - 0.8).abs() < 1e-12);
        assert_eq!((json["objects"].as_u64(), json["ref_views"].as_u64()), (Some(2), Some(2)));
        assert_eq!((json["empty_views"].as_u64(), json["per_object"][0]["empty_views"].as_u64()), (Some(2), Some(1)));
        assert!((json["baselines"]["sphere"]["depth_l1"].as_f64().unwrap() - 0.3).abs() < 1e-12);
        assert!((json["baselines"]["nearest_view"]["mask_iou"].as_f64().unwrap() - 0.5).abs() < 1e-12);
        assert_eq!(json["per_object"][1]["key"], "b");
        assert_eq!(json["skipped_shards"][0]["path"], "d/shard-000001.tar");
        assert_eq!(json["skipped_shards"][0]["reason"], "truncated");
        assert!((json["per_object"][1]["depth_l1"].as_f64().unwrap() - 0.3).abs() < 1e-12);
    }

    #[test]
    fn grid_cells_show_depth_near_bright_and_masks() {
        let s = 2;
        let near = DepthMask { depth: vec![1.5, 2.5, 0.0, 0.0], mask: vec![true, true, false, false] };
        let reference = Planar {
            channels: 3,
            width: 2,
            height: 2,
            data: vec![1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        };
        let row = GridRow {
            reference,
            t_z: 2.0,
            diameter: 1.0,
            truth: near.clone(),
            predicted: DepthMask::empty(4),
            sphere: near.clone(),
            nearest_view: near,
        };
        let img = predictions_grid(&[row], s);
        // 2 px cells are enlarged 32 times (to 64 px) under the header row.
        let k = 32;
        assert_eq!(img.width(), k * (7 * 4 - 2));
        let header = img.height() - k * 2;
        let at = |x: u32, y: u32| img.get_pixel(k * x + k / 2, header + k * y + k / 2);
        assert_eq!(at(0, 0), &Rgb([255, 0, 0]), "reference colour, pixel 0 red");
        assert_eq!(at(1, 0), &Rgb([0, 255, 0]), "reference colour, pixel 1 green");
        assert_eq!(at(4, 0), &Rgb([255, 255, 255]), "true depth at the near plane is white");
        assert_eq!(at(5, 0), &Rgb([51, 51, 51]), "the far plane is dark grey");
        assert_eq!(at(4, 1), &Rgb([0, 0, 0]), "background is black");
        assert_eq!(at(8, 0), &Rgb([0, 0, 0]), "empty prediction");
        assert_eq!(at(20, 0), &Rgb([255, 255, 255]), "true mask");
        assert_eq!(at(24, 0), &Rgb([0, 0, 0]), "predicted mask empty");
        for c in 0..7 {
            let dark = dark_pixels(&img, c * 4 * k..(c * 4 + 2) * k, 0..header);
            assert!(dark > 20, "column {c} is named in the header");
        }
    }
}
