//! A three-floor factory after Fischer et al. (2010), "Automated 3D-motion planning for ramps
//! and stairs in intra-logistics material flow simulations": vehicle ramps and stairs
//! between floors, a raised robot platform with belts that cross on a turntable and run
//! through a packaging machine, racks, a pipe run and a step ladder as overhangs, and a
//! loading dock with a truck that can be docked or moved away.
//!
//! Layout (world metres, y up; the hall's inside is x 0..48, z 0..32):
//!
//! * Slabs 0.3 m thick, tops at y = 0, 4 and 8 ([`FLOOR_HEIGHTS`]); ground slab
//!   x -0.25..70 (a yard east of the hall for the truck), z -0.25..32.25. Roof underside at
//!   y = 12. Walls 0.25 m outside the hall; a dock door in the east wall at z 15..18.5,
//!   y 0..3.7. Clear height under every slab is 3.7 m (4.0 m on floor 3).
//! * Ramp A (ground -> floor 2): x 10..42.577, z 0..3.5, rising along +x at 7°. Opening
//!   in floor 2: x 10..42.577, z 0..3.8.
//! * Ramp B (floor 2 -> floor 3): x 6..38.577, z 28.5..32, rising along -x at 7° (top at
//!   x = 6). Opening in floor 3: x 6..38.577, z 28.2..32.
//! * Stairs 1 (ground -> floor 2): x 1..4, z 12..16.5; up along +z on x 1..2.5 to a landing
//!   (y 2, z 15..16.5), back along -z on x 2.5..4, arriving at z = 12. Opening in floor 2
//!   x 1..4, z 12..16.5. Stairs 2 (floor 2 -> floor 3): the same shape at z 18..22.5 and
//!   4 m higher, opening in floor 3 x 1..4, z 18..22.5. Risers 0.2 m, treads 0.3 m.
//! * Floor 3: platform x 16..30, z 6..18, top 8.8, reached by a 7° ramp x 9.485..16,
//!   z 11..14.5. Robots at (19.5, 8.8, 12) and (25, 8.8, 6.9); turntable at (25, 9.7, 12);
//!   belt 1 along z = 12 from x 20.4 east, down 10° from x 28.5 to 33.04, through the
//!   packaging machine (x 35..38) to x 40.5; belt 2 along x = 25 from z 7.8 north, down
//!   from z 16.5 to 21.04, ending at z 22.5. Belt surface 0.9 m above its floor.
//! * Floor 2: racks x 8..36 at z 11.1..12.2, 12.3..13.4, 16.8..17.9, 18.0..19.1,
//!   22.5..23.6 (aisles 3.4 m). Pipes x 36.3..48, z 17.3..18.5, underside y = 6.0 (2.0 m
//!   above floor 2): together with the rack row at z 16.8..19.1 they cut the hall in two
//!   for vehicles taller than 2.0 m, which go round by the west aisle x 4.05..8.
//! * Ground: step ladder x 16..17.45, z 8..9.65 (platform underside 2.05); dock
//!   x 42..48.25, z 13.5..20 (lip x 48..48.25, z 15..18.5 through the door), top 1.2, its
//!   7° ramp x 32.227..42, z 15..18.5; two conveyors and packaging machines at z 23..28.
//! * Truck: rear at x = 48.25 flush with the dock ([`TRUCK_DOCKED`]), bed x 48.25..55.45,
//!   z 15.5..18, top 1.2, box clear height 2.4; [`TRUCK_AWAY_OFFSET`] moves it 6 m east.

use crate::geom::SceneBuilder;
use crate::scene::{Layout, LayoutObject, LayoutVehicle, Role, WorldObject};
use crate::vehicle::Preset;
use glam::DVec3;
use std::f64::consts::TAU;
use std::path::{Path, PathBuf};

fn d(x: f64, y: f64, z: f64) -> DVec3 {
    DVec3::new(x, y, z)
}

/// Surface heights of the ground floor, floor 2 and floor 3 (m).
pub const FLOOR_HEIGHTS: [f64; 3] = [0.0, 4.0, 8.0];
/// Slab thickness (m): 4 m storeys then leave 3.7 m clear below each upper slab.
pub const SLAB: f64 = 0.3;
/// Inside of the hall: x in 0..HALL_X, z in 0..HALL_Z.
pub const HALL_X: f64 = 48.0;
pub const HALL_Z: f64 = 32.0;
pub const WALL: f64 = 0.25;
/// Underside of the roof.
pub const ROOF: f64 = 12.0;
/// East end of the ground slab: the yard must still carry the truck when moved away.
pub const YARD_X: f64 = 70.0;

/// Slope of every vehicle ramp: well inside a forklift's 10°.
pub const RAMP_SLOPE_DEG: f64 = 7.0;
pub const RAMP_WIDTH: f64 = 3.5;
/// Strip left open between a ramp's free side and the slab edge above, so the slab's
/// edge never hangs over the ramp surface.
pub const OPENING_MARGIN: f64 = 0.3;
/// Ramp A (ground -> floor 2) starts at ground level here and rises along +x.
pub const RAMP_A_X0: f64 = 10.0;
pub const RAMP_A_Z: (f64, f64) = (0.0, RAMP_WIDTH);
/// Ramp B (floor 2 -> floor 3) has its top (floor 3) end here and falls along +x.
pub const RAMP_B_X0: f64 = 6.0;
pub const RAMP_B_Z: (f64, f64) = (HALL_Z - RAMP_WIDTH, HALL_Z);

/// Stairwells: x of the first flight's west side, the split between flights, the east side.
pub const STAIR_X: [f64; 3] = [1.0, 2.5, 4.0];
/// z where each stairwell starts (stairs 1 from the ground, stairs 2 from floor 2).
pub const STAIR_Z0: [f64; 2] = [12.0, 18.0];
pub const TREAD: f64 = 0.3;
pub const RISER: f64 = 0.2;
/// Two flights of 10 risers climb one 4 m storey.
pub const STEPS_PER_FLIGHT: u32 = 10;
pub const LANDING_DEPTH: f64 = 1.5;

pub const PLATFORM_X: (f64, f64) = (16.0, 30.0);
pub const PLATFORM_Z: (f64, f64) = (6.0, 18.0);
pub const PLATFORM_RISE: f64 = 0.8;
pub const PLATFORM_TOP: f64 = FLOOR_HEIGHTS[2] + PLATFORM_RISE;
pub const PLATFORM_RAMP_Z: (f64, f64) = (11.0, 14.5);

/// Dock height = a truck's load bed height.
pub const DOCK_HEIGHT: f64 = 1.2;
pub const DOCK_X: (f64, f64) = (42.0, HALL_X);
pub const DOCK_Z: (f64, f64) = (13.5, 20.0);
/// Dock door in the east wall; the dock ramp and the dock lip have the same width.
pub const DOOR_Z: (f64, f64) = (15.0, 18.5);
/// The door reaches the underside of floor 2.
pub const DOOR_TOP: f64 = FLOOR_HEIGHTS[1] - SLAB;

/// Rear-bottom-centre of the truck when docked: its bed starts at the dock's outer edge.
pub const TRUCK_DOCKED: DVec3 = DVec3::new(HALL_X + WALL, 0.0, 16.75);
/// How far (+x) the truck stands off the dock when not docked.
pub const TRUCK_AWAY_OFFSET: f64 = 6.0;
pub const TRUCK_BED_LENGTH: f64 = 7.2;
pub const TRUCK_WIDTH: f64 = 2.5;
/// Inside height of the box body: a 2.1 m forklift drives in.
pub const TRUCK_CLEAR_HEIGHT: f64 = 2.4;

