//! The building (static): floors with their openings, ramps, stairs, railings, the pipe run
//! and the step ladder.

use super::*;

/// A floor slab over a rectangle minus rectangular openings `[x0, x1, z0, z1]`, as a few
/// solid cuboids: openings must be true holes, not thin covers, for the levels below.
pub(super) fn slab_with_holes(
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
pub(super) fn flight(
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
pub(super) fn stairs(b: &mut SceneBuilder) {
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
pub(super) fn railings(b: &mut SceneBuilder) {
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
pub(super) fn pipes(b: &mut SceneBuilder) {
    let ceiling = FLOOR_HEIGHTS[2] - SLAB;
    for zc in PIPE_Z {
        b.prism(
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

/// The crane runway on the ground floor: a beam hung from the floor-2 slab, the crane
/// trolley running on its underside (a `-Y` surface), hangers on its top only.
pub(super) fn crane_runway(b: &mut SceneBuilder) {
    let ceiling = FLOOR_HEIGHTS[1] - SLAB;
    let (x0, x1) = CRANE_RAIL_X;
    let (z0, z1) = (CRANE_RAIL_Z - 0.4, CRANE_RAIL_Z + 0.4);
    let (name, s) = ("crane_runway", Role::Static);
    b.cuboid(
        name,
        s,
        d(x0, CRANE_RAIL_UNDERSIDE, z0),
        d(x1, CRANE_RAIL_UNDERSIDE + 0.2, z1),
    );
    let mut x = x0 + 0.5;
    while x < x1 {
        b.cuboid(
            name,
            s,
            d(x - 0.05, CRANE_RAIL_UNDERSIDE + 0.2, CRANE_RAIL_Z - 0.05),
            d(x + 0.05, ceiling, CRANE_RAIL_Z + 0.05),
        );
        x += 4.0;
    }
}

/// A rolling platform ladder: its platform is too low for a forklift, but people and low
/// vehicles pass between its legs (open on the x sides; the rungs close the z0 side).
pub(super) fn step_ladder(b: &mut SceneBuilder) {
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
pub(super) fn building() -> SceneBuilder {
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
    crane_runway(&mut b);
    step_ladder(&mut b);
    b
}
