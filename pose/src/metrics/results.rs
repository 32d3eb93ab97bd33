//! The BOP results CSV (bop_toolkit `inout.load_bop_results` / `save_bop_results`): the header
//! `scene_id,im_id,obj_id,score,R,t,time`, R as 9 space-separated values row-major, t in mm, time in s.

use std::collections::BTreeSet;
use std::path::Path;
use std::str::FromStr;

use glam::DMat3;
use latentfusion_core::Rigid;
use latentfusion_core::fsutil::write_atomic;

/// How far RᵀR of a result's R may be from I, per entry (core's camera.json check uses the same).
pub const ROTATION_TOLERANCE: f64 = 1e-3;

/// The header line of a BOP results file.
pub const HEADER: [&str; 7] = ["scene_id", "im_id", "obj_id", "score", "R", "t", "time"];

/// One pose estimate of a BOP results file.
#[derive(Clone, Debug, PartialEq)]
pub struct BopResult {
    /// Scene id.
    pub scene_id: u32,
    /// Image id within the scene.
    pub im_id: u32,
    /// Object id.
    pub obj_id: u32,
    /// Confidence; higher is better.
    pub score: f64,
    /// Model-to-camera rotation, row-major.
    pub rotation: [f64; 9],
    /// Model-to-camera translation, mm.
    pub translation: [f64; 3],
    /// Seconds spent on the whole image (the same on every row of one image; −1 if unknown).
    pub time: f64,
}

impl BopResult {
    /// A result from a pose in metres (t is stored in mm).
    pub fn from_pose_m(scene_id: u32, im_id: u32, obj_id: u32, score: f64, pose: &Rigid, time: f64) -> BopResult {
        let rotation = pose.rotation_rows().concat();
        BopResult {
            scene_id,
            im_id,
            obj_id,
            score,
            rotation: std::array::from_fn(|i| f64::from(rotation[i])),
            translation: pose.translation.as_dvec3().to_array().map(|v| v * 1000.0),
            time,
        }
    }

    /// The pose with t in metres (f32).
    pub fn pose_m(&self) -> Rigid {
        let r = self.rotation.map(|v| v as f32);
        let t = self.translation.map(|v| (v / 1000.0) as f32);
        Rigid::from_rows([[r[0], r[1], r[2]], [r[3], r[4], r[5]], [r[6], r[7], r[8]]], t)
    }
}

/// Errors of BOP results files; each names the file, and the line and field where it can.
#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    /// The file could not be read or written.
    #[error("BOP results {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The CSV itself is malformed (or could not be written).
    #[error("BOP results {path}: line {line}: {source}")]
    Csv {
        /// The file.
        path: String,
        /// 1-based line (0 if unknown).
        line: u64,
        /// Parser error.
        source: csv::Error,
    },
    /// A line is well-formed CSV but a field is wrong.
    #[error("BOP results {path}: line {line}: field `{field}`: {reason}")]
    Field {
        /// The file.
        path: String,
        /// 1-based line.
        line: u64,
        /// The column (`header` or `columns` for the shape of a line).
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
}

/// Reads a BOP results CSV: each result with its 1-based line number. Every `R` must be a rotation
/// matrix (RᵀR = I within [`ROTATION_TOLERANCE`] and det R > 0, like camera.json's check in core).
pub fn read_results(path: &Path) -> Result<Vec<(u64, BopResult)>, ResultsError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| ResultsError::Io { path: name.clone(), source })?;
    let mut reader =
        csv::ReaderBuilder::new().has_headers(false).flexible(true).trim(csv::Trim::All).from_reader(bytes.as_slice());
    let mut records = reader.records();
    let field_error = |line, field, reason| ResultsError::Field { path: name.clone(), line, field, reason };
    let csv_error = |source: csv::Error| ResultsError::Csv {
        path: name.clone(),
        line: source.position().map_or(0, |p| p.line()),
        source,
    };
    let header = records.next().transpose().map_err(csv_error)?;
    if header.as_ref().is_none_or(|h| h.iter().ne(HEADER)) {
        let found = header.map(|h| h.iter().collect::<Vec<_>>().join(",")).unwrap_or_default();
        return Err(field_error(1, "header", format!("expected `{}`, found `{found}`", HEADER.join(","))));
    }
    records
        .map(|record| {
            let record = record.map_err(csv_error)?;
            let line = record.position().map_or(0, |p| p.line());
            Ok((line, parse_record(&record).map_err(|(field, reason)| field_error(line, field, reason))?))
        })
        .collect()
}

