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

use crate::scene::builder::SceneBuilder;
use crate::scene::{Layout, LayoutObject, LayoutVehicle, Role, WorldObject};
use crate::vehicle::Preset;
use glam::DVec3;
use std::path::{Path, PathBuf};

mod building;
pub mod corpus;
mod movables;

use building::*;
use movables::*;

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
/// The ground floor's crane runway: a 0.8 m beam along x at z = 21, its underside 3.3 m up.
pub const CRANE_RAIL_X: (f64, f64) = (14.0, 38.0);
pub const CRANE_RAIL_Z: f64 = 21.0;
pub const CRANE_RAIL_UNDERSIDE: f64 = 3.3;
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
/// rails, pipes, crane runway, ladder) is a fixed 1628:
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
/// Detail 1: 7932 + 456 + 1628 = 10,016 triangles. Detail 9: 7932 · 81 + 456 · 9 + 1628 =
/// 648,224 (detail 8 would give 512,924, detail 10 799,388).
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
pub struct NamedPoints {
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

pub fn named_points(params: &FactoryParams) -> NamedPoints {
    let [g, f2, f3] = FLOOR_HEIGHTS;
    let belt_lo = f3 + BELT_HEIGHT;
    NamedPoints {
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
            facets: Default::default(),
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
    write_assets_reporting(dir, params, &mut |_, _| {})
}

/// [`write_assets`], calling `done(k, n)` after each of the `n` meshes (for a progress bar).
pub fn write_assets_reporting(
    dir: &Path,
    params: &FactoryParams,
    done: &mut dyn FnMut(usize, usize),
) -> std::io::Result<()> {
    let meshes = dir.join("meshes");
    std::fs::create_dir_all(&meshes)?;
    crate::io::write_output(&meshes.join("building.obj"), building().to_obj().as_bytes())?;
    let mut objects = vec![LayoutObject {
        name: "building".into(),
        mesh: PathBuf::from("meshes/building.obj"),
        role: Role::Static,
        position: [0.0; 3],
        rotation_y_deg: 0.0,
        up: Default::default(),
        unit: Default::default(),
    }];
    let all = movables(params);
    let n = all.len() + 1;
    done(1, n);
    for (k, m) in all.into_iter().enumerate() {
        let mesh = movable_mesh(&m, params.detail);
        crate::io::write_output(
            &meshes.join(format!("{}.obj", m.name)),
            mesh.to_obj().as_bytes(),
        )?;
        objects.push(LayoutObject {
            name: m.name.to_string(),
            mesh: PathBuf::from(format!("meshes/{}.obj", m.name)),
            role: m.role,
            position: m.position.to_array(),
            rotation_y_deg: m.rotation_y_deg,
            up: Default::default(),
            unit: Default::default(),
        });
        done(k + 2, n);
    }
    let lm = named_points(params);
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
        breakdown: None,
    };
    let layout = Layout {
        objects,
        vehicles: vec![
            vehicle("forklift_1", Preset::Forklift, lm.floor3_forklift_start),
            LayoutVehicle {
                // An older truck: it fails now and then, and its repair takes a while.
                breakdown: Some(crate::sim::Breakdown {
                    mtbf: crate::sim::Dist::Weibull {
                        shape: 1.5,
                        scale: 4.0 * 3600.0,
                    },
                    mttr: crate::sim::Dist::Triangular {
                        min: 300.0,
                        mode: 600.0,
                        max: 1800.0,
                    },
                    clock: crate::sim::FailureClock::Calendar,
                }),
                ..vehicle("forklift_2", Preset::Forklift, lm.floor2_storage)
            },
            vehicle("worker_1", Preset::Worker, lm.worker_floor3),
            vehicle("packet", Preset::Packet, lm.belt_start),
            vehicle("agv_1", Preset::Agv, d(24.0, FLOOR_HEIGHTS[0], 6.0)),
            vehicle(
                "crane_1",
                Preset::Crane,
                d(26.0, CRANE_RAIL_UNDERSIDE, CRANE_RAIL_Z),
            ),
        ],
        stations: scenario_stations(&lm),
        connections: scenario_connections(),
        zones: scenario_zones(),
        traffic: None,
        path: PathBuf::new(),
    };
    layout.save(&dir.join("factory.toml"))
}

/// Forklifts slow to walking pace where the worker walks on floor 3, and drive one way round
/// the robot platform there: west along its north side, east along its south side.
fn scenario_zones() -> Vec<crate::zone::Zone> {
    let f3 = FLOOR_HEIGHTS[2];
    let zone = |name: &str, (x0, x1): (f64, f64), (z0, z1): (f64, f64)| crate::zone::Zone {
        name: name.into(),
        min: Some([x0, f3 - 1.0, z0]),
        max: Some([x1, f3 + 2.0, z1]),
        polygon: None,
        y: None,
        direction: None,
        speed_limit: None,
        forbidden: false,
        vehicles: vec!["forklift".into()],
    };
    let (px0, px1) = PLATFORM_X;
    vec![
        crate::zone::Zone {
            speed_limit: Some(1.0),
            ..zone("worker_area", (0.0, 14.0), (10.0, 30.0))
        },
        crate::zone::Zone {
            direction: Some([-1.0, 0.0]),
            ..zone(
                "loop_north",
                (px0, px1),
                (PLATFORM_Z.1, RAMP_B_Z.0 - OPENING_MARGIN),
            )
        },
        crate::zone::Zone {
            direction: Some([1.0, 0.0]),
            ..zone("loop_south", (px0, px1), (0.0, PLATFORM_Z.0))
        },
    ]
}

/// The paper's material flow: welding robots on floor 3 make work pieces, the belt carries
/// them through the packaging machine, forklifts take packed goods to the racks on floor 2
/// and from there down into the truck; a worker fetches rush orders by the stairs; a
/// ceiling crane carries coils along its runway on the ground floor.
fn scenario_stations(lm: &NamedPoints) -> Vec<crate::sim::Station> {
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
        breakdown: None,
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
            // Jams: about every two hours of work, cleared in ten minutes or so.
            breakdown: Some(crate::sim::Breakdown {
                mtbf: Dist::Exponential { mean: 7200.0 },
                mttr: Dist::Lognormal {
                    mean: 600.0,
                    sd: 300.0,
                },
                clock: crate::sim::FailureClock::Operating,
            }),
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
        // The crane lifts coils from the store at the runway's west end to the press feed
        // at its east end.
        Station {
            interval: Some(Dist::Exponential { mean: 900.0 }),
            ..st(
                "coil_store",
                StationKind::Source,
                d(CRANE_RAIL_X.0 + 1.0, CRANE_RAIL_UNDERSIDE, CRANE_RAIL_Z),
            )
        },
        st(
            "press_feed",
            StationKind::Sink,
            d(CRANE_RAIL_X.1 - 1.0, CRANE_RAIL_UNDERSIDE, CRANE_RAIL_Z),
        ),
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
        c("coil_store", "press_feed", &["crane_1"]),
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
        b.tessellated_cuboid("box", Role::Machine, d(1.0, 2.0, 3.0), d(2.0, 2.5, 5.0), 3);
        assert_eq!(b.objects[0].triangles.len(), 12 * 9);
        assert!(faces_outward(&b, d(1.5, 2.25, 4.0)));
        for axis in [d(0.3, 0.0, 0.4), d(0.0, 1.0, 0.0), d(0.0, -0.5, 0.1)] {
            let mut b = SceneBuilder::new();
            b.prism("p", Role::Machine, d(0.0, 1.0, 0.0), axis, 0.2, 12, 3);
            assert_eq!(b.objects[0].triangles.len(), 2 * 12 * 3 + 2 * 12);
            assert!(faces_outward(&b, d(0.0, 1.0, 0.0) + axis * 0.5));
        }
        let mut b = SceneBuilder::new();
        b.beam(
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
            assert_eq!(triangle_count(&p), 7932 * n * n + 456 * n + 1628);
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
        assert_eq!(layout.vehicles.len(), 6);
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
        let (lm, vox) = (named_points(&p), voxels(&p));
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
        let moved = named_points(&away).truck_bed;
        assert_eq!(
            reached(&voxels(&away), &fork, lm.dock_top, &[moved]),
            vec![false]
        );
    }

    #[test]
    fn pipes_stop_tall_vehicles_only() {
        let p = FactoryParams::default();
        let (lm, vox) = (named_points(&p), voxels(&p));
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
        let (lm, vox) = (named_points(&p), voxels(&p));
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