/// Pipe underside: 2.0 m above floor 2, between a 1.8 m and a 2.2 m vehicle.
pub const PIPE_UNDERSIDE: f64 = FLOOR_HEIGHTS[1] + 2.0;
pub const PIPE_X: (f64, f64) = (36.3, HALL_X);
pub const PIPE_Z: [f64; 3] = [17.45, 17.9, 18.35];
pub const PIPE_RADIUS: f64 = 0.15;

/// Ground-floor step ladder: min corner (x, z) and platform underside.
pub const LADDER_MIN: (f64, f64) = (16.0, 8.0);
pub const LADDER_PLATFORM: f64 = 2.05;

pub const BELT_WIDTH: f64 = 0.6;
/// Belt surface above the floor its legs stand on.
pub const BELT_HEIGHT: f64 = 0.9;
pub const BELT_THICKNESS: f64 = 0.12;
pub const BELT_SLOPE_DEG: f64 = 10.0;
/// Free height above the belt inside the packaging machine.
pub const TUNNEL_CLEARANCE: f64 = 0.5;
/// Turntable centre on the platform (floor level); belts 1 and 2 cross here.
pub const TURNTABLE: DVec3 = DVec3::new(25.0, PLATFORM_TOP, 12.0);
pub const TURNTABLE_RADIUS: f64 = 0.6;
pub const ROBOT_1: DVec3 = DVec3::new(19.5, PLATFORM_TOP, 12.0);
pub const ROBOT_2: DVec3 = DVec3::new(25.0, PLATFORM_TOP, 6.9);
/// Packaging machine on floor 3, centred on belt 1.
pub const TUNNEL_PACKER: DVec3 = DVec3::new(36.5, FLOOR_HEIGHTS[2], 12.0);

/// Where belt 1 (along x) and belt 2 (along z) start to fall off the platform.
const BELT_1_DOWN: f64 = 28.5;
const BELT_2_DOWN: f64 = 16.5;
const LEG: f64 = 0.06;
/// Legs sit under the belt, inside its edges: the belt's rim is a clean drop for packets.
const LEG_OFFSET: f64 = 0.22;

const RACK_LENGTH: f64 = 28.0;
const RACK_DEPTH: f64 = 1.1;
const RACK_HEIGHT: f64 = 3.3;
const RACK_POST: f64 = 0.1;
const RACK_BAYS: u32 = 10;
/// Shelf levels are closer than a person's height, so nobody "walks" on a shelf.
const RACK_LEVELS: [f64; 3] = [0.2, 1.3, 2.4];
/// Rack rows on floor 2 (min z of each single-depth rack; all start at x = 8).
const RACKS: [(&str, f64); 5] = [
    ("shelf_b1", 11.1),
    ("shelf_b2", 12.3),
    ("shelf_c1", 16.8),
    ("shelf_c2", 18.0),
    ("shelf_d", 22.5),
];
const RACK_X0: f64 = 8.0;

const RAIL_HEIGHT: f64 = 1.1;
const RAIL_THICKNESS: f64 = 0.05;

/// Detail level whose scene has at least the paper's 615,344 triangles.
///
/// Movable objects are tessellated with `n = detail * k` (k = 1..4 per part), giving
/// `7932 n² + 456 n` triangles in all, while the building (slabs, walls, ramps, stairs,
/// rails, pipes, ladder) is a fixed 1544:
///
/// | part | triangles at detail n |
/// |---|---|
/// | 2 robots | 2 (348 n² + 96 n) |
/// | turntable | 96 n² + 72 n |
/// | belt 1 (4 pieces, 11 leg pairs), belt 2 (4, 10) | 588 n², 552 n² |
/// | floor-3 packaging machine | 156 n² |
/// | 2 ground conveyors, 2 ground packers | 2 · 372 n², 2 · 168 n² |
/// | 5 racks (22 posts, 11 braces, 30 decks each) | 5 · 756 n² |
/// | truck (boxes 792 n², 6 wheels 192 n² + 192 n) | 984 n² + 192 n |
///
/// Detail 1: 7932 + 456 + 1544 = 9,932 triangles. Detail 9: 7932 · 81 + 456 · 9 + 1544 =
/// 648,140 (detail 8 would give 512,840, detail 10 799,304).
pub const BENCHMARK_DETAIL: u32 = 9;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FactoryParams {
    /// Tessellation of machines, robots, shelves, conveyors and the truck; 1 = normal.
    pub detail: u32,
    pub truck_docked: bool,
}

impl Default for FactoryParams {
    fn default() -> Self {
        FactoryParams {
            detail: 1,
            truck_docked: true,
        }
    }
}

/// Named points for tests and demos: world coordinates on the respective surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Landmarks {
    pub floor3_robot_area: DVec3,
    pub floor3_forklift_start: DVec3,
    pub floor2_storage: DVec3,
    pub ground_start: DVec3,
    pub dock_top: DVec3,
    /// Centre of the load bed floor of the truck as placed (flush with the dock when
    /// docked, 6 m further east when not).
    pub truck_bed: DVec3,
    /// On belt 1 near robot 1.
    pub belt_start: DVec3,
    /// On belt 1 after the packaging machine.
    pub belt_end: DVec3,
    /// Belt surface inside the packaging machine.
    pub tunnel: DVec3,
    /// Floor-2 points north (near) and south (far) of the pipe run.
    pub pipes_near: DVec3,
    pub pipes_far: DVec3,
    pub worker_floor3: DVec3,
    pub worker_ground: DVec3,
    pub floor_heights: [f64; 3],
}

/// Horizontal run of a vehicle ramp climbing `rise` at [`RAMP_SLOPE_DEG`].
pub fn ramp_run(rise: f64) -> f64 {
    rise / RAMP_SLOPE_DEG.to_radians().tan()
}

/// Floor-2 end of ramp A (about 42.577).
pub fn ramp_a_x1() -> f64 {
    RAMP_A_X0 + ramp_run(FLOOR_HEIGHTS[1] - FLOOR_HEIGHTS[0])
}

/// Floor-2 (low) end of ramp B (about 38.577).
pub fn ramp_b_x1() -> f64 {
    RAMP_B_X0 + ramp_run(FLOOR_HEIGHTS[2] - FLOOR_HEIGHTS[1])
}

/// North end (z) of stairwell `i`: two flights plus the landing.
pub fn stair_end(i: usize) -> f64 {
    STAIR_Z0[i] + STEPS_PER_FLIGHT as f64 * TREAD + LANDING_DEPTH
}

pub fn truck_position(docked: bool) -> DVec3 {
    if docked {
        TRUCK_DOCKED
    } else {
        TRUCK_DOCKED + DVec3::X * TRUCK_AWAY_OFFSET
    }
}

/// Where a belt's incline that starts at `start` reaches the floor-3 level.
fn incline_end(start: f64) -> f64 {
    start + PLATFORM_RISE / BELT_SLOPE_DEG.to_radians().tan()
}

/// Belt surface height along a belt that falls from platform to floor-3 level at `start`.
fn belt_profile(start: f64) -> impl Fn(f64) -> f64 {
    let (hi, lo) = (PLATFORM_TOP + BELT_HEIGHT, FLOOR_HEIGHTS[2] + BELT_HEIGHT);
    let tan = BELT_SLOPE_DEG.to_radians().tan();
    let end = incline_end(start);
    move |s| {
        if s <= start {
            hi
        } else if s >= end {
            lo
        } else {
            hi - (s - start) * tan
        }
    }
}

