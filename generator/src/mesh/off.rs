//! ModelNet's Object File Format (OFF) reader: the standard header, ModelNet's malformed first line
//! with the counts glued to the keyword (`OFF1046 900 0`), `#` comments, blank lines and n-gon faces
//! (fan-triangulated). Errors name the line.

use std::path::Path;
use std::str::FromStr;

use glam::Vec3;

use super::{MeshError, TriMesh, check_indices};

/// Loads an OFF file. Not validated: [`super::load_mesh`] validates.
pub fn load_off(path: &Path) -> Result<TriMesh, MeshError> {
    let text = std::fs::read_to_string(path).map_err(|source| MeshError::Io { path: path.to_owned(), source })?;
    parse_off(&text).map_err(|reason| MeshError::Malformed { path: path.to_owned(), reason })
}

/// Appends the fan triangulation of polygon `poly` (first vertex shared) to `out`.
pub(super) fn fan(poly: &[u32], out: &mut Vec<[u32; 3]>) {
    out.extend(poly.windows(2).skip(1).map(|w| [poly[0], w[0], w[1]]));
}

/// Parses OFF text; the error names the line.
fn parse_off(text: &str) -> Result<TriMesh, String> {
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.split('#').next().unwrap_or_default().trim()))
        .filter(|(_, l)| !l.is_empty());
    let last = text.lines().count();
    let eof = |what: String| format!("line {last}: file ends {what}");
    let (n, first) = lines.next().ok_or("no OFF header (file is empty)")?;
    let rest =
        first.strip_prefix("OFF").ok_or_else(|| format!("line {n}: expected the OFF header, found {first:?}"))?;
    let (n, counts) = if rest.trim().is_empty() {
        lines.next().ok_or_else(|| eof("before the counts line".into()))?
    } else {
        (n, rest)
    };
    let counts: Vec<usize> = numbers(counts, n, "count", 2)?;
    let (nv, nf) = (counts[0], counts[1]);
    // Counts come from the file: cap the reservation by what the text could hold.
    let mut positions = Vec::with_capacity(nv.min(text.len() / 6));
    for k in 0..nv {
        let (n, line) = lines.next().ok_or_else(|| eof(format!("after {k} of {nv} vertices")))?;
        let c: Vec<f32> = numbers(line, n, "vertex coordinate", 3)?;
        positions.push(Vec3::new(c[0], c[1], c[2]));
    }
    let mut triangles = Vec::with_capacity(nf.min(text.len() / 6));
    for k in 0..nf {
        let (n, line) = lines.next().ok_or_else(|| eof(format!("after {k} of {nf} faces")))?;
        fan(&face(line, n, nv)?, &mut triangles);
    }
    Ok(TriMesh { positions, triangles, ..Default::default() })
}

/// One face line `k i0 … ik-1 [colour…]`: its vertex indices, each checked against `nv`.
fn face(line: &str, n: usize, nv: usize) -> Result<Vec<u32>, String> {
    let arity: Vec<usize> = numbers(line, n, "face vertex count", 1)?;
    let k = arity[0];
    if k < 3 {
        return Err(format!("line {n}: face with {k} vertices (need at least 3)"));
    }
    let idx: Vec<u32> = numbers(line, n, "face vertex index", k.saturating_add(1))?;
    check_indices(&idx[1..], nv).map_err(|e| format!("line {n}: face {e}"))?;
    Ok(idx[1..].to_vec())
}

