//! Scenes in styles this project was not tuned on, at a chosen size, for benchmarks and for
//! running other planners (Recast) on the same OBJ: `driveway factory --style STYLE`.
//!
//! Every style is the same two-floor hall (world metres, y up): an 80 × 50 m ground floor
//! (top y = 0) and a mezzanine slab over x 52..80 (top y = 4), joined by a 7° ramp along +x
//! at z 44..48 (x 19.4..52); walls round it. The style fills the ground floor's x 2..48,
//! z 2..40 and the mezzanine's x 54..78, z 2..48 in rows with 4 m aisles along x:
//!
//! | style | what fills the rows |
//! |---|---|
//! | `cartons` | rack frames whose shelves hold closed 12-triangle cartons by the thousand |
//! | `tanks` | tessellated upright cylinders (32, 64 and 128 sides) and UV spheres |
//! | `slivers` | boxes whose faces are cut into long thin triangles (up to 1000:1) |
//! | `huge` | plain boxes of a few big triangles each; floors and ramp of two triangles a face |
//! | `degenerate` | `cartons`, with 3 % zero-area triangles and 5 % repeated ones added |
//! | `rotated` | `cartons` racks, each turned by its own angle about its centre |
//! | `intersecting` | boxes pierced by cylinders and by other boxes |

use crate::scene::Role;
use crate::scene::builder::{SceneBuilder, box_corners};
use glam::DVec3;
use std::f64::consts::TAU;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    Cartons,
    Tanks,
    Slivers,
    Huge,
    Degenerate,
    Rotated,
    Intersecting,
}

impl Style {
    pub const ALL: [Style; 7] = [
        Style::Cartons,
        Style::Tanks,
        Style::Slivers,
        Style::Huge,
        Style::Degenerate,
        Style::Rotated,
        Style::Intersecting,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Style::Cartons => "cartons",
            Style::Tanks => "tanks",
            Style::Slivers => "slivers",
            Style::Huge => "huge",
            Style::Degenerate => "degenerate",
            Style::Rotated => "rotated",
            Style::Intersecting => "intersecting",
        }
    }

    pub fn parse(s: &str) -> Option<Style> {
        Style::ALL.into_iter().find(|x| x.name() == s)
    }
}

/// The agent of Recast's demo and of the side-by-side runs (`../shared/peers`,
/// `tools/recast-peer`): 2.0 m high, 0.6 m radius, 0.9 m climb, 45°.
pub fn recast_agent() -> crate::vehicle::VehicleClass {
    let mut c = crate::vehicle::Preset::Worker.class();
    c.name = "recast_agent".into();
    c.height = 2.0;
    c.width = 1.2;
    c.max_step = 0.9;
    c.max_slope_deg = 45.0;
    c
}

/// The cells of the side-by-side runs, Recast's: 0.1 m wide, 0.1 m high, over `scene`.
pub fn recast_grid(scene: &crate::scene::Scene) -> crate::error::Result<crate::voxel::VoxelParams> {
    use crate::voxel::{Resolution, VoxelParams};
    VoxelParams::resolve(Resolution::Cell(0.1), Some(0.1), scene.local_bounds().1)
}

/// A ground-floor point near the hall's west wall, in an aisle.
pub const GROUND_POINT: DVec3 = DVec3::new(3.0, 0.0, 42.0);
/// A mezzanine point near the east wall.
pub const MEZZANINE_POINT: DVec3 = DVec3::new(79.0, 4.0, 25.0);

const MEZZANINE: f64 = 4.0;

fn d(x: f64, y: f64, z: f64) -> DVec3 {
    DVec3::new(x, y, z)
}

fn hall(b: &mut SceneBuilder) {
    b.cuboid(
        "ground",
        Role::Floor,
        d(-0.3, -0.3, -0.3),
        d(80.3, 0.0, 50.3),
    );
    b.cuboid(
        "mezzanine",
        Role::Floor,
        d(52.0, MEZZANINE - 0.3, 0.0),
        d(80.0, MEZZANINE, 50.0),
    );
    // 4 m over 32.6 m: 7°.
    b.ramp(
        "ramp",
        (19.4, 52.0),
        (44.0, 48.0),
        (0.0, MEZZANINE),
        0.0,
        true,
    );
    for (lo, hi) in [
        (d(-0.3, 0.0, -0.3), d(80.3, 9.0, 0.0)),
        (d(-0.3, 0.0, 50.0), d(80.3, 9.0, 50.3)),
        (d(-0.3, 0.0, 0.0), d(0.0, 9.0, 50.0)),
        (d(80.0, 0.0, 0.0), d(80.3, 9.0, 50.0)),
    ] {
        b.cuboid("walls", Role::Wall, lo, hi);
    }
}

/// Row slots: (floor height, x0, x1, z of the row's south side), rows 1 m deep, 4 m apart.
fn rows() -> Vec<(f64, f64, f64, f64)> {
    let mut out = Vec::new();
    let mut z = 4.0;
    while z + 1.0 <= 40.0 {
        out.push((0.0, 4.0, 46.0, z));
        z += 5.0;
    }
    let mut z = 4.0;
    while z + 1.0 <= 48.0 {
        out.push((MEZZANINE, 56.0, 78.0, z));
        z += 5.0;
    }
    out
}