/// One data line; the error is (field, reason).
fn parse_record(record: &csv::StringRecord) -> Result<BopResult, (&'static str, String)> {
    if record.len() != HEADER.len() {
        return Err(("columns", format!("expected {} comma-separated columns, found {}", HEADER.len(), record.len())));
    }
    Ok(BopResult {
        scene_id: number(&record[0], HEADER[0])?,
        im_id: number(&record[1], HEADER[1])?,
        obj_id: number(&record[2], HEADER[2])?,
        score: finite(&record[3], HEADER[3])?,
        rotation: rotation(values(&record[4], HEADER[4])?)?,
        translation: values(&record[5], HEADER[5])?,
        time: finite(&record[6], HEADER[6])?,
    })
}

/// `text` parsed as a `T`.
fn number<T: FromStr>(text: &str, field: &'static str) -> Result<T, (&'static str, String)>
where
    T::Err: std::fmt::Display,
{
    text.parse().map_err(|e| (field, format!("`{text}`: {e}")))
}

/// `text` as a finite f64.
fn finite(text: &str, field: &'static str) -> Result<f64, (&'static str, String)> {
    let v: f64 = number(text, field)?;
    if v.is_finite() { Ok(v) } else { Err((field, format!("`{text}` is not finite"))) }
}

/// `r`, row-major, if it is a rotation matrix.
fn rotation(r: [f64; 9]) -> Result<[f64; 9], (&'static str, String)> {
    let m = DMat3::from_cols_array(&r).transpose(); // the columns of the array are R's rows
    if !(m.transpose() * m).abs_diff_eq(DMat3::IDENTITY, ROTATION_TOLERANCE) || m.determinant() <= 0.0 {
        let reason = format!("{r:?} is not a rotation matrix (RᵀR = I within {ROTATION_TOLERANCE}, det R = 1)");
        return Err((HEADER[4], reason));
    }
    Ok(r)
}

/// Checks that every result names an object and a scene of the dataset: other rows would be left
/// out of the scores without a word. `rows` are [`read_results`]'s, `path` names the file.
pub fn check_known_ids(
    path: &Path,
    rows: &[(u64, BopResult)],
    objects: &BTreeSet<u32>,
    scenes: &BTreeSet<u32>,
) -> Result<(), ResultsError> {
    let unknown = |line, field, what: &str, id| ResultsError::Field {
        path: path.display().to_string(),
        line,
        field,
        reason: format!("{what} {id} is not in the dataset"),
    };
    for &(line, ref r) in rows {
        if !objects.contains(&r.obj_id) {
            return Err(unknown(line, HEADER[2], "object", r.obj_id));
        }
        if !scenes.contains(&r.scene_id) {
            return Err(unknown(line, HEADER[0], "scene", r.scene_id));
        }
    }
    Ok(())
}

/// Exactly `N` space-separated finite values.
fn values<const N: usize>(text: &str, field: &'static str) -> Result<[f64; N], (&'static str, String)> {
    let parsed = text.split_whitespace().map(|v| finite(v, field)).collect::<Result<Vec<_>, _>>()?;
    let count = parsed.len();
    parsed.try_into().map_err(|_| (field, format!("expected {N} space-separated values, found {count}")))
}

/// Writes a BOP results CSV atomically (shortest round-trip float text, no quoting).
pub fn write_results(path: &Path, results: &[BopResult]) -> Result<(), ResultsError> {
    let name = path.display().to_string();
    let csv_error = |source| ResultsError::Csv { path: name.clone(), line: 0, source };
    let mut writer = csv::WriterBuilder::new().quote_style(csv::QuoteStyle::Never).from_writer(Vec::new());
    writer.write_record(HEADER).map_err(csv_error)?;
    for r in results {
        let joined = |v: &[f64]| v.iter().map(f64::to_string).collect::<Vec<_>>().join(" ");
        let row = [
            r.scene_id.to_string(),
            r.im_id.to_string(),
            r.obj_id.to_string(),
            r.score.to_string(),
            joined(&r.rotation),
            joined(&r.translation),
            r.time.to_string(),
        ];
        writer.write_record(&row).map_err(csv_error)?;
    }
    let bytes = writer.into_inner().map_err(|e| ResultsError::Io { path: name.clone(), source: e.into_error() })?;
    write_atomic(path, &bytes).map_err(|source| ResultsError::Io { path: name, source })
}

#[cfg(test)]
mod tests {
    use super::super::points::fixtures::random_pose;
    use super::*;