pub fn landmarks(params: &FactoryParams) -> Landmarks {
    let [g, f2, f3] = FLOOR_HEIGHTS;
    let belt_lo = f3 + BELT_HEIGHT;
    Landmarks {
        floor3_robot_area: d(18.5, PLATFORM_TOP, 15.5),
        floor3_forklift_start: d(8.0, f3, 24.0),
        floor2_storage: d(20.0, f2, 15.1),
        ground_start: d(22.0, g, 10.0),
        dock_top: d(45.0, g + DOCK_HEIGHT, 0.5 * (DOOR_Z.0 + DOOR_Z.1)),
        truck_bed: truck_position(params.truck_docked)
            + d(0.5 * TRUCK_BED_LENGTH, DOCK_HEIGHT, 0.0),
        belt_start: d(21.0, PLATFORM_TOP + BELT_HEIGHT, TURNTABLE.z),
        belt_end: d(39.6, belt_lo, TURNTABLE.z),
        tunnel: d(TUNNEL_PACKER.x, belt_lo, TURNTABLE.z),
        pipes_near: d(42.0, f2, 21.5),
        pipes_far: d(42.0, f2, 14.0),
        worker_floor3: d(6.0, f3, 15.0),
        worker_ground: d(6.0, g, 10.0),
        floor_heights: FLOOR_HEIGHTS,
    }
}

// ---------------------------------------------------------------------------------------
// Tessellated solids

/// A hexahedron (corners ordered as for [`SceneBuilder::hexahedron`]) with each face split
/// into an `n` x `n` grid of quads, so machines can weigh as much as real CAD exports.
/// Each face is wound so that (p1 - p0) x (p2 - p0) points away from the solid's centre,
/// which is outward for every convex hexahedron whatever order its corners came in.
pub fn tessellated_hexahedron(b: &mut SceneBuilder, name: &str, role: Role, c: [DVec3; 8], n: u32) {
    const FACES: [[usize; 4]; 6] = [
        [0, 1, 2, 3],
        [4, 5, 6, 7],
        [0, 1, 5, 4],
        [1, 2, 6, 5],
        [2, 3, 7, 6],
        [3, 0, 4, 7],
    ];
    let n = n.max(1);
    let centre = c.iter().copied().sum::<DVec3>() / 8.0;
    for f in FACES {
        let q = f.map(|i| c[i]);
        // Diagonal cross product: the winding q0 -> q1 -> q2 -> q3, even for a face with a
        // collapsed edge.
        let normal = (q[2] - q[0]).cross(q[3] - q[1]);
        if normal.length_squared() <= 1e-24 {
            continue;
        }
        let fc = (q[0] + q[1] + q[2] + q[3]) * 0.25;
        let outward = normal.dot(fc - centre) >= 0.0;
        let at = |i: u32, j: u32| {
            let (s, t) = (i as f64 / n as f64, j as f64 / n as f64);
            q[0] * ((1.0 - s) * (1.0 - t))
                + q[1] * (s * (1.0 - t))
                + q[2] * (s * t)
                + q[3] * ((1.0 - s) * t)
        };
        for i in 0..n {
            for j in 0..n {
                let (p00, p10, p11, p01) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                let quad = if outward {
                    [p00, p10, p11, p01]
                } else {
                    [p00, p01, p11, p10]
                };
                b.quad(name, role, quad);
            }
        }
    }
}

/// Axis-aligned box with every face an `n` x `n` grid: 12 n² triangles.
pub fn tessellated_cuboid(
    b: &mut SceneBuilder,
    name: &str,
    role: Role,
    min: DVec3,
    max: DVec3,
    n: u32,
) {
    let (a, z) = (min, max);
    tessellated_hexahedron(
        b,
        name,
        role,
        [
            d(a.x, a.y, a.z),
            d(z.x, a.y, a.z),
            d(z.x, a.y, z.z),
            d(a.x, a.y, z.z),
            d(a.x, z.y, a.z),
            d(z.x, z.y, a.z),
            d(z.x, z.y, z.z),
            d(a.x, z.y, z.z),
        ],
        n,
    );
}

/// Closed `sides`-gon prism (a cylinder stand-in) from `base` along `axis`, its mantle cut
/// into `segments` rings: 2 · sides · segments + 2 · sides triangles. With a horizontal axis
/// and `sides` a multiple of 4 a corner lies exactly `radius` below the axis, so pipes and
/// wheels have an exact underside.
#[allow(clippy::too_many_arguments)]
pub fn prism(
    b: &mut SceneBuilder,
    name: &str,
    role: Role,
    base: DVec3,
    axis: DVec3,
    radius: f64,
    sides: u32,
    segments: u32,
) {
    let (sides, segments) = (sides.max(3), segments.max(1));
    let a = axis.normalize();
    let u = (if a.y.abs() < 0.9 {
        a.cross(DVec3::Y)
    } else {
        a.cross(DVec3::X)
    })
    .normalize();
    // (u, v, a) is right-handed, so increasing angle runs counter-clockwise seen from +a.
    let v = a.cross(u);
    let ring = |k: u32, s: u32| {
        let th = TAU * (k % sides) as f64 / sides as f64;
        base + axis * (s as f64 / segments as f64) + (u * th.cos() + v * th.sin()) * radius
    };
    let top = base + axis;
    for k in 0..sides {
        for s in 0..segments {
            b.quad(
                name,
                role,
                [
                    ring(k, s),
                    ring(k + 1, s),
                    ring(k + 1, s + 1),
                    ring(k, s + 1),
                ],
            );
        }
        // Caps as quads with a repeated corner: the builder drops the empty half.
        let (p0, p1) = (ring(k, 0), ring(k + 1, 0));
        b.quad(name, role, [base, p1, p0, p0]);
        let (t0, t1) = (ring(k, segments), ring(k + 1, segments));
        b.quad(name, role, [top, t0, t1, t1]);
    }
}

/// A box from `p0` to `p1` in a vertical xy-plane (z = 0), `thick` across in that plane
/// and `width` along z: robot arm links are rarely axis-aligned.
#[allow(clippy::too_many_arguments)]
fn beam(
    b: &mut SceneBuilder,
    name: &str,
    role: Role,
    p0: DVec3,
    p1: DVec3,
    thick: f64,
    width: f64,
    n: u32,
) {
    let dir = p1 - p0;
    let across = d(-dir.y, dir.x, 0.0).normalize() * (0.5 * thick);
    let side = d(0.0, 0.0, 0.5 * width);
    tessellated_hexahedron(
        b,
        name,
        role,
        [
            p0 - across - side,
            p1 - across - side,
            p1 - across + side,
            p0 - across + side,
            p0 + across - side,
            p1 + across - side,
            p1 + across + side,
            p0 + across + side,
        ],
        n,
    );
}

// ---------------------------------------------------------------------------------------
// The building (static)

/// A floor slab over a rectangle minus rectangular openings `[x0, x1, z0, z1]`, as a few
/// solid cuboids: openings must be true holes, not thin covers, for the levels below.
fn slab_with_holes(
    b: &mut SceneBuilder,
    name: &str,
    (x0, x1): (f64, f64),
    (z0, z1): (f64, f64),
    (y0, y1): (f64, f64),
    holes: &[[f64; 4]],
) {
    let mut xs = vec![x0, x1];
    let mut zs = vec![z0, z1];
    for h in holes {
        xs.extend([h[0].clamp(x0, x1), h[1].clamp(x0, x1)]);
        zs.extend([h[2].clamp(z0, z1), h[3].clamp(z0, z1)]);
    }
    for v in [&mut xs, &mut zs] {
        v.sort_by(f64::total_cmp);
        v.dedup_by(|p, q| (*p - *q).abs() < 1e-9);
    }
    let open = |x: f64, z: f64| {
        holes
            .iter()
            .any(|h| x > h[0] && x < h[1] && z > h[2] && z < h[3])
    };
    for zw in zs.windows(2) {
        let zm = 0.5 * (zw[0] + zw[1]);
        let mut start: Option<f64> = None;
        for xw in xs.windows(2) {
            let solid = !open(0.5 * (xw[0] + xw[1]), zm);
            match (solid, start) {
                (true, None) => start = Some(xw[0]),
                (false, Some(s)) => {
                    b.cuboid(name, Role::Floor, d(s, y0, zw[0]), d(xw[0], y1, zw[1]));
                    start = None;
                }
                _ => {}
            }
        }
        if let Some(s) = start {
            b.cuboid(name, Role::Floor, d(s, y0, zw[0]), d(x1, y1, zw[1]));
        }
    }
}

