//! Category templates (ShapeNet-like chairs, tables, mugs, bottles, lamps and tools): parts with
//! random sizes, proportions and styles that touch or overlap, +y up, roughly unit size, each part
//! keeping its own material slot.

use std::f32::consts::{FRAC_PI_2, PI, TAU};

use glam::{Affine3A, Quat, Vec2, Vec3};
use rand::Rng;

use super::components::{cylinder, ellipsoid, extrusion, frustum, lathe, rounded_box, superquadric, torus, torus_arc};
use super::grid::{merge, transformed};
use super::profile::{self, Wave};
use crate::mesh::TriMesh;

/// `m` moved by `offset`.
fn at(m: TriMesh, offset: Vec3) -> TriMesh {
    transformed(m, Affine3A::from_translation(offset))
}

/// `m` mirrored across the x = 0 plane.
pub(crate) fn mirrored(m: TriMesh) -> TriMesh {
    transformed(m, Affine3A::from_scale(Vec3::new(-1.0, 1.0, 1.0)))
}

/// Cross-section style of a straight bar (legs, poles, arms, shafts).
#[derive(Clone, Copy)]
enum Bar {
    Round,
    Tapered,
    Square,
}

impl Bar {
    fn random(rng: &mut impl Rng) -> Bar {
        [Bar::Round, Bar::Tapered, Bar::Square][rng.random_range(0..3)]
    }

    /// A bar from `a` to `b` of thickness `radius` (a tapered bar is thickest at `b`).
    fn between(self, a: Vec3, b: Vec3, radius: f32) -> TriMesh {
        let len = a.distance(b);
        let m = match self {
            Bar::Round => cylinder(radius, len),
            Bar::Tapered => frustum(0.6 * radius, radius, len),
            Bar::Square => at(rounded_box(Vec3::new(radius, len / 2.0, radius), 0.3 * radius), Vec3::Y * len / 2.0),
        };
        transformed(m, Affine3A::from_rotation_translation(Quat::from_rotation_arc(Vec3::Y, (b - a) / len), a))
    }
}

/// Chair: seat, four (possibly splayed) legs, a panel or slatted back (tilted), optional arms.
pub(crate) fn chair(rng: &mut impl Rng) -> TriMesh {
    let half = Vec3::new(rng.random_range(0.2..0.3), rng.random_range(0.015..0.035), rng.random_range(0.2..0.3));
    let seat_y = rng.random_range(0.38..0.5);
    let mut parts = vec![at(rounded_box(half, rng.random_range(0.2..1.0) * half.y), Vec3::Y * seat_y)];
    let (style, radius, splay) = (Bar::random(rng), rng.random_range(0.015..0.03), rng.random_range(0.0..0.1));
    let inset = radius + rng.random_range(0.0..0.05);
    for (sx, sz) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
        let top = Vec3::new(sx * (half.x - inset), seat_y, sz * (half.z - inset));
        parts.push(style.between(top * Vec3::new(1.0 + splay, 0.0, 1.0 + splay), top, radius));
    }
    parts.push(chair_back(rng, half, seat_y));
    if rng.random_bool(0.4) {
        let arm = chair_arm(rng, half, seat_y);
        parts.push(mirrored(arm.clone()));
        parts.push(arm);
    }
    merge(parts)
}

/// Back standing on the seat's rear edge: a panel (box or boxy superquadric) or a top rail on slats.
fn chair_back(rng: &mut impl Rng, seat: Vec3, seat_y: f32) -> TriMesh {
    let (h, t, w) = (rng.random_range(0.3..0.6), rng.random_range(0.01..0.025), seat.x * rng.random_range(0.8..1.0));
    let local = if rng.random_bool(0.6) {
        let half = Vec3::new(w, h / 2.0, t);
        let panel = if rng.random_bool(0.7) {
            rounded_box(half, rng.random_range(0.3..1.0) * t)
        } else {
            superquadric(half, rng.random_range(0.1..0.5), rng.random_range(0.1..0.5))
        };
        at(panel, Vec3::Y * h / 2.0)
    } else {
        let rail = rng.random_range(0.03..0.06);
        let mut parts = vec![at(rounded_box(Vec3::new(w, rail, t), 0.5 * t), Vec3::Y * (h - rail))];
        let n = rng.random_range(2..=5);
        for i in 0..n {
            let x = 0.9 * w * (2.0 * i as f32 / (n - 1) as f32 - 1.0);
            parts.push(Bar::Round.between(Vec3::new(x, 0.0, 0.0), Vec3::new(x, h - rail, 0.0), 0.8 * t));
        }
        merge(parts)
    };
    let tilt = Quat::from_rotation_x(-rng.random_range(0.0..0.3));
    transformed(local, Affine3A::from_rotation_translation(tilt, Vec3::new(0.0, seat_y, t - seat.z)))
}

