//! Per-frame errors and the per-object report in the paper's units: LatentFusion's MOPED AUCs (ADD and
//! ADD-S over 0–10 cm, Proj.2D over 0–40 px, 1000-point grid), the exact AUCs, ADD(-S) < 0.1·d,
//! Proj.2D < 5 px, (5°, 5 cm) and the BOP'19 AR_MSSD / AR_MSPD.

use std::collections::BTreeMap;

use glam::DVec3;
use latentfusion_core::{Intrinsics, Rigid};
use serde::{Deserialize, Serialize};

use super::auc::{auc_exact, auc_lf, recall};
use super::bop::{mspd, mspd_ar, mssd, mssd_ar};
use super::points::{add, add_zflip, adds, proj2d, rotation_error_deg, translation_error};
use super::symmetry::SymmetryTransform;

/// The AUC range of ADD and ADD-S, metres.
pub const ADD_AUC_MAX_M: f64 = 0.1;
/// The AUC range of Proj.2D, pixels.
pub const PROJ2D_AUC_MAX_PX: f64 = 40.0;

/// What the errors of one object need, in metres: its evaluation points, diameter and symmetry set.
#[derive(Clone, Copy, Debug)]
pub struct EvalObject<'a> {
    /// The object's name or id in the report.
    pub obj_id: &'a str,
    /// Evaluation points in the object frame, metres.
    pub points: &'a [DVec3],
    /// Object diameter, metres.
    pub diameter_m: f64,
    /// Symmetry set S with translations in metres (`symmetry_transforms`; the identity alone if none).
    pub symmetries: &'a [SymmetryTransform],
}

/// All errors of one frame (metres, pixels, degrees). A miss's errors are infinite; JSON has no
/// infinity, so frames.json writes them as `null`, which reads back as +∞.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameErrors {
    /// The object.
    pub obj_id: String,
    /// ADD, m.
    #[serde(deserialize_with = "null_is_infinite")]
    pub add_m: f64,
    /// ADD-S (closest point), m.
    #[serde(deserialize_with = "null_is_infinite")]
    pub adds_m: f64,
    /// LatentFusion's z-flip ADD (min over the GT and the GT turned 180° about object z), m.
    #[serde(deserialize_with = "null_is_infinite")]
    pub add_zflip_m: f64,
    /// Proj.2D, px.
    #[serde(deserialize_with = "null_is_infinite")]
    pub proj2d_px: f64,
    /// Rotation error, degrees.
    #[serde(deserialize_with = "null_is_infinite")]
    pub rot_deg: f64,
    /// Translation error, m.
    #[serde(deserialize_with = "null_is_infinite")]
    pub trans_m: f64,
    /// MSSD, m.
    #[serde(deserialize_with = "null_is_infinite")]
    pub mssd_m: f64,
    /// MSPD, px, scaled to a 640 px wide image.
    #[serde(deserialize_with = "null_is_infinite")]
    pub mspd_px: f64,
    /// Object diameter, m.
    pub diameter_m: f64,
}

/// An error that is `null` in JSON (written for ±∞ and NaN) is infinite: the frame missed.
fn null_is_infinite<'de, D: serde::Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    Option::<f64>::deserialize(deserializer).map(|value| value.unwrap_or(f64::INFINITY))
}

impl FrameErrors {
    /// Every error of the estimate `est` against `gt` (both x_c = R x + t in metres) seen with the
    /// full-frame camera `k`, whose width scales MSPD.
    pub fn new(object: &EvalObject, k: &Intrinsics, gt: &Rigid, est: &Rigid) -> FrameErrors {
        let points = object.points;
        FrameErrors {
            obj_id: object.obj_id.to_owned(),
            add_m: add(points, gt, est),
            adds_m: adds(points, gt, est),
            add_zflip_m: add_zflip(points, gt, est),
            proj2d_px: proj2d(points, k, gt, est),
            rot_deg: rotation_error_deg(gt, est),
            trans_m: translation_error(gt, est),
            mssd_m: mssd(points, gt, est, object.symmetries),
            mspd_px: mspd(points, k, gt, est, object.symmetries, k.width),
            diameter_m: object.diameter_m,
        }
    }