/// One straight flight of solid steps from `base`, climbing from `y_start` along +z
/// (`dir` = 1) or -z (`dir` = -1) from `z_start`.
fn flight(
    b: &mut SceneBuilder,
    name: &str,
    (x0, x1): (f64, f64),
    z_start: f64,
    dir: f64,
    (base, y_start): (f64, f64),
) {
    for k in 0..STEPS_PER_FLIGHT {
        let za = z_start + dir * TREAD * k as f64;
        let zb = za + dir * TREAD;
        b.cuboid(
            name,
            Role::Static,
            d(x0, base, za.min(zb)),
            d(x1, y_start + RISER * (k + 1) as f64, za.max(zb)),
        );
    }
}

/// Two flights and a landing per storey. The flights are only 1.5 m wide, and the second
/// one arrives flush with the upper slab at the stairwell's south edge.
fn stairs(b: &mut SceneBuilder) {
    for (i, name) in ["stairs_1", "stairs_2"].into_iter().enumerate() {
        let base = FLOOR_HEIGHTS[i];
        let z_land = STAIR_Z0[i] + STEPS_PER_FLIGHT as f64 * TREAD;
        let mid = base + STEPS_PER_FLIGHT as f64 * RISER;
        flight(
            b,
            name,
            (STAIR_X[0], STAIR_X[1]),
            STAIR_Z0[i],
            1.0,
            (base, base),
        );
        b.cuboid(
            name,
            Role::Static,
            d(STAIR_X[0], base, z_land),
            d(STAIR_X[2], mid, z_land + LANDING_DEPTH),
        );
        flight(b, name, (STAIR_X[1], STAIR_X[2]), z_land, -1.0, (base, mid));
    }
}

/// Guard rails along slab openings, left open where a ramp or a flight arrives.
fn railings(b: &mut SceneBuilder) {
    let [_, f2, f3] = FLOOR_HEIGHTS;
    let t = RAIL_THICKNESS;
    let (xa1, xb1) = (ramp_a_x1(), ramp_b_x1());
    let mut rail = |x: (f64, f64), z: (f64, f64), floor: f64| {
        b.cuboid(
            "railings",
            Role::Static,
            d(x.0, floor, z.0),
            d(x.1, floor + RAIL_HEIGHT, z.1),
        );
    };
    let za = RAMP_A_Z.1 + OPENING_MARGIN;
    rail((RAMP_A_X0 - t, xa1), (za, za + t), f2);
    rail((RAMP_A_X0 - t, RAMP_A_X0), (0.0, za), f2);
    let zb = RAMP_B_Z.0 - OPENING_MARGIN;
    rail((RAMP_B_X0, xb1 + t), (zb - t, zb), f3);
    rail((xb1, xb1 + t), (zb, HALL_Z), f3);
    for (i, floor) in [(0usize, f2), (1, f3)] {
        let [x0, xm, x1] = STAIR_X;
        let (z0, z1) = (STAIR_Z0[i], stair_end(i));
        rail((x0 - t, x1 + t), (z1, z1 + t), floor);
        rail((x1, x1 + t), (z0 - t, z1), floor);
        rail((x0 - t, x0), (z0 - t, z1), floor);
        // The south side is open where the second flight arrives (x xm..x1).
        rail((x0, xm - t), (z0 - t, z0), floor);
    }
}

/// Three pipes hung from the floor-3 slab across the floor-2 east bay.
fn pipes(b: &mut SceneBuilder) {
    let ceiling = FLOOR_HEIGHTS[2] - SLAB;
    for zc in PIPE_Z {
        prism(
            b,
            "pipes",
            Role::Static,
            d(PIPE_X.0, PIPE_UNDERSIDE + PIPE_RADIUS, zc),
            d(PIPE_X.1 - PIPE_X.0, 0.0, 0.0),
            PIPE_RADIUS,
            16,
            1,
        );
        for i in 0..6 {
            let x = 37.0 + 2.0 * i as f64;
            b.cuboid(
                "pipes",
                Role::Static,
                d(
                    x - 0.015,
                    PIPE_UNDERSIDE + 2.0 * PIPE_RADIUS - 0.05,
                    zc - 0.015,
                ),
                d(x + 0.015, ceiling, zc + 0.015),
            );
        }
    }
}

/// A rolling platform ladder: its platform is too low for a forklift, but people and low
/// vehicles pass between its legs (open on the x sides; the rungs close the z0 side).
fn step_ladder(b: &mut SceneBuilder) {
    let (name, s) = ("step_ladder", Role::Static);
    let (x0, z0) = LADDER_MIN;
    let (w, depth, leg, post) = (1.45, 1.65, 0.05, 0.04);
    let top = LADDER_PLATFORM;
    let corners = |size: f64| {
        [
            (x0, z0),
            (x0 + w - size, z0),
            (x0, z0 + depth - size),
            (x0 + w - size, z0 + depth - size),
        ]
    };
    for (x, z) in corners(leg) {
        b.cuboid(name, s, d(x, 0.0, z), d(x + leg, top, z + leg));
    }
    b.cuboid(name, s, d(x0, top, z0), d(x0 + w, top + 0.05, z0 + depth));
    for h in [0.45, 0.9, 1.35, 1.8] {
        b.cuboid(
            name,
            s,
            d(x0 + leg, h, z0),
            d(x0 + w - leg, h + 0.03, z0 + leg),
        );
    }
    let rail_top = top + 1.05;
    for (x, z) in corners(post) {
        b.cuboid(
            name,
            s,
            d(x, top + 0.05, z),
            d(x + post, rail_top, z + post),
        );
    }
    for z in [z0, z0 + depth - post] {
        b.cuboid(
            name,
            s,
            d(x0, rail_top - post, z),
            d(x0 + w, rail_top, z + post),
        );
    }
}