/// Right (+x) arm: a rest along z on a front post standing on the seat.
fn chair_arm(rng: &mut impl Rng, seat: Vec3, seat_y: f32) -> TriMesh {
    let (r, rise, front) =
        (rng.random_range(0.012..0.025), rng.random_range(0.15..0.25), seat.z * rng.random_range(0.6..0.95));
    let (x, y) = (seat.x - r, seat_y + seat.y + rise);
    let style = Bar::random(rng);
    let rest = style.between(Vec3::new(x, y, -seat.z), Vec3::new(x, y, front + r), r);
    merge([rest, style.between(Vec3::new(x, seat_y, front), Vec3::new(x, y, front), 0.8 * r)])
}

/// Table: rectangular, round or free-form top on legs or a pedestal.
pub(crate) fn table(rng: &mut impl Rng) -> TriMesh {
    let (h, t) = (rng.random_range(0.4..0.8), rng.random_range(0.03..0.07));
    let (shape, hx, hz) = match rng.random_range(0..3) {
        0 => (0, rng.random_range(0.3..0.7), rng.random_range(0.2..0.5)),
        1 => (1, 0.0, 0.0),
        _ => (2, rng.random_range(0.25..0.5), rng.random_range(0.25..0.5)),
    };
    let (top, legs_at) = match shape {
        0 => {
            let top = rounded_box(Vec3::new(hx, t / 2.0, hz), rng.random_range(0.1..1.0) * t / 2.0);
            let inset = rng.random_range(0.03..0.1);
            let corners = [(1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0)];
            (
                at(top, Vec3::Y * (h - t / 2.0)),
                corners.map(|(sx, sz)| Vec2::new(sx * (hx - inset), sz * (hz - inset))).to_vec(),
            )
        }
        1 => {
            let r = rng.random_range(0.3..0.6);
            let n = rng.random_range(3..=4);
            let legs = (0..n).map(|i| 0.7 * r * Vec2::from_angle(TAU * i as f32 / n as f32)).collect();
            (at(cylinder(r, t), Vec3::Y * (h - t)), legs)
        }
        _ => {
            let outline = profile::blob(rng);
            let top = transformed(extrusion(&outline, t, 0.1), Affine3A::from_scale(Vec3::new(hx, 1.0, hz)));
            (
                at(top, Vec3::Y * (h - t)),
                [0.0, 0.25, 0.5, 0.75].map(|f| 0.35 * Vec2::from_angle(TAU * f) * Vec2::new(hx, hz)).to_vec(),
            )
        }
    };
    let support = if rng.random_bool(0.6) {
        let (style, radius) = (Bar::random(rng), rng.random_range(0.015..0.035));
        merge(legs_at.iter().map(|p| style.between(Vec3::new(p.x, 0.0, p.y), Vec3::new(p.x, h - t / 2.0, p.y), radius)))
    } else {
        pedestal(rng, h - t / 2.0)
    };
    merge([top, support])
}

/// Lathed column of `height` on a disc or on crossed feet.
fn pedestal(rng: &mut impl Rng, height: f32) -> TriMesh {
    let wave = Wave::random(rng, 3..6, 0.03, 0.09);
    let column = lathe(&profile::solid(move |t| wave.at(t), height));
    let foot = rng.random_range(0.15..0.3);
    let base = if rng.random_bool(0.5) {
        cylinder(foot, rng.random_range(0.015..0.04))
    } else {
        let r = rng.random_range(0.015..0.03);
        let n = rng.random_range(3..=4);
        let feet = (0..n).map(|i| {
            let d = Vec2::from_angle(TAU * i as f32 / n as f32) * foot;
            Bar::Square.between(Vec3::new(0.0, r, 0.0), Vec3::new(d.x, r, d.y), r)
        });
        merge(feet)
    };
    merge([column, base])
}

/// Mug: hollow lathed body with a torus-arc handle whose ends sink into the wall.
pub(crate) fn mug(rng: &mut impl Rng) -> TriMesh {
    let (r0, h, wall) = (rng.random_range(0.25..0.4), rng.random_range(0.45..0.9), rng.random_range(0.02..0.04));
    let (taper, bulge) = (rng.random_range(-0.15..0.2), rng.random_range(-0.05..0.1));
    let radius = move |t: f32| r0 * (1.0 + taper * t + bulge * (PI * t).sin());
    let body = lathe(&profile::shell(radius, h, wall));
    let (theta, yc, span) =
        (rng.random_range(1.75f32..2.3), h * rng.random_range(0.45..0.55), h * rng.random_range(0.25..0.35));
    let major = span / theta.sin();
    let wall_x = radius((yc - span) / h).min(radius((yc + span) / h)) - wall / 2.0;
    let handle = torus_arc(major, rng.random_range(0.025..0.05), 2.0 * theta);
    let turn = Quat::from_rotation_x(FRAC_PI_2) * Quat::from_rotation_y(-theta);
    let place = Affine3A::from_rotation_translation(turn, Vec3::new(wall_x - major * theta.cos(), yc, 0.0));
    merge([body, transformed(handle, place)])
}