    /// A target without an estimate: every error infinite, so it fails every threshold.
    pub fn miss(object: &EvalObject) -> FrameErrors {
        let inf = f64::INFINITY;
        FrameErrors {
            obj_id: object.obj_id.to_owned(),
            add_m: inf,
            adds_m: inf,
            add_zflip_m: inf,
            proj2d_px: inf,
            rot_deg: inf,
            trans_m: inf,
            mssd_m: inf,
            mspd_px: inf,
            diameter_m: object.diameter_m,
        }
    }
}

/// The metrics of one object (or their mean over objects), percent unless noted.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricsBlock {
    /// AUC of ADD over [0, 0.1 m], LatentFusion's 1000-point grid.
    pub add_auc: f64,
    /// AUC of ADD-S over [0, 0.1 m], LatentFusion's 1000-point grid.
    pub adds_auc: f64,
    /// AUC of Proj.2D over [0, 40 px], LatentFusion's 1000-point grid.
    pub proj2d_auc: f64,
    /// Exact AUC of ADD over [0, 0.1 m].
    pub add_auc_exact: f64,
    /// Exact AUC of ADD-S over [0, 0.1 m].
    pub adds_auc_exact: f64,
    /// Frames with ADD < 0.1·diameter.
    #[serde(rename = "add_recall_0.1d")]
    pub add_recall_01d: f64,
    /// Frames with ADD-S < 0.1·diameter.
    #[serde(rename = "adds_recall_0.1d")]
    pub adds_recall_01d: f64,
    /// Frames with LatentFusion's z-flip ADD < 0.1·diameter (its LINEMOD column for eggbox and glue).
    #[serde(rename = "add_zflip_recall_0.1d")]
    pub add_zflip_recall_01d: f64,
    /// Frames with Proj.2D < 5 px.
    pub proj2d_recall_5px: f64,
    /// Frames with rotation error < 5° and translation error < 5 cm.
    pub rete_5deg_5cm: f64,
    /// BOP'19 AR_MSSD (one estimate per frame).
    pub mssd_ar: f64,
    /// BOP'19 AR_MSPD (one estimate per frame).
    pub mspd_ar: f64,
    /// Number of frames.
    pub frames: usize,
}

impl MetricsBlock {
    /// The metrics of one object's frames.
    fn of_frames(frames: &[&FrameErrors]) -> MetricsBlock {
        let column = |f: fn(&FrameErrors) -> f64| frames.iter().map(|e| f(e)).collect::<Vec<f64>>();
        let add = column(|e| e.add_m);
        let adds = column(|e| e.adds_m);
        let proj = column(|e| e.proj2d_px);
        // 0 where (5°, 5 cm) holds, so that `recall(_, 0.5)` counts those frames.
        let rete = column(|e| if e.rot_deg < 5.0 && e.trans_m < 0.05 { 0.0 } else { 1.0 });
        MetricsBlock {
            add_auc: auc_lf(&add, ADD_AUC_MAX_M),
            adds_auc: auc_lf(&adds, ADD_AUC_MAX_M),
            proj2d_auc: auc_lf(&proj, PROJ2D_AUC_MAX_PX),
            add_auc_exact: auc_exact(&add, ADD_AUC_MAX_M),
            adds_auc_exact: auc_exact(&adds, ADD_AUC_MAX_M),
            add_recall_01d: recall(&column(|e| e.add_m / e.diameter_m), 0.1),
            adds_recall_01d: recall(&column(|e| e.adds_m / e.diameter_m), 0.1),
            add_zflip_recall_01d: recall(&column(|e| e.add_zflip_m / e.diameter_m), 0.1),
            proj2d_recall_5px: recall(&proj, 5.0),
            rete_5deg_5cm: recall(&rete, 0.5),
            mssd_ar: mssd_ar(&column(|e| e.mssd_m / e.diameter_m)),
            mspd_ar: mspd_ar(&column(|e| e.mspd_px)),
            frames: frames.len(),
        }
    }