/// Everything that never moves: slabs, walls, roof, ramps, stairs, rails, pipes, ladder.
/// It does not depend on the detail level (floors are not tessellated).
fn building() -> SceneBuilder {
    let mut b = SceneBuilder::new();
    let [g, f2, f3] = FLOOR_HEIGHTS;
    let (xa1, xb1) = (ramp_a_x1(), ramp_b_x1());
    b.cuboid(
        "ground_floor",
        Role::Floor,
        d(-WALL, g - SLAB, -WALL),
        d(YARD_X, g, HALL_Z + WALL),
    );
    let stair_hole = |i: usize| [STAIR_X[0], STAIR_X[2], STAIR_Z0[i], stair_end(i)];
    let hole_a = [RAMP_A_X0, xa1, RAMP_A_Z.0, RAMP_A_Z.1 + OPENING_MARGIN];
    let hole_b = [RAMP_B_X0, xb1, RAMP_B_Z.0 - OPENING_MARGIN, RAMP_B_Z.1];
    let hall = ((0.0, HALL_X), (0.0, HALL_Z));
    slab_with_holes(
        &mut b,
        "floor_2",
        hall.0,
        hall.1,
        (f2 - SLAB, f2),
        &[hole_a, stair_hole(0)],
    );
    slab_with_holes(
        &mut b,
        "floor_3",
        hall.0,
        hall.1,
        (f3 - SLAB, f3),
        &[hole_b, stair_hole(1)],
    );
    b.cuboid(
        "roof",
        Role::Static,
        d(-WALL, ROOF, -WALL),
        d(HALL_X + WALL, ROOF + SLAB, HALL_Z + WALL),
    );
    let w = Role::Wall;
    b.cuboid("walls", w, d(-WALL, g, -WALL), d(HALL_X + WALL, ROOF, 0.0));
    b.cuboid(
        "walls",
        w,
        d(-WALL, g, HALL_Z),
        d(HALL_X + WALL, ROOF, HALL_Z + WALL),
    );
    b.cuboid("walls", w, d(-WALL, g, 0.0), d(0.0, ROOF, HALL_Z));
    b.cuboid(
        "walls",
        w,
        d(HALL_X, g, 0.0),
        d(HALL_X + WALL, ROOF, DOOR_Z.0),
    );
    b.cuboid(
        "walls",
        w,
        d(HALL_X, g, DOOR_Z.1),
        d(HALL_X + WALL, ROOF, HALL_Z),
    );
    b.cuboid(
        "walls",
        w,
        d(HALL_X, DOOR_TOP, DOOR_Z.0),
        d(HALL_X + WALL, ROOF, DOOR_Z.1),
    );
    // Ramp tops and bottoms carry exactly the slab heights: flush joins, no step.
    b.ramp("ramp_a", (RAMP_A_X0, xa1), RAMP_A_Z, (g, f2), g, true);
    b.ramp("ramp_b", (RAMP_B_X0, xb1), RAMP_B_Z, (f3, f2), f2, true);
    b.cuboid(
        "platform",
        Role::Floor,
        d(PLATFORM_X.0, f3, PLATFORM_Z.0),
        d(PLATFORM_X.1, PLATFORM_TOP, PLATFORM_Z.1),
    );
    b.ramp(
        "platform_ramp",
        (PLATFORM_X.0 - ramp_run(PLATFORM_RISE), PLATFORM_X.0),
        PLATFORM_RAMP_Z,
        (f3, PLATFORM_TOP),
        f3,
        true,
    );
    let dock_top = g + DOCK_HEIGHT;
    b.cuboid(
        "dock",
        Role::Floor,
        d(DOCK_X.0, g, DOCK_Z.0),
        d(DOCK_X.1, dock_top, DOCK_Z.1),
    );
    // The lip fills the door so the bed of a docked truck meets the dock edge directly.
    b.cuboid(
        "dock",
        Role::Floor,
        d(HALL_X, g, DOOR_Z.0),
        d(HALL_X + WALL, dock_top, DOOR_Z.1),
    );
    b.ramp(
        "dock_ramp",
        (DOCK_X.0 - ramp_run(DOCK_HEIGHT), DOCK_X.0),
        DOOR_Z,
        (g, dock_top),
        g,
        true,
    );
    stairs(&mut b);
    railings(&mut b);
    pipes(&mut b);
    step_ladder(&mut b);
    b
}

// ---------------------------------------------------------------------------------------
// Movable objects, each built in its own local coordinates

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Robot,
    Turntable,
    Belt1,
    Belt2,
    TunnelPacker,
    GroundConveyor,
    GroundPacker,
    Rack,
    Truck,
}

#[derive(Debug, Clone, Copy)]
struct Placed {
    name: &'static str,
    role: Role,
    kind: Kind,
    position: DVec3,
    rotation_y_deg: f64,
}

fn movables(params: &FactoryParams) -> Vec<Placed> {
    let at = |name: &'static str, role: Role, kind: Kind, position: DVec3| Placed {
        name,
        role,
        kind,
        position,
        rotation_y_deg: 0.0,
    };
    let mut v = vec![
        at("robot_1", Role::Robot, Kind::Robot, ROBOT_1),
        // Same mesh turned so its arm points +z, over the start of belt 2.
        Placed {
            rotation_y_deg: -90.0,
            ..at("robot_2", Role::Robot, Kind::Robot, ROBOT_2)
        },
        at("turntable", Role::Conveyor, Kind::Turntable, TURNTABLE),
        at("belt_1", Role::Conveyor, Kind::Belt1, TURNTABLE),
        at("belt_2", Role::Conveyor, Kind::Belt2, TURNTABLE),
        at(
            "packer_f3",
            Role::Machine,
            Kind::TunnelPacker,
            TUNNEL_PACKER,
        ),
        at(
            "conveyor_g1",
            Role::Conveyor,
            Kind::GroundConveyor,
            d(12.0, 0.0, 24.0),
        ),
        at(
            "conveyor_g2",
            Role::Conveyor,
            Kind::GroundConveyor,
            d(12.0, 0.0, 27.0),
        ),
        at(
            "packer_g1",
            Role::Machine,
            Kind::GroundPacker,
            d(26.0, 0.0, 24.0),
        ),
        at(
            "packer_g2",
            Role::Machine,
            Kind::GroundPacker,
            d(26.0, 0.0, 27.0),
        ),
    ];
    for (name, z) in RACKS {
        v.push(at(
            name,
            Role::Shelf,
            Kind::Rack,
            d(RACK_X0, FLOOR_HEIGHTS[1], z),
        ));
    }
    v.push(at(
        "truck",
        Role::Truck,
        Kind::Truck,
        truck_position(params.truck_docked),
    ));
    v
}

/// The same placement `Layout::to_scene` applies, so `factory()` and the written layout agree.
fn place(p: DVec3, position: DVec3, rotation_y_deg: f64) -> DVec3 {
    let (s, c) = rotation_y_deg.to_radians().sin_cos();
    DVec3::new(c * p.x + s * p.z, p.y, -s * p.x + c * p.z) + position
}

fn movable_mesh(m: &Placed, detail: u32) -> SceneBuilder {
    let mut b = SceneBuilder::new();
    let n = detail.max(1);
    match m.kind {
        Kind::Robot => robot(&mut b, m.name, n),
        Kind::Turntable => turntable(&mut b, m.name, n),
        Kind::Belt1 => belt_1(&mut b, m.name, m.position, n),
        Kind::Belt2 => belt_2(&mut b, m.name, m.position, n),
        Kind::TunnelPacker => tunnel_packer(&mut b, m.name, n),
        Kind::GroundConveyor => ground_conveyor(&mut b, m.name, n),
        Kind::GroundPacker => ground_packer(&mut b, m.name, n),
        Kind::Rack => rack(&mut b, m.name, n),
        Kind::Truck => truck(&mut b, m.name, n),
    }
    b
}

/// Welding robot, base centre at the origin, arm reaching +x over the start of its belt.
/// The torch stays 0.6 m above the belt surface so packets pass beneath.
fn robot(b: &mut SceneBuilder, name: &str, n: u32) {
    let r = Role::Robot;
    prism(
        b,
        name,
        r,
        DVec3::ZERO,
        d(0.0, 0.5, 0.0),
        0.45,
        16 * n,
        2 * n,
    );
    tessellated_cuboid(b, name, r, d(-0.3, 0.5, -0.3), d(0.3, 1.0, 0.3), 2 * n);
    prism(
        b,
        name,
        r,
        d(0.1, 1.05, -0.25),
        d(0.0, 0.0, 0.5),
        0.15,
        12 * n,
        n,
    );
    beam(
        b,
        name,
        r,
        d(0.1, 1.05, 0.0),
        d(-0.1, 1.9, 0.0),
        0.22,
        0.2,
        2 * n,
    );
    prism(
        b,
        name,
        r,
        d(-0.1, 1.9, -0.15),
        d(0.0, 0.0, 0.3),
        0.12,
        12 * n,
        n,
    );
    beam(
        b,
        name,
        r,
        d(-0.1, 1.9, 0.0),
        d(1.1, 1.75, 0.0),
        0.16,
        0.16,
        2 * n,
    );
    tessellated_cuboid(b, name, r, d(1.05, 1.65, -0.08), d(1.2, 1.85, 0.08), n);
    prism(
        b,
        name,
        r,
        d(1.15, 1.7, 0.0),
        d(0.15, -0.18, 0.0),
        0.035,
        8 * n,
        2 * n,
    );
    // Controller cabinet beside the robot, away from its belt.
    tessellated_cuboid(b, name, r, d(-0.4, 0.0, -1.2), d(0.4, 1.6, -0.7), 2 * n);
}