/// Bottle: lathed body with a shoulder, a cylindrical neck (optional lip ring) and a cap.
pub(crate) fn bottle(rng: &mut impl Rng) -> TriMesh {
    let (rb, hb) = (rng.random_range(0.1..0.22), rng.random_range(0.45..0.85));
    let (rn, shoulder, power) =
        (rb * rng.random_range(0.25..0.5), rng.random_range(0.55..0.85), rng.random_range(0.5..2.0));
    let wave = Wave::random(rng, 2..5, 0.85, 1.1);
    let radius = move |t: f32| {
        let body = rb * wave.at(t / shoulder);
        let s = ((t - shoulder) / (1.0 - shoulder)).clamp(0.0, 1.0).powf(power);
        body + (rn - body) * s * s * (3.0 - 2.0 * s)
    };
    let neck_top = hb + rng.random_range(0.06..0.25);
    let mut parts =
        vec![lathe(&profile::solid(radius, hb)), at(cylinder(0.97 * rn, neck_top - hb + 0.02), Vec3::Y * (hb - 0.02))];
    if rng.random_bool(0.5) {
        parts.push(at(torus(0.97 * rn, 0.15 * rn), Vec3::Y * (neck_top - 0.3 * rn)));
    }
    let (cap_r, cap_h) = (rn * rng.random_range(1.05..1.3), rng.random_range(0.03..0.09));
    let cap = if rng.random_bool(0.5) {
        at(cylinder(cap_r, cap_h), Vec3::Y * (neck_top - 0.5 * cap_h))
    } else {
        at(superquadric(Vec3::new(cap_r, cap_h / 2.0, cap_r), rng.random_range(0.2..0.6), 1.0), Vec3::Y * neck_top)
    };
    parts.push(cap);
    merge(parts)
}

/// Lamp: base, a straight or jointed pole and a shade (a tube on spokes, or a solid cone) at its tip.
pub(crate) fn lamp(rng: &mut impl Rng) -> TriMesh {
    let (rb, bh) = (rng.random_range(0.12..0.25), rng.random_range(0.02..0.06));
    let base = match rng.random_range(0..3) {
        0 => cylinder(rb, bh),
        1 => at(rounded_box(Vec3::new(rb, bh / 2.0, rb * rng.random_range(0.6..1.0)), 0.4 * bh), Vec3::Y * bh / 2.0),
        _ => lathe(&profile::solid(move |t| rb * (1.0 - 0.7 * t * t), 2.0 * bh)),
    };
    let (pole_h, pr) = (rng.random_range(0.4..1.0), rng.random_range(0.008..0.02));
    let foot = Vec3::Y * (0.5 * bh);
    let mut parts = vec![base];
    let tip = if rng.random_bool(0.6) {
        let tip = Vec3::Y * pole_h;
        parts.push(Bar::Round.between(foot, tip, pr));
        Affine3A::from_translation(tip)
    } else {
        let joint = Vec3::Y * (0.6 * pole_h);
        let lean: f32 = rng.random_range(0.3..1.3);
        let end = joint + 0.5 * pole_h * Vec3::new(lean.sin(), lean.cos(), 0.0);
        parts.extend([Bar::Round.between(foot, joint, pr), at(ellipsoid(Vec3::splat(2.5 * pr)), joint)]);
        parts.push(Bar::Round.between(joint, end, pr));
        Affine3A::from_rotation_translation(Quat::from_rotation_z(-rng.random_range(0.0..1.0)), end)
    };
    parts.push(transformed(shade(rng, pr), tip));
    merge(parts)
}

/// Lamp shade around the pole tip at the origin, with a hub (and spokes for an open tube).
fn shade(rng: &mut impl Rng, pr: f32) -> TriMesh {
    let (r0, hs, at_frac) = (rng.random_range(0.12..0.3), rng.random_range(0.15..0.4), rng.random_range(0.3..0.8));
    let (r1, wave) = (r0 * rng.random_range(0.4..1.0), Wave::random(rng, 3..4, 0.9, 1.1));
    let radius = move |t: f32| (r0 + (r1 - r0) * t) * wave.at(t);
    let wall = 0.008;
    let mut parts = vec![at(ellipsoid(Vec3::splat(2.0 * pr)), Vec3::ZERO)];
    if rng.random_bool(0.7) {
        parts.push(at(lathe(&profile::tube(&radius, hs, wall)), -Vec3::Y * (at_frac * hs)));
        let (n, reach) = (rng.random_range(3..=4), radius(at_frac) - wall / 2.0);
        for i in 0..n {
            let d = Vec2::from_angle(TAU * i as f32 / n as f32) * reach;
            parts.push(Bar::Round.between(Vec3::ZERO, Vec3::new(d.x, 0.0, d.y), 0.6 * pr));
        }
    } else {
        parts.push(at(lathe(&profile::solid(radius, hs)), -Vec3::Y * (at_frac * hs)));
    }
    merge(parts)
}

