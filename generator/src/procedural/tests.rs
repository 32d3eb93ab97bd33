//! Tests of whole procedural objects (validity, closed outward parts, connectedness, determinism,
//! variety) and the mesh checks the part tests share.

use std::collections::HashMap;

use glam::Vec3;
use latentfusion_core::seed;

use super::grid::weld_key;
use super::*;
use crate::mesh::Aabb;

/// Signed volume by the divergence theorem: positive for a closed outward-wound surface.
pub(super) fn signed_volume(m: &TriMesh) -> f64 {
    let p = |i: u32| m.positions[i as usize].as_dvec3();
    m.triangles.iter().map(|&[a, b, c]| p(a).dot(p(b).cross(p(c))) / 6.0).sum()
}

/// Asserts that, on positions welded by value, every directed edge occurs exactly once and its
/// reverse exactly once: each edge is shared by two consistently wound triangles.
pub(super) fn assert_watertight(m: &TriMesh, what: &str) {
    let id: Vec<[i64; 3]> = m.positions.iter().map(|&p| weld_key(p)).collect();
    let mut edges: HashMap<([i64; 3], [i64; 3]), u32> = HashMap::new();
    for t in &m.triangles {
        for k in 0..3 {
            *edges.entry((id[t[k] as usize], id[t[(k + 1) % 3] as usize])).or_default() += 1;
        }
    }
    for (&(a, b), &n) in &edges {
        let back = edges.get(&(b, a)).copied().unwrap_or(0);
        assert!(n == 1 && back == 1, "{what}: edge {a:?}->{b:?} used {n} times, reverse {back} times");
    }
}

/// The sub-mesh of material slot `slot` (one component).
fn component(m: &TriMesh, slot: u32) -> TriMesh {
    let triangles = m.triangles.iter().zip(&m.slots).filter(|&(_, &s)| s == slot).map(|(t, _)| *t).collect();
    TriMesh { positions: m.positions.clone(), triangles, ..Default::default() }
}

/// Asserts what every procedural mesh must satisfy: nothing dropped by validation, unit normals and
/// UVs on every vertex that agree with the winding (all but 1% of faces), one material per slot.
pub(super) fn assert_well_formed(m: &TriMesh, what: &str) {
    let v = m.clone().validated(what).expect(what);
    assert_eq!(v.triangles.len(), m.triangles.len(), "{what}: validation dropped faces");
    assert_eq!(v.normals.len(), v.positions.len(), "{what}: normals");
    assert_eq!(v.uvs.len(), v.positions.len(), "{what}: uvs");
    assert!(v.normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-4), "{what}: normal not unit");
    let facing = |&[a, b, c]: &[u32; 3]| {
        let [pa, pb, pc] = [a, b, c].map(|i| v.positions[i as usize]);
        (pb - pa).cross(pc - pa).dot(v.normals[a as usize] + v.normals[b as usize] + v.normals[c as usize]) > 0.0
    };
    let against = v.triangles.iter().filter(|t| !facing(t)).count();
    assert!(against * 100 <= v.triangles.len(), "{what}: {against} faces disagree with their vertex normals");
    assert_eq!(m.slots.len(), m.triangles.len());
    assert!(m.slots.iter().all(|&s| (s as usize) < m.materials.len()), "{what}: slot out of range");
}

fn overlap(a: &Aabb, b: &Aabb, tol: f32) -> bool {
    (a.min - tol).cmple(b.max).all() && (b.min - tol).cmple(a.max).all()
}

/// Number of connected groups in the overlap graph of the components' bounding boxes.
fn overlap_groups(m: &TriMesh) -> usize {
    let boxes: Vec<Aabb> = (0..m.materials.len() as u32).map(|s| used_bounds(&component(m, s))).collect();
    let tol = 1e-3 * m.diameter();
    let mut group: Vec<usize> = (0..boxes.len()).collect();
    fn root(g: &mut [usize], i: usize) -> usize {
        if g[i] == i { i } else { root(g, g[i]) }
    }
    for i in 0..boxes.len() {
        for j in 0..i {
            if overlap(&boxes[i], &boxes[j], tol) {
                let (a, b) = (root(&mut group, i), root(&mut group, j));
                group[a] = b;
            }
        }
    }
    (0..boxes.len()).filter(|&i| root(&mut group, i) == i).count()
}

/// Bounds of the vertices the triangles use (components share one vertex list).
fn used_bounds(m: &TriMesh) -> Aabb {
    let init = Aabb { min: Vec3::splat(f32::INFINITY), max: Vec3::splat(f32::NEG_INFINITY) };
    m.triangles.iter().flatten().fold(init, |b, &i| {
        let p = m.positions[i as usize];
        Aabb { min: b.min.min(p), max: b.max.max(p) }
    })
}

#[test]
fn every_category_gives_valid_closed_connected_objects() {
    for category in Category::ALL {
        for s in 0..8 {
            let m = object(category, &mut seed::rng(11, &[s]));
            let what = format!("{}#{s}", category.name());
            assert_well_formed(&m, &what);
            let (min_tris, min_slots) = match category {
                Category::Assembly => (2_000, 3),
                Category::Primitives => (500, 1),
                _ => (2_000, 2),
            };
            let tris = m.triangles.len();
            assert!((min_tris..=20_000).contains(&tris), "{what}: {tris} triangles");
            assert!(m.materials.len() >= min_slots, "{what}: {} slots", m.materials.len());
            for slot in 0..m.materials.len() as u32 {
                let part = component(&m, slot);
                assert_watertight(&part, &format!("{what} part {slot}"));
                assert!(signed_volume(&part) > 0.0, "{what} part {slot}: inward");
            }
            assert_eq!(overlap_groups(&m), 1, "{what}: floating parts");
            let d = m.diameter();
            assert!((0.3..4.0).contains(&d), "{what}: diameter {d}");
        }
    }
}

#[test]
fn same_seed_same_object_other_seed_other_object() {
    for category in Category::ALL {
        let a = object(category, &mut seed::rng(5, &[1]));
        let b = object(category, &mut seed::rng(5, &[1]));
        let c = object(category, &mut seed::rng(5, &[2]));
        assert_eq!(a.positions, b.positions, "{}", category.name());
        assert_eq!(a.triangles, b.triangles);
        assert_ne!(a.positions, c.positions, "{}", category.name());
    }
}

#[test]
fn random_objects_vary_in_category_and_proportions() {
    let mut rng = seed::rng(7, &[]);
    let mut seen = Vec::new();
    let aspects: Vec<f32> = (0..30)
        .map(|_| {
            let (category, m) = random_object(&Category::DEFAULT, &mut rng);
            seen.push(category);
            let e = m.bounds().max - m.bounds().min;
            e.max_element() / e.min_element()
        })
        .collect();
    let (lo, hi) = aspects.iter().fold((f32::MAX, 0.0f32), |(lo, hi), &a| (lo.min(a), hi.max(a)));
    assert!(lo < 1.5 && hi > 4.0 && hi / lo > 3.0, "aspect ratios only span {lo}..{hi}");
    let distinct = Category::DEFAULT.iter().filter(|c| seen.contains(c)).count();
    assert!(distinct >= 5, "only {distinct} categories in 30 draws");
}