/// Round turntable where the belts cross; its top is flush with both belts.
fn turntable(b: &mut SceneBuilder, name: &str, n: u32) {
    let r = Role::Conveyor;
    let under = BELT_HEIGHT - BELT_THICKNESS;
    prism(
        b,
        name,
        r,
        d(0.0, under, 0.0),
        d(0.0, BELT_THICKNESS, 0.0),
        TURNTABLE_RADIUS,
        24 * n,
        n,
    );
    prism(
        b,
        name,
        r,
        DVec3::ZERO,
        d(0.0, under, 0.0),
        0.12,
        12 * n,
        2 * n,
    );
}

/// A straight conveyor line along x (`along_x`) or z: belt pieces between stations `s`,
/// whose surface height follows `top`, on leg pairs standing on `floor`.
struct BeltLine<'a> {
    along_x: bool,
    /// Belt centre across its direction (z for a line along x, else x).
    cross: f64,
    pieces: &'a [(f64, f64)],
    legs: &'a [f64],
    top: &'a dyn Fn(f64) -> f64,
    floor: &'a dyn Fn(f64) -> f64,
}

/// Emits a conveyor line given in coordinates whose zero is `origin` in the mesh. The belt
/// is its own solid slab with legs inside its edges, so its rim is a drop all round.
fn belt_line(b: &mut SceneBuilder, name: &str, line: &BeltLine, origin: DVec3, n: u32) {
    let role = Role::Conveyor;
    let at = |s: f64, y: f64, t: f64| {
        let p = if line.along_x {
            d(s, y, line.cross + t)
        } else {
            d(line.cross + t, y, s)
        };
        p - origin
    };
    let block = |b: &mut SceneBuilder, s: (f64, f64), y: (f64, f64), t: (f64, f64)| {
        let (p, q) = (at(s.0, y.0, t.0), at(s.1, y.1, t.1));
        tessellated_cuboid(b, name, role, p.min(q), p.max(q), n);
    };
    let hw = 0.5 * BELT_WIDTH;
    for &(s0, s1) in line.pieces {
        let (h0, h1) = ((line.top)(s0), (line.top)(s1));
        let (l0, l1) = (h0 - BELT_THICKNESS, h1 - BELT_THICKNESS);
        tessellated_hexahedron(
            b,
            name,
            role,
            [
                at(s0, l0, -hw),
                at(s1, l1, -hw),
                at(s1, l1, hw),
                at(s0, l0, hw),
                at(s0, h0, -hw),
                at(s1, h1, -hw),
                at(s1, h1, hw),
                at(s0, h0, hw),
            ],
            2 * n,
        );
    }
    for &s in line.legs {
        let floor = (line.floor)(s);
        // Reaching 2 cm into the belt covers the slope of an inclined belt over the leg.
        let leg_top = (line.top)(s) - BELT_THICKNESS + 0.02;
        let h = 0.5 * LEG;
        for t in [-LEG_OFFSET, LEG_OFFSET] {
            block(b, (s - h, s + h), (floor, leg_top), (t - h, t + h));
        }
        block(
            b,
            (s - 0.02, s + 0.02),
            (floor + 0.25, floor + 0.3),
            (-0.25, 0.25),
        );
    }
}

/// Belt 1: from robot 1 east across the turntable, down off the platform and through the
/// packaging machine.
fn belt_1(b: &mut SceneBuilder, name: &str, origin: DVec3, n: u32) {
    let down = BELT_1_DOWN;
    let end = incline_end(down);
    let top = belt_profile(down);
    let floor = |x: f64| {
        if x < PLATFORM_X.1 {
            PLATFORM_TOP
        } else {
            FLOOR_HEIGHTS[2]
        }
    };
    // Belt ends reach 0.5 m from the turntable centre: inside its rim, so no gap.
    let pieces = [
        (20.4, TURNTABLE.x - 0.5),
        (TURNTABLE.x + 0.5, down),
        (down, end),
        (end, 40.5),
    ];
    // No legs inside the packaging machine (x 35..38) or at the platform edge (x 30).
    let legs = [
        21.0, 22.6, 24.1, 26.0, 27.5, 29.0, 31.0, 32.5, 34.0, 39.0, 40.2,
    ];
    let line = BeltLine {
        along_x: true,
        cross: TURNTABLE.z,
        pieces: &pieces,
        legs: &legs,
        top: &top,
        floor: &floor,
    };
    belt_line(b, name, &line, origin, n);
}

/// Belt 2: from robot 2 north across the turntable, then down off the platform to floor 3.
fn belt_2(b: &mut SceneBuilder, name: &str, origin: DVec3, n: u32) {
    let down = BELT_2_DOWN;
    let end = incline_end(down);
    let top = belt_profile(down);
    let floor = |z: f64| {
        if z < PLATFORM_Z.1 {
            PLATFORM_TOP
        } else {
            FLOOR_HEIGHTS[2]
        }
    };
    let pieces = [
        (7.8, TURNTABLE.z - 0.5),
        (TURNTABLE.z + 0.5, down),
        (down, end),
        (end, 22.5),
    ];
    let legs = [8.3, 9.9, 11.1, 13.0, 14.5, 16.0, 17.4, 19.0, 20.5, 22.2];
    let line = BeltLine {
        along_x: false,
        cross: TURNTABLE.x,
        pieces: &pieces,
        legs: &legs,
        top: &top,
        floor: &floor,
    };
    belt_line(b, name, &line, origin, n);
}

/// Packaging machine built as a portal: belt 1 runs through its 0.9 m wide tunnel with
/// 0.15 m to spare on either side and [`TUNNEL_CLEARANCE`] above.
fn tunnel_packer(b: &mut SceneBuilder, name: &str, n: u32) {
    let r = Role::Machine;
    let roof = BELT_HEIGHT + TUNNEL_CLEARANCE;
    let (half_len, half_depth, half_tunnel) = (1.5, 1.25, 0.45);
    tessellated_cuboid(
        b,
        name,
        r,
        d(-half_len, 0.0, -half_depth),
        d(half_len, roof, -half_tunnel),
        2 * n,
    );
    tessellated_cuboid(
        b,
        name,
        r,
        d(-half_len, 0.0, half_tunnel),
        d(half_len, roof, half_depth),
        2 * n,
    );
    tessellated_cuboid(
        b,
        name,
        r,
        d(-half_len, roof, -half_depth),
        d(half_len, roof + 0.8, half_depth),
        2 * n,
    );
    tessellated_cuboid(
        b,
        name,
        r,
        d(-0.5, 0.6, half_depth),
        d(0.5, 1.6, half_depth + 0.2),
        n,
    );
}

/// Ground-floor feeder conveyor, 12.3 m along +x from its origin.
fn ground_conveyor(b: &mut SceneBuilder, name: &str, n: u32) {
    let pieces = [(0.0, 12.3)];
    let legs = [0.5, 2.0, 3.5, 5.0, 6.5, 8.0, 9.5, 11.0, 12.0];
    let top = |_: f64| BELT_HEIGHT;
    let floor = |_: f64| 0.0;
    let line = BeltLine {
        along_x: true,
        cross: 0.0,
        pieces: &pieces,
        legs: &legs,
        top: &top,
        floor: &floor,
    };
    belt_line(b, name, &line, DVec3::ZERO, n);
}

/// Ground-floor packaging machine: body, hopper, control panel.
fn ground_packer(b: &mut SceneBuilder, name: &str, n: u32) {
    let r = Role::Machine;
    tessellated_cuboid(b, name, r, d(-1.5, 0.0, -1.0), d(1.5, 2.0, 1.0), 3 * n);
    tessellated_cuboid(b, name, r, d(-1.0, 2.0, -0.6), d(1.0, 2.6, 0.6), 2 * n);
    tessellated_cuboid(b, name, r, d(1.5, 0.8, -0.5), d(1.7, 1.6, 0.5), n);
}