/// The first `count` whitespace-separated numbers of `line` (line number `n`, naming `what`).
fn numbers<T: FromStr>(line: &str, n: usize, what: &str, count: usize) -> Result<Vec<T>, String> {
    let v: Vec<T> = line
        .split_whitespace()
        .take(count)
        .map(|t| t.parse().map_err(|_| format!("line {n}: bad {what} {t:?}")))
        .collect::<Result<_, _>>()?;
    if v.len() < count {
        return Err(format!("line {n}: expected {count} numbers ({what}), found {}", v.len()));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::super::load_mesh;
    use super::*;

    /// Unit cube as 6 quads, with a comment, blank lines and a colour after one face.
    const BODY: &str = "# cube\n\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n0 0 1\n1 0 1\n1 1 1\n0 1 1  # top\n\
        4 0 3 2 1\n4 4 5 6 7 255 0 0\n4 0 1 5 4\n4 3 7 6 2\n4 0 4 7 3\n4 1 2 6 5\n";

    fn load(name: &str, text: &str) -> Result<TriMesh, MeshError> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        load_mesh(&path)
    }

    fn assert_cube(m: &TriMesh) {
        assert_eq!((m.positions.len(), m.triangles.len()), (8, 12));
        let corners = |t: usize| m.triangles[t].map(|i| m.positions[i as usize]);
        let (x, y) = (Vec3::X, Vec3::Y);
        assert_eq!(corners(0), [Vec3::ZERO, y, x + y]);
        assert_eq!(corners(1), [Vec3::ZERO, x + y, x]);
        assert_eq!(corners(3), [Vec3::Z, x + y + Vec3::Z, y + Vec3::Z]);
        let b = m.bounds();
        assert_eq!((b.min, b.max), (Vec3::ZERO, Vec3::ONE));
    }

    #[test]
    fn standard_header_with_quads_and_comments() {
        assert_cube(&load("cube.off", &format!("OFF\n8 6 12\n{BODY}")).unwrap());
    }

    #[test]
    fn modelnet_glued_counts_header() {
        assert_cube(&load("cube.off", &format!("OFF8 6 0\n{BODY}")).unwrap());
    }

    #[test]
    fn fan_triangulates_a_pentagon() {
        let mut t = Vec::new();
        fan(&[7, 1, 2, 3, 4], &mut t);
        assert_eq!(t, vec![[7, 1, 2], [7, 2, 3], [7, 3, 4]]);
    }

    #[test]
    fn wrong_vertex_counts_name_the_line() {
        let e = load("cube.off", &format!("OFF\n9 6 0\n{BODY}")).unwrap_err().to_string();
        assert!(e.contains("cube.off") && e.contains("line 18: file ends after 5 of 6 faces"), "{e}");
        let e = load("cube.off", &format!("OFF\n7 6 0\n{BODY}")).unwrap_err().to_string();
        assert!(e.contains("line 12: face with 0 vertices"), "{e}");
    }

    #[test]
    fn face_count_too_large_says_where_the_file_ends() {
        let e = load("cube.off", &format!("OFF\n8 7 0\n{BODY}")).unwrap_err().to_string();
        assert!(e.contains("line 18: file ends after 6 of 7 faces"), "{e}");
    }

    #[test]
    fn bad_counts_and_indices_name_their_line() {
        let e = load("a.off", "OFF\n8 x 0\n").unwrap_err().to_string();
        assert!(e.contains("a.off") && e.contains("line 2: bad count \"x\""), "{e}");
        let e = load("b.off", "OFF 3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n").unwrap_err().to_string();
        assert!(e.contains("line 5: face vertex index 3 out of range (3 vertices)"), "{e}");
        let e = load("c.off", "PLY\n").unwrap_err().to_string();
        assert!(e.contains("line 1: expected the OFF header"), "{e}");
        let e = load("d.off", "OFF 3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n").unwrap_err().to_string();
        assert!(e.contains("line 5: face with 2 vertices"), "{e}");
    }

    #[test]
    fn a_face_vertex_count_of_usize_max_is_malformed() {
        // The face's count + 1 overflowed (a panic in debug builds).
        let e = load("big.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n18446744073709551615 0 1 2\n").unwrap_err();
        assert!(e.to_string().contains("big.off") && e.to_string().contains("line 6: bad face vertex index"), "{e}");
    }
}