    /// Each metric averaged over `blocks` (0 if there are none); `frames` is their total.
    fn mean(blocks: &[&MetricsBlock]) -> MetricsBlock {
        let n = blocks.len().max(1) as f64;
        macro_rules! averaged {
            ($($field:ident),*) => {
                MetricsBlock {
                    $($field: blocks.iter().fold(0.0, |sum, b| sum + b.$field) / n,)*
                    frames: blocks.iter().map(|b| b.frames).sum(),
                }
            };
        }
        averaged!(
            add_auc,
            adds_auc,
            proj2d_auc,
            add_auc_exact,
            adds_auc_exact,
            add_recall_01d,
            adds_recall_01d,
            add_zflip_recall_01d,
            proj2d_recall_5px,
            rete_5deg_5cm,
            mssd_ar,
            mspd_ar
        )
    }
}

/// The report: one block per object and their mean.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricsReport {
    /// Per-object metrics, by object id.
    pub objects: BTreeMap<String, MetricsBlock>,
    /// The mean over objects of each metric (every object weighs the same); `frames` is the total.
    pub mean: MetricsBlock,
}

/// Groups the frames by object and computes every block.
pub fn summarize(frames: &[FrameErrors]) -> MetricsReport {
    let mut by_object: BTreeMap<&str, Vec<&FrameErrors>> = BTreeMap::new();
    for f in frames {
        by_object.entry(&f.obj_id).or_default().push(f);
    }
    let objects: BTreeMap<String, MetricsBlock> =
        by_object.into_iter().map(|(id, fs)| (id.to_owned(), MetricsBlock::of_frames(&fs))).collect();
    let mean = MetricsBlock::mean(&objects.values().collect::<Vec<_>>());
    MetricsReport { objects, mean }
}

#[cfg(test)]
mod tests {
    use super::super::points::fixtures::*;
    use super::super::symmetry::symmetry_transforms;
    use super::*;
    use glam::{Mat3, Vec3};

    #[test]
    fn a_miss_round_trips_through_json_as_infinite_errors() {
        let (points, symmetries) = ([DVec3::ZERO, DVec3::X], symmetry_transforms(&[], &[]));
        let object = EvalObject { obj_id: "obj_01", points: &points, diameter_m: 1.0, symmetries: &symmetries };
        let miss = FrameErrors::miss(&object);
        let text = serde_json::to_string(&miss).expect("serialises");
        assert!(text.contains("\"add_m\":null"), "{text}");
        assert_eq!(serde_json::from_str::<FrameErrors>(&text).expect("reads back"), miss);
        let hit = frame("obj_01", 0.01, 2.0, 3.0, 0.02);
        assert_eq!(serde_json::from_str::<FrameErrors>(&serde_json::to_string(&hit).unwrap()).unwrap(), hit);
    }

    /// A frame with every error given by hand.
    fn frame(obj_id: &str, add_m: f64, proj2d_px: f64, rot_deg: f64, trans_m: f64) -> FrameErrors {
        FrameErrors {
            obj_id: obj_id.to_owned(),
            add_m,
            adds_m: add_m / 2.0,
            add_zflip_m: add_m,
            proj2d_px,
            rot_deg,
            trans_m,
            mssd_m: 2.0 * add_m + 0.001,
            mspd_px: 2.0 * proj2d_px + 1.0,
            diameter_m: 0.2,
        }
    }

    #[test]
    fn frame_errors_of_a_pure_translation() {
        let points = random_points(41, 100, 0.05);
        let syms = symmetry_transforms(&[], &[]);
        let object = EvalObject { obj_id: "box", points: &points, diameter_m: 0.15, symmetries: &syms };
        let gt = Rigid { rotation: Mat3::IDENTITY, translation: Vec3::new(0.0, 0.0, 0.6) };
        let est = Rigid { translation: Vec3::new(0.03, 0.04, 0.6), ..gt };
        let e = FrameErrors::new(&object, &Intrinsics::ORIGINAL, &gt, &est);
        for v in [e.add_m, e.trans_m, e.mssd_m] {
            assert!((v - 0.05).abs() < 1e-7, "{e:?}");
        }
        assert!(e.adds_m <= e.add_m && e.add_zflip_m <= e.add_m && e.rot_deg < 1e-6);
        assert!(e.mspd_px >= e.proj2d_px && e.proj2d_px > 30.0); // max ≥ mean; ≈ 615·0.05/0.6 px
    }