/// Single-depth pallet rack from its min corner: 10 bays, upright frames and three decks.
fn rack(b: &mut SceneBuilder, name: &str, n: u32) {
    let r = Role::Shelf;
    let pitch = (RACK_LENGTH - RACK_POST) / RACK_BAYS as f64;
    for i in 0..=RACK_BAYS {
        let x = pitch * i as f64;
        for z in [0.0, RACK_DEPTH - RACK_POST] {
            tessellated_cuboid(
                b,
                name,
                r,
                d(x, 0.0, z),
                d(x + RACK_POST, RACK_HEIGHT, z + RACK_POST),
                n,
            );
        }
        tessellated_cuboid(
            b,
            name,
            r,
            d(x, 1.8, RACK_POST),
            d(x + RACK_POST, 1.85, RACK_DEPTH - RACK_POST),
            n,
        );
    }
    for i in 0..RACK_BAYS {
        let x = pitch * i as f64;
        for y in RACK_LEVELS {
            tessellated_cuboid(
                b,
                name,
                r,
                d(x + RACK_POST, y, 0.0),
                d(x + pitch, y + 0.05, RACK_DEPTH),
                n,
            );
        }
    }
}

/// Box truck from its rear-bottom-centre, pointing +x: the open rear of the box body lets a
/// forklift drive straight from the dock onto the bed.
fn truck(b: &mut SceneBuilder, name: &str, n: u32) {
    let r = Role::Truck;
    let (len, hw, wall) = (TRUCK_BED_LENGTH, 0.5 * TRUCK_WIDTH, 0.08);
    let (bed, roof) = (DOCK_HEIGHT, DOCK_HEIGHT + TRUCK_CLEAR_HEIGHT);
    // Load bed floor, side walls, front wall and roof of the box body.
    tessellated_cuboid(b, name, r, d(0.0, bed - 0.15, -hw), d(len, bed, hw), 3 * n);
    tessellated_cuboid(
        b,
        name,
        r,
        d(0.0, bed, -hw),
        d(len, roof, -hw + wall),
        3 * n,
    );
    tessellated_cuboid(b, name, r, d(0.0, bed, hw - wall), d(len, roof, hw), 3 * n);
    tessellated_cuboid(
        b,
        name,
        r,
        d(len - wall, bed, -hw + wall),
        d(len, roof, hw - wall),
        2 * n,
    );
    tessellated_cuboid(
        b,
        name,
        r,
        d(0.0, roof, -hw),
        d(len, roof + 0.08, hw),
        3 * n,
    );
    // Chassis beams, cab, bumper and rear underride bar.
    for z in [-0.8, 0.6] {
        tessellated_cuboid(
            b,
            name,
            r,
            d(0.3, 0.75, z),
            d(9.9, bed - 0.15, z + 0.2),
            2 * n,
        );
    }
    tessellated_cuboid(b, name, r, d(7.4, bed - 0.15, -hw), d(9.9, 3.2, hw), 4 * n);
    tessellated_cuboid(b, name, r, d(9.9, 0.45, -1.2), d(10.1, 0.85, 1.2), n);
    tessellated_cuboid(b, name, r, d(0.2, 0.45, -1.0), d(0.3, 0.75, 1.0), n);
    for x in [1.6, 2.7, 8.6] {
        for z in [0.85, -1.2] {
            prism(b, name, r, d(x, 0.5, z), d(0.0, 0.0, 0.35), 0.5, 16 * n, n);
        }
    }
}

// ---------------------------------------------------------------------------------------
// Public entry points

/// The factory as one builder, every object in world coordinates.
pub fn factory(params: &FactoryParams) -> SceneBuilder {
    let mut b = building();
    for m in movables(params) {
        let triangles = movable_mesh(&m, params.detail)
            .objects
            .into_iter()
            .flat_map(|o| o.triangles)
            .map(|t| t.map(|p| place(p, m.position, m.rotation_y_deg)))
            .collect();
        b.objects.push(WorldObject {
            name: m.name.to_string(),
            role: m.role,
            triangles,
        });
    }
    b
}

pub fn triangle_count(params: &FactoryParams) -> usize {
    factory(params)
        .objects
        .iter()
        .map(|o| o.triangles.len())
        .sum()
}

/// Writes `dir/factory.toml` and `dir/meshes/*.obj`: one mesh per movable object in its
/// own coordinates, placed by the layout, and `building.obj` with all static geometry.
pub fn write_assets(dir: &Path, params: &FactoryParams) -> std::io::Result<()> {
    let meshes = dir.join("meshes");
    std::fs::create_dir_all(&meshes)?;
    crate::io::write_atomic(&meshes.join("building.obj"), building().to_obj().as_bytes())?;
    let mut objects = vec![LayoutObject {
        name: "building".into(),
        mesh: PathBuf::from("meshes/building.obj"),
        role: Role::Static,
        position: [0.0; 3],
        rotation_y_deg: 0.0,
    }];
    for m in movables(params) {
        let mesh = movable_mesh(&m, params.detail);
        crate::io::write_atomic(
            &meshes.join(format!("{}.obj", m.name)),
            mesh.to_obj().as_bytes(),
        )?;
        objects.push(LayoutObject {
            name: m.name.to_string(),
            mesh: PathBuf::from(format!("meshes/{}.obj", m.name)),
            role: m.role,
            position: m.position.to_array(),
            rotation_y_deg: m.rotation_y_deg,
        });
    }
    let lm = landmarks(params);
    let vehicle = |name: &str, class: Preset, home: DVec3| LayoutVehicle {
        name: name.to_string(),
        class,
        height: None,
        width: None,
        length: None,
        max_slope_deg: None,
        max_step: None,
        speed: None,
        up: None,
        home: Some(home.to_array()),
        load_time: Some(match class {
            Preset::Packet => 0.0,
            Preset::Worker => 5.0,
            _ => 15.0,
        }),
        unload_time: Some(match class {
            Preset::Packet => 0.0,
            Preset::Worker => 5.0,
            _ => 15.0,
        }),
    };
    let layout = Layout {
        objects,
        vehicles: vec![
            vehicle("forklift_1", Preset::Forklift, lm.floor3_forklift_start),
            vehicle("forklift_2", Preset::Forklift, lm.floor2_storage),
            vehicle("worker_1", Preset::Worker, lm.worker_floor3),
            vehicle("packet", Preset::Packet, lm.belt_start),
            vehicle("agv_1", Preset::Agv, d(24.0, FLOOR_HEIGHTS[0], 11.0)),
        ],
        stations: scenario_stations(&lm),
        connections: scenario_connections(),
        path: PathBuf::new(),
    };
    layout.save(&dir.join("factory.toml"))
}

/// The paper's material flow: welding robots on floor 3 make work pieces, the belt carries
/// them through the packaging machine, forklifts take packed goods to the racks on floor 2
/// and from there down into the truck; a worker fetches rush orders by the stairs.
fn scenario_stations(lm: &Landmarks) -> Vec<crate::sim::Station> {
    use crate::sim::{Dist, Station, StationKind};
    let st = |name: &str, kind, p: DVec3| Station {
        name: name.into(),
        kind,
        position: p.to_array(),
        interval: None,
        times: Vec::new(),
        process: None,
        capacity: 1,
        input_buffer: None,
        output_buffer: None,
        pickup: None,
    };
    let [g, _, f3] = FLOOR_HEIGHTS;
    vec![
        Station {
            interval: Some(Dist::Exponential { mean: 300.0 }),
            output_buffer: Some(4),
            ..st("welding_robots", StationKind::Source, lm.belt_start)
        },
        Station {
            process: Some(Dist::Uniform {
                min: 30.0,
                max: 50.0,
            }),
            // Packets arrive on the belt; forklifts collect on the floor past its end.
            pickup: Some([42.5, f3, 12.0]),
            ..st("packaging", StationKind::Machine, lm.belt_end)
        },
        Station {
            process: Some(Dist::Fixed { value: 0.0 }),
            capacity: 40,
            ..st("interim_storage", StationKind::Machine, lm.floor2_storage)
        },
        st("truck", StationKind::Sink, lm.truck_bed),
        Station {
            interval: Some(Dist::Exponential { mean: 1800.0 }),
            ..st("rush_orders", StationKind::Source, d(6.0, f3, 24.0))
        },
        st("rush_desk", StationKind::Sink, d(6.0, g, 10.0)),
    ]
}