/// The scene of `style` at about `triangles` triangles (`huge` stays small: its point is
/// the size of its triangles).
pub fn corpus(style: Style, triangles: usize) -> SceneBuilder {
    let mut b = SceneBuilder::new();
    hall(&mut b);
    let slots = rows();
    // Units of the style per row, from the triangles each takes.
    let per_row = |unit: usize| (triangles / unit / slots.len()).max(1);
    match style {
        Style::Cartons | Style::Degenerate | Style::Rotated => {
            let n = per_row(12);
            for (i, &(y, x0, x1, z)) in slots.iter().enumerate() {
                if style == Style::Rotated {
                    // Short racks, each turned by an angle that is no multiple of anything.
                    let count = ((x1 - x0) / 6.0) as usize;
                    for j in 0..count {
                        let turn = (7.0 + 16.3 * (i * count + j) as f64) % 180.0;
                        let c = d(x0 + 3.0 + 6.0 * j as f64, y, z + 0.5);
                        rack(
                            &mut b,
                            &format!("{i}_{j}"),
                            c,
                            3.0,
                            (n / count).max(1),
                            turn,
                        );
                    }
                } else {
                    rack(
                        &mut b,
                        &i.to_string(),
                        d((x0 + x1) / 2.0, y, z + 0.5),
                        x1 - x0,
                        n,
                        0.0,
                    );
                }
            }
            if style == Style::Degenerate {
                spoil(&mut b);
            }
        }
        Style::Tanks => {
            let budget = triangles / slots.len();
            let mut k = 0;
            for (i, &(y, x0, x1, z)) in slots.iter().enumerate() {
                let sides = [32u32, 64, 128][i % 3];
                // As many tanks as the row takes (2 m apart at most), then rings up the
                // mantle to reach the size; every fourth a UV sphere of about the same size.
                let most = ((x1 - x0) / 2.0) as usize;
                let count = (budget / (4 * sides as usize)).clamp(1, most);
                let each = budget / count;
                let segments =
                    (each.saturating_sub(2 * sides as usize) / (2 * sides as usize)).max(1) as u32;
                // A sphere of m meridians and m / 2 parallels has m² triangles.
                let m = ((each as f64).sqrt() as u32).clamp(8, 128) & !1;
                let step = (x1 - x0) / count as f64;
                for j in 0..count {
                    let c = d(x0 + step * (j as f64 + 0.5), y, z + 0.5);
                    if j % 4 == 3 {
                        sphere(
                            &mut b,
                            &format!("sphere_{k}"),
                            c + d(0.0, 0.6, 0.0),
                            0.6,
                            m,
                            m as usize / 2,
                        );
                    } else {
                        b.prism(
                            &format!("tank_{k}"),
                            Role::Machine,
                            c,
                            d(0.0, 2.5, 0.0),
                            0.5,
                            sides,
                            segments,
                        );
                    }
                    k += 1;
                }
            }
        }
        Style::Slivers => {
            for (i, &(y, x0, x1, z)) in slots.iter().enumerate() {
                let boxes = 4;
                let len = (x1 - x0) / boxes as f64;
                // Strips per face: six faces, two triangles a strip.
                let strips = (triangles / slots.len() / boxes / 12).max(1);
                for j in 0..boxes {
                    let lo = d(x0 + len * j as f64 + 0.2, y, z);
                    sliver_box(
                        &mut b,
                        &format!("housing_{i}_{j}"),
                        lo,
                        lo + d(len - 0.4, 1.8, 1.0),
                        strips,
                    );
                }
            }
        }
        Style::Huge => {
            for (i, &(y, x0, x1, z)) in slots.iter().enumerate() {
                b.cuboid(
                    &format!("block_{i}"),
                    Role::Machine,
                    d(x0, y, z),
                    d(x1, y + 2.5, z + 1.0),
                );
            }
        }
        Style::Intersecting => {
            let n = per_row(12 + 2 * 2 * 16 + 2 * 16);
            for (i, &(y, x0, x1, z)) in slots.iter().enumerate() {
                let step = (x1 - x0) / n as f64;
                for j in 0..n {
                    let x = x0 + step * (j as f64 + 0.5);
                    let name = format!("knot_{i}_{j}");
                    let w = (step * 0.45).min(0.5);
                    b.cuboid(
                        &name,
                        Role::Machine,
                        d(x - w, y, z),
                        d(x + w, y + 1.2, z + 1.0),
                    );
                    // A second box through the first, and a pipe through both.
                    b.cuboid(
                        &name,
                        Role::Machine,
                        d(x - w * 0.5, y + 0.6, z + 0.2),
                        d(x + w * 1.5, y + 1.8, z + 0.8),
                    );
                    b.prism(
                        &name,
                        Role::Machine,
                        d(x, y + 0.9, z - 0.0),
                        d(0.0, 0.0, 1.0),
                        w * 0.4,
                        16,
                        2,
                    );
                }
            }
        }
    }
    b
}