    #[test]
    fn summary_by_hand() {
        // Object a: ADD 0.01 (< 0.1·0.2 = 0.02) and 0.03; b: one perfect frame.
        let frames =
            [frame("a", 0.01, 4.0, 1.0, 0.01), frame("a", 0.03, 6.0, 6.0, 0.01), frame("b", 0.0, 0.0, 0.0, 0.0)];
        let report = summarize(&frames);
        let a = &report.objects["a"];
        assert_eq!(a.frames, 2);
        assert!((a.add_auc_exact - 100.0 * (0.09 + 0.07) / 0.2).abs() < 1e-9);
        assert!((a.add_auc - a.add_auc_exact).abs() < 0.06);
        assert_eq!(
            (a.add_recall_01d, a.adds_recall_01d, a.proj2d_recall_5px, a.rete_5deg_5cm),
            (50.0, 100.0, 50.0, 50.0)
        );
        // MSSD/d = 0.105 and 0.305 pass 8 and 4 of the 10 thresholds; MSPD 9 and 13 px pass 9 and 8.
        assert!((a.mssd_ar - 60.0).abs() < 1e-9 && (a.mspd_ar - 85.0).abs() < 1e-9);
        let b = &report.objects["b"];
        assert_eq!((b.add_auc, b.proj2d_auc, b.mssd_ar, b.frames), (100.0, 100.0, 100.0, 1));
        assert_eq!(report.mean.frames, 3);
        assert!((report.mean.add_recall_01d - 75.0).abs() < 1e-9);
        assert!((report.mean.mssd_ar - 80.0).abs() < 1e-9);
    }

    /// The published metric keys of a block, besides `frames`.
    const METRIC_KEYS: [&str; 12] = [
        "add_auc",
        "adds_auc",
        "proj2d_auc",
        "add_auc_exact",
        "adds_auc_exact",
        "add_recall_0.1d",
        "adds_recall_0.1d",
        "add_zflip_recall_0.1d",
        "proj2d_recall_5px",
        "rete_5deg_5cm",
        "mssd_ar",
        "mspd_ar",
    ];

    #[test]
    fn json_has_exactly_the_published_keys() {
        let report = summarize(&[frame("obj_000001", 0.01, 1.0, 1.0, 0.01)]);
        let json = serde_json::to_value(&report).unwrap();
        let mut keys: Vec<&str> = json["mean"].as_object().unwrap().keys().map(String::as_str).collect();
        let mut expected = [&METRIC_KEYS[..], &["frames"]].concat();
        keys.sort_unstable();
        expected.sort_unstable();
        assert_eq!(keys, expected);
        assert!(json["objects"]["obj_000001"]["add_recall_0.1d"].is_number());
        let back: MetricsReport = serde_json::from_value(json).unwrap();
        assert_eq!(back, report);
    }

    #[test]
    fn the_mean_averages_each_metric_and_totals_the_frames() {
        // Block `scale`: metric i is scale · (i + 1), so a field averaged from another field shows.
        let block = |scale: f64, frames: usize| -> MetricsBlock {
            let mut map: serde_json::Map<String, serde_json::Value> =
                METRIC_KEYS.iter().enumerate().map(|(i, k)| (k.to_string(), (scale * (i + 1) as f64).into())).collect();
            map.insert("frames".into(), frames.into());
            serde_json::from_value(map.into()).unwrap()
        };
        let mean = serde_json::to_value(MetricsBlock::mean(&[&block(1.0, 2), &block(3.0, 5)])).unwrap();
        for (i, key) in METRIC_KEYS.iter().enumerate() {
            assert_eq!(mean[key].as_f64(), Some(2.0 * (i + 1) as f64), "{key}");
        }
        assert_eq!(mean["frames"].as_u64(), Some(7));
    }

    #[test]
    fn no_frames_give_an_empty_report() {
        let report = summarize(&[]);
        assert!(report.objects.is_empty());
        assert_eq!(report.mean, MetricsBlock::default());
    }
}