fn scenario_connections() -> Vec<crate::sim::Connection> {
    use crate::sim::Connection;
    let c = |from: &str, to: &str, v: &[&str]| Connection {
        from: from.into(),
        to: to.into(),
        vehicles: v.iter().map(|s| s.to_string()).collect(),
    };
    vec![
        c("welding_robots", "packaging", &["packet"]),
        c(
            "packaging",
            "interim_storage",
            &["forklift_1", "forklift_2"],
        ),
        c("interim_storage", "truck", &["forklift_1", "forklift_2"]),
        c("rush_orders", "rush_desk", &["worker_1"]),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::surface::{driving_surface, snap_point};
    use crate::vehicle::VehicleClass;
    use crate::voxel::{Resolution, VoxelParams, Voxels, voxelize};

    fn faces_outward(b: &SceneBuilder, centre: DVec3) -> bool {
        b.objects.iter().flat_map(|o| &o.triangles).all(|t| {
            let n = (t[1] - t[0]).cross(t[2] - t[0]);
            n.dot((t[0] + t[1] + t[2]) / 3.0 - centre) > 0.0
        })
    }

    #[test]
    fn tessellated_solids_face_outward() {
        let mut b = SceneBuilder::new();
        tessellated_cuboid(
            &mut b,
            "box",
            Role::Machine,
            d(1.0, 2.0, 3.0),
            d(2.0, 2.5, 5.0),
            3,
        );
        assert_eq!(b.objects[0].triangles.len(), 12 * 9);
        assert!(faces_outward(&b, d(1.5, 2.25, 4.0)));
        for axis in [d(0.3, 0.0, 0.4), d(0.0, 1.0, 0.0), d(0.0, -0.5, 0.1)] {
            let mut b = SceneBuilder::new();
            prism(
                &mut b,
                "p",
                Role::Machine,
                d(0.0, 1.0, 0.0),
                axis,
                0.2,
                12,
                3,
            );
            assert_eq!(b.objects[0].triangles.len(), 2 * 12 * 3 + 2 * 12);
            assert!(faces_outward(&b, d(0.0, 1.0, 0.0) + axis * 0.5));
        }
        let mut b = SceneBuilder::new();
        beam(
            &mut b,
            "arm",
            Role::Robot,
            d(0.0, 0.0, 0.0),
            d(1.0, 0.7, 0.0),
            0.2,
            0.3,
            2,
        );
        assert!(faces_outward(&b, d(0.5, 0.35, 0.0)));
    }

    #[test]
    fn triangle_counts_follow_the_documented_formula() {
        for detail in [1u32, 2] {
            let n = detail as usize;
            let p = FactoryParams {
                detail,
                truck_docked: true,
            };
            assert_eq!(triangle_count(&p), 7932 * n * n + 456 * n + 1544);
        }
        let bench = triangle_count(&FactoryParams {
            detail: BENCHMARK_DETAIL,
            truck_docked: true,
        });
        assert!((615_344..=700_000).contains(&bench), "{bench}");
    }

    #[test]
    fn written_layout_reproduces_the_scene() {
        let dir = std::env::temp_dir().join(format!("driveway_factory_{}", std::process::id()));
        let p = FactoryParams::default();
        write_assets(&dir, &p).unwrap();
        let layout = Layout::load(&dir.join("factory.toml")).unwrap();
        assert_eq!(layout.vehicles.len(), 5);
        let loaded = layout.to_scene().unwrap();
        let direct = factory(&p).build();
        assert_eq!(loaded.triangles.len(), direct.triangles.len());
        assert!((loaded.origin - direct.origin).abs().max_element() < 1e-4);
        let (lo, hi) = (loaded.local_bounds(), direct.local_bounds());
        assert!((lo.1 - hi.1).abs().max_element() < 1e-3);
        let _ = std::fs::remove_dir_all(&dir);
    }

    fn voxels(p: &FactoryParams) -> Voxels {
        let scene = factory(p).build();
        let (_, hi) = scene.local_bounds();
        let params = VoxelParams::resolve(Resolution::Cell(0.1), None, hi).unwrap();
        voxelize(&scene, &params, false)
    }

    /// Whether the class, grown from `seed`, reaches each point (within snapping distance).
    fn reached(vox: &Voxels, class: &VehicleClass, seed: DVec3, points: &[DVec3]) -> Vec<bool> {
        let s = driving_surface(vox, class, seed)
            .unwrap_or_else(|e| panic!("{} at {seed}: {e}", class.name));
        points
            .iter()
            .map(|p| snap_point(vox, vox.to_local(*p), |i| s.reached[i]).is_ok())
            .collect()
    }

    #[test]
    fn forklift_route_from_robots_to_truck() {
        let p = FactoryParams::default();
        let (lm, vox) = (landmarks(&p), voxels(&p));
        let fork = Preset::Forklift.class();
        let points = [
            lm.floor3_robot_area,
            lm.floor2_storage,
            lm.pipes_near,
            lm.pipes_far,
            lm.ground_start,
            lm.dock_top,
            lm.truck_bed,
        ];
        assert_eq!(
            reached(&vox, &fork, lm.floor3_forklift_start, &points),
            vec![true; points.len()]
        );
        let away = FactoryParams {
            truck_docked: false,
            ..p
        };
        let moved = landmarks(&away).truck_bed;
        assert_eq!(
            reached(&voxels(&away), &fork, lm.dock_top, &[moved]),
            vec![false]
        );
    }

    #[test]
    fn pipes_stop_tall_vehicles_only() {
        let p = FactoryParams::default();
        let (lm, vox) = (landmarks(&p), voxels(&p));
        let under = d(42.0, FLOOR_HEIGHTS[1], PIPE_Z[1]);
        let mut tall = Preset::Forklift.class();
        tall.height = 2.2;
        assert_eq!(
            reached(&vox, &tall, lm.pipes_near, &[under, lm.pipes_far]),
            vec![false, true]
        );
        tall.height = 1.8;
        assert_eq!(
            reached(&vox, &tall, lm.pipes_near, &[under, lm.pipes_far]),
            vec![true, true]
        );
    }

    #[test]
    fn stairs_are_for_workers_and_belts_hold_packets() {
        let p = FactoryParams::default();
        let (lm, vox) = (landmarks(&p), voxels(&p));
        let landing = d(2.5, FLOOR_HEIGHTS[0] + 2.0, STAIR_Z0[0] + 3.75);
        assert_eq!(
            reached(
                &vox,
                &Preset::Worker.class(),
                lm.worker_floor3,
                &[lm.worker_ground, landing]
            ),
            vec![true, true]
        );
        assert_eq!(
            reached(
                &vox,
                &Preset::Forklift.class(),
                lm.worker_ground,
                &[landing]
            ),
            vec![false]
        );
        assert_eq!(
            reached(
                &vox,
                &Preset::Packet.class(),
                lm.belt_start,
                &[lm.tunnel, lm.belt_end, lm.floor3_robot_area]
            ),
            vec![true, true, false]
        );
    }
}