    fn sample() -> Vec<BopResult> {
        vec![
            BopResult {
                scene_id: 2,
                im_id: 17,
                obj_id: 5,
                score: 0.875,
                rotation: [
                    1.0 / 3.0,
                    -(8.0f64.sqrt()) / 3.0,
                    0.9e-7,
                    8.0f64.sqrt() / 3.0,
                    1.0 / 3.0,
                    0.0,
                    0.0,
                    0.0,
                    1.0,
                ],
                translation: [-12.25, 3.0e-3, 812.123456789],
                time: 1.5,
            },
            BopResult {
                scene_id: 2,
                im_id: 17,
                obj_id: 9,
                time: 1.5,
                ..BopResult::from_pose_m(0, 0, 0, 1.0, &random_pose(31, 0), 0.0)
            },
        ]
    }

    #[test]
    fn round_trip_is_exact() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("results/lf_lmo-test.csv");
        write_results(&path, &sample()).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.starts_with(
                "scene_id,im_id,obj_id,score,R,t,time\n2,17,5,0.875,0.3333333333333333 -0.9428090415820635 "
            ),
            "{text}"
        );
        let read: Vec<_> = read_results(&path).unwrap().into_iter().map(|(_, r)| r).collect();
        assert_eq!(read, sample());
        assert_eq!(read_results(&path).unwrap().iter().map(|(line, _)| *line).collect::<Vec<_>>(), [2, 3]);
    }

    #[test]
    fn pose_in_metres_round_trips_through_mm() {
        let pose = random_pose(31, 1);
        let back = BopResult::from_pose_m(1, 2, 3, 0.5, &pose, -1.0).pose_m();
        assert!(back.rotation.abs_diff_eq(pose.rotation, 1e-7));
        assert!(back.translation.abs_diff_eq(pose.translation, 1e-7));
        assert!(
            (BopResult::from_pose_m(1, 2, 3, 0.5, &pose, -1.0).translation[2] - 1000.0 * f64::from(pose.translation.z))
                .abs()
                < 1e-9
        );
    }

    fn error_of(text: &str) -> String {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.csv");
        std::fs::write(&path, text).unwrap();
        read_results(&path).unwrap_err().to_string()
    }

    #[test]
    fn malformed_lines_name_file_line_and_field() {
        let good = "1,2,3,0.5,1 0 0 0 1 0 0 0 1,0 0 500,0.1\n";
        let header = "scene_id,im_id,obj_id,score,R,t,time\n";
        let e = error_of(&format!("{header}{good}1,2,3,0.5,1 0 0 0 1 0 0 0,0 0 500,0.1\n"));
        assert!(e.contains("bad.csv") && e.contains("line 3") && e.contains("`R`") && e.contains("found 8"), "{e}");
        let e = error_of(&format!("{header}{good}{good}1,x,3,0.5,1 0 0 0 1 0 0 0 1,0 0 500,0.1\n"));
        assert!(e.contains("line 4") && e.contains("`im_id`") && e.contains("`x`"), "{e}");
        let e = error_of(&format!("{header}1,2,3,0.5,1 0 0 0 1 0 0 0 1,0 0 500\n"));
        assert!(e.contains("line 2") && e.contains("`columns`"), "{e}");
        let e = error_of(&format!("{header}1,2,3,NaN,1 0 0 0 1 0 0 0 1,0 0 500,0.1\n"));
        assert!(e.contains("`score`") && e.contains("not finite"), "{e}");
        // 5·I is not a rotation (it was scored as a perfect pose), nor is a reflection.
        let e = error_of(&format!("{header}{good}1,2,3,0.5,5 0 0 0 5 0 0 0 5,0 0 500,0.1\n"));
        assert!(e.contains("line 3") && e.contains("`R`") && e.contains("rotation"), "{e}");
        let e = error_of(&format!("{header}1,2,3,0.5,-1 0 0 0 1 0 0 0 1,0 0 500,0.1\n"));
        assert!(e.contains("line 2") && e.contains("`R`") && e.contains("rotation"), "{e}");
        let e = error_of(&format!("scene_id,im_id,obj_id,R,t,time\n{good}"));
        assert!(e.contains("line 1") && e.contains("`header`"), "{e}");
        assert!(error_of("").contains("`header`"));
        let missing = read_results(Path::new("/nonexistent/r.csv")).unwrap_err().to_string();
        assert!(missing.contains("/nonexistent/r.csv"), "{missing}");
    }
}