/// Tool along +y, about one unit long: a hammer, a screwdriver or a spatula.
pub(crate) fn tool(rng: &mut impl Rng) -> TriMesh {
    let tool = match rng.random_range(0..3) {
        0 => hammer(rng),
        1 => screwdriver(rng),
        _ => spatula(rng),
    };
    transformed(tool, Affine3A::from_scale(Vec3::splat(2.0)))
}

/// Lathed grip of `len` and mean radius `r`, from y = 0 up.
fn grip(rng: &mut impl Rng, len: f32, r: f32) -> TriMesh {
    let wave = Wave::random(rng, 3..7, 0.7, 1.15);
    lathe(&profile::solid(move |t| r * wave.at(t), len))
}

/// Hammer: handle with a box or cylinder head across its top, optionally a tapered peen.
fn hammer(rng: &mut impl Rng) -> TriMesh {
    let (len, r) = (rng.random_range(0.3..0.45), rng.random_range(0.015..0.03));
    let handle = if rng.random_bool(0.7) {
        grip(rng, len, r)
    } else {
        at(rounded_box(Vec3::new(1.3 * r, len / 2.0, r), 0.6 * r), Vec3::Y * len / 2.0)
    };
    let (half, a) = (rng.random_range(0.06..0.13), rng.random_range(0.02..0.045));
    let centre = Vec3::new(half * rng.random_range(-0.3..0.3), len - 0.5 * a, 0.0);
    let head = if rng.random_bool(0.6) {
        at(rounded_box(Vec3::new(half, a, a * rng.random_range(0.7..1.1)), 0.3 * a), centre)
    } else {
        Bar::Round.between(centre - Vec3::X * half, centre + Vec3::X * half, a)
    };
    let mut parts = vec![handle, head];
    if rng.random_bool(0.5) {
        let peen = frustum(0.9 * a, 0.3 * a, half * rng.random_range(0.4..0.8));
        let turn = Quat::from_rotation_z(-FRAC_PI_2);
        parts.push(transformed(peen, Affine3A::from_rotation_translation(turn, centre + Vec3::X * (0.9 * half))));
    }
    merge(parts)
}

/// Screwdriver: thick grip, optional ferrule, thin shaft and a flat or pointed tip.
fn screwdriver(rng: &mut impl Rng) -> TriMesh {
    let (len, r) = (rng.random_range(0.18..0.32), rng.random_range(0.02..0.035));
    let (sr, sl) = (rng.random_range(0.004..0.01), rng.random_range(0.15..0.4));
    let mut parts = vec![grip(rng, len, r), Bar::Round.between(Vec3::Y * (len - 0.02), Vec3::Y * (len + sl), sr)];
    if rng.random_bool(0.5) {
        parts.push(at(cylinder(0.5 * r, 0.03), Vec3::Y * (len - 0.01)));
    }
    let tip_len = rng.random_range(0.01..0.03);
    let tip = if rng.random_bool(0.5) {
        at(rounded_box(Vec3::new(1.6 * sr, tip_len, 0.4 * sr), 0.2 * sr), Vec3::Y * (len + sl))
    } else {
        at(frustum(sr, 0.15 * sr, tip_len), Vec3::Y * (len + sl - 0.2 * tip_len))
    };
    parts.push(tip);
    merge(parts)
}

/// Spatula: grip, neck and a thin bevelled blade of random outline centred on the neck's end.
fn spatula(rng: &mut impl Rng) -> TriMesh {
    let (len, r) = (rng.random_range(0.25..0.4), rng.random_range(0.012..0.025));
    let (neck, bw, bl, th) = (
        rng.random_range(0.05..0.15),
        rng.random_range(0.05..0.11),
        rng.random_range(0.07..0.15),
        rng.random_range(0.006..0.015),
    );
    let end = Vec3::Y * (len + neck);
    let outline = profile::random_outline(rng);
    let blade = extrusion(&outline, th, rng.random_range(0.0..0.2));
    let place = Affine3A::from_translation(end - Vec3::Z * (th / 2.0))
        * Affine3A::from_rotation_x(FRAC_PI_2)
        * Affine3A::from_scale(Vec3::new(bw, 1.0, bl));
    merge([
        grip(rng, len, r),
        Bar::Round.between(Vec3::Y * (len - 0.02), end, (0.4 * r).min(0.45 * th)),
        transformed(blade, place),
    ])
}