/// A rack `len` long, 1 m deep, three shelves, centred at `c` on its floor and turned by
/// `turn_deg` about it, holding `cartons` cartons.
fn rack(b: &mut SceneBuilder, id: &str, c: DVec3, len: f64, cartons: usize, turn_deg: f64) {
    let (s, co) = turn_deg.to_radians().sin_cos();
    let at = |p: DVec3| c + d(co * p.x + s * p.z, p.y, -s * p.x + co * p.z);
    let boxed = |b: &mut SceneBuilder, name: &str, role: Role, lo: DVec3, hi: DVec3| {
        b.hexahedron(name, role, box_corners(lo, hi).map(at));
    };
    let h = len / 2.0;
    let frame = format!("rack_{id}");
    for x in [-h, h - 0.08] {
        for z in [-0.5, 0.42] {
            boxed(
                b,
                &frame,
                Role::Shelf,
                d(x, 0.0, z),
                d(x + 0.08, 2.4, z + 0.08),
            );
        }
    }
    let shelves = [0.1, 0.9, 1.7];
    for y in shelves {
        boxed(b, &frame, Role::Shelf, d(-h, y, -0.5), d(h, y + 0.05, 0.5));
    }
    // Cartons in a grid on the shelves: columns along the rack, two deep.
    let per_shelf = cartons.div_ceil(shelves.len());
    let cols = per_shelf.div_ceil(2).max(1);
    let pitch = (len - 0.2) / cols as f64;
    let w = (pitch * 0.8).min(0.5);
    let name = format!("cartons_{id}");
    let mut left = cartons;
    'shelves: for y in shelves {
        for col in 0..cols {
            for zz in [-0.45, 0.05] {
                if left == 0 {
                    break 'shelves;
                }
                left -= 1;
                let x = -h + 0.1 + pitch * col as f64;
                boxed(
                    b,
                    &name,
                    Role::Pallet,
                    d(x, y + 0.05, zz),
                    d(x + w, y + 0.4, zz + 0.4),
                );
            }
        }
    }
}

/// Zero-area triangles (3 %: a repeated corner or three corners on a line) and repeated
/// ones (5 %), as CAD exports have them.
fn spoil(b: &mut SceneBuilder) {
    for o in &mut b.objects {
        let mut extra = Vec::new();
        for (k, t) in o.triangles.iter().enumerate() {
            if k % 33 == 0 {
                extra.push([t[0], t[1], t[1]]);
            }
            if k % 97 == 0 {
                extra.push([t[0], (t[0] + t[1]) / 2.0, t[1]]);
            }
            if k % 20 == 0 {
                extra.push(*t);
            }
        }
        o.triangles.extend(extra);
    }
}

/// A closed box whose faces are cut into `strips` long thin strips each (two triangles a
/// strip, running the face's long way).
fn sliver_box(b: &mut SceneBuilder, name: &str, lo: DVec3, hi: DVec3, strips: usize) {
    let c = box_corners(lo, hi);
    // Faces counter-clockwise seen from outside.
    let faces = [
        [c[0], c[3], c[2], c[1]],
        [c[4], c[5], c[6], c[7]],
        [c[0], c[1], c[5], c[4]],
        [c[2], c[3], c[7], c[6]],
        [c[1], c[2], c[6], c[5]],
        [c[3], c[0], c[4], c[7]],
    ];
    for f in faces {
        // Cut across the shorter side, so the strips run the long way.
        let (a, bb) = (f[1] - f[0], f[3] - f[0]);
        let (long, across, swap) = if a.length() >= bb.length() {
            (a, bb, false)
        } else {
            (bb, a, true)
        };
        for k in 0..strips {
            let t0 = across * (k as f64 / strips as f64);
            let t1 = across * ((k + 1) as f64 / strips as f64);
            let (p0, p1, p2, p3) = (f[0] + t0, f[0] + t0 + long, f[0] + t1 + long, f[0] + t1);
            let q = if swap {
                [p0, p3, p2, p1]
            } else {
                [p0, p1, p2, p3]
            };
            b.quad(name, Role::Machine, q);
        }
    }
}

/// A UV sphere of `sides` meridians and `rings` parallels.
fn sphere(b: &mut SceneBuilder, name: &str, c: DVec3, r: f64, sides: u32, rings: usize) {
    let rings = rings.max(2);
    let p = |i: u32, j: usize| {
        let th = TAU * (i % sides) as f64 / sides as f64;
        let ph = std::f64::consts::PI * j as f64 / rings as f64;
        c + d(ph.sin() * th.cos(), -ph.cos(), ph.sin() * th.sin()) * r
    };
    for j in 0..rings {
        for i in 0..sides {
            // Counter-clockwise from outside; the poles' quads lose their empty half.
            b.quad(
                name,
                Role::Machine,
                [p(i, j), p(i, j + 1), p(i + 1, j + 1), p(i + 1, j)],
            );
        }
    }
}
