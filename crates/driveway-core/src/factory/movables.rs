//! Movable objects, each built in its own local coordinates: robots, the turntable, belts,
//! packers, racks and the truck.

use super::*;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Kind {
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
pub(super) struct Placed {
    pub(super) name: &'static str,
    pub(super) role: Role,
    pub(super) kind: Kind,
    pub(super) position: DVec3,
    pub(super) rotation_y_deg: f64,
}

pub(super) fn movables(params: &FactoryParams) -> Vec<Placed> {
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
pub(super) fn place(p: DVec3, position: DVec3, rotation_y_deg: f64) -> DVec3 {
    let (s, c) = rotation_y_deg.to_radians().sin_cos();
    DVec3::new(c * p.x + s * p.z, p.y, -s * p.x + c * p.z) + position
}

pub(super) fn movable_mesh(m: &Placed, detail: u32) -> SceneBuilder {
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
pub(super) fn robot(b: &mut SceneBuilder, name: &str, n: u32) {
    let r = Role::Robot;
    b.prism(name, r, DVec3::ZERO, d(0.0, 0.5, 0.0), 0.45, 16 * n, 2 * n);
    b.tessellated_cuboid(name, r, d(-0.3, 0.5, -0.3), d(0.3, 1.0, 0.3), 2 * n);
    b.prism(
        name,
        r,
        d(0.1, 1.05, -0.25),
        d(0.0, 0.0, 0.5),
        0.15,
        12 * n,
        n,
    );
    b.beam(
        name,
        r,
        d(0.1, 1.05, 0.0),
        d(-0.1, 1.9, 0.0),
        0.22,
        0.2,
        2 * n,
    );
    b.prism(
        name,
        r,
        d(-0.1, 1.9, -0.15),
        d(0.0, 0.0, 0.3),
        0.12,
        12 * n,
        n,
    );
    b.beam(
        name,
        r,
        d(-0.1, 1.9, 0.0),
        d(1.1, 1.75, 0.0),
        0.16,
        0.16,
        2 * n,
    );
    b.tessellated_cuboid(name, r, d(1.05, 1.65, -0.08), d(1.2, 1.85, 0.08), n);
    b.prism(
        name,
        r,
        d(1.15, 1.7, 0.0),
        d(0.15, -0.18, 0.0),
        0.035,
        8 * n,
        2 * n,
    );
    // Controller cabinet beside the robot, away from its belt.
    b.tessellated_cuboid(name, r, d(-0.4, 0.0, -1.2), d(0.4, 1.6, -0.7), 2 * n);
}

/// Round turntable where the belts cross; its top is flush with both belts.
pub(super) fn turntable(b: &mut SceneBuilder, name: &str, n: u32) {
    let r = Role::Conveyor;
    let under = BELT_HEIGHT - BELT_THICKNESS;
    b.prism(
        name,
        r,
        d(0.0, under, 0.0),
        d(0.0, BELT_THICKNESS, 0.0),
        TURNTABLE_RADIUS,
        24 * n,
        n,
    );
    b.prism(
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
pub(super) struct BeltLine<'a> {
    pub(super) along_x: bool,
    /// Belt centre across its direction (z for a line along x, else x).
    pub(super) cross: f64,
    pub(super) pieces: &'a [(f64, f64)],
    pub(super) legs: &'a [f64],
    pub(super) top: &'a dyn Fn(f64) -> f64,
    pub(super) floor: &'a dyn Fn(f64) -> f64,
}

/// Emits a conveyor line given in coordinates whose zero is `origin` in the mesh. The belt
/// is its own solid slab with legs inside its edges, so its rim is a drop all round.
pub(super) fn belt_line(b: &mut SceneBuilder, name: &str, line: &BeltLine, origin: DVec3, n: u32) {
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
        b.tessellated_cuboid(name, role, p.min(q), p.max(q), n);
    };
    let hw = 0.5 * BELT_WIDTH;
    for &(s0, s1) in line.pieces {
        let (h0, h1) = ((line.top)(s0), (line.top)(s1));
        let (l0, l1) = (h0 - BELT_THICKNESS, h1 - BELT_THICKNESS);
        b.tessellated_hexahedron(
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
pub(super) fn belt_1(b: &mut SceneBuilder, name: &str, origin: DVec3, n: u32) {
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
pub(super) fn belt_2(b: &mut SceneBuilder, name: &str, origin: DVec3, n: u32) {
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
pub(super) fn tunnel_packer(b: &mut SceneBuilder, name: &str, n: u32) {
    let r = Role::Machine;
    let roof = BELT_HEIGHT + TUNNEL_CLEARANCE;
    let (half_len, half_depth, half_tunnel) = (1.5, 1.25, 0.45);
    b.tessellated_cuboid(
        name,
        r,
        d(-half_len, 0.0, -half_depth),
        d(half_len, roof, -half_tunnel),
        2 * n,
    );
    b.tessellated_cuboid(
        name,
        r,
        d(-half_len, 0.0, half_tunnel),
        d(half_len, roof, half_depth),
        2 * n,
    );
    b.tessellated_cuboid(
        name,
        r,
        d(-half_len, roof, -half_depth),
        d(half_len, roof + 0.8, half_depth),
        2 * n,
    );
    b.tessellated_cuboid(
        name,
        r,
        d(-0.5, 0.6, half_depth),
        d(0.5, 1.6, half_depth + 0.2),
        n,
    );
}

/// Ground-floor feeder conveyor, 12.3 m along +x from its origin.
pub(super) fn ground_conveyor(b: &mut SceneBuilder, name: &str, n: u32) {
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
pub(super) fn ground_packer(b: &mut SceneBuilder, name: &str, n: u32) {
    let r = Role::Machine;
    b.tessellated_cuboid(name, r, d(-1.5, 0.0, -1.0), d(1.5, 2.0, 1.0), 3 * n);
    b.tessellated_cuboid(name, r, d(-1.0, 2.0, -0.6), d(1.0, 2.6, 0.6), 2 * n);
    b.tessellated_cuboid(name, r, d(1.5, 0.8, -0.5), d(1.7, 1.6, 0.5), n);
}

/// Single-depth pallet rack from its min corner: 10 bays, upright frames and three decks.
pub(super) fn rack(b: &mut SceneBuilder, name: &str, n: u32) {
    let r = Role::Shelf;
    let pitch = (RACK_LENGTH - RACK_POST) / RACK_BAYS as f64;
    for i in 0..=RACK_BAYS {
        let x = pitch * i as f64;
        for z in [0.0, RACK_DEPTH - RACK_POST] {
            b.tessellated_cuboid(
                name,
                r,
                d(x, 0.0, z),
                d(x + RACK_POST, RACK_HEIGHT, z + RACK_POST),
                n,
            );
        }
        b.tessellated_cuboid(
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
            b.tessellated_cuboid(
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
pub(super) fn truck(b: &mut SceneBuilder, name: &str, n: u32) {
    let r = Role::Truck;
    let (len, hw, wall) = (TRUCK_BED_LENGTH, 0.5 * TRUCK_WIDTH, 0.08);
    let (bed, roof) = (DOCK_HEIGHT, DOCK_HEIGHT + TRUCK_CLEAR_HEIGHT);
    // Load bed floor, side walls, front wall and roof of the box body.
    b.tessellated_cuboid(name, r, d(0.0, bed - 0.15, -hw), d(len, bed, hw), 3 * n);
    b.tessellated_cuboid(name, r, d(0.0, bed, -hw), d(len, roof, -hw + wall), 3 * n);
    b.tessellated_cuboid(name, r, d(0.0, bed, hw - wall), d(len, roof, hw), 3 * n);
    b.tessellated_cuboid(
        name,
        r,
        d(len - wall, bed, -hw + wall),
        d(len, roof, hw - wall),
        2 * n,
    );
    b.tessellated_cuboid(name, r, d(0.0, roof, -hw), d(len, roof + 0.08, hw), 3 * n);
    // Chassis beams, cab, bumper and rear underride bar.
    for z in [-0.8, 0.6] {
        b.tessellated_cuboid(name, r, d(0.3, 0.75, z), d(9.9, bed - 0.15, z + 0.2), 2 * n);
    }
    b.tessellated_cuboid(name, r, d(7.4, bed - 0.15, -hw), d(9.9, 3.2, hw), 4 * n);
    b.tessellated_cuboid(name, r, d(9.9, 0.45, -1.2), d(10.1, 0.85, 1.2), n);
    b.tessellated_cuboid(name, r, d(0.2, 0.45, -1.0), d(0.3, 0.75, 1.0), n);
    for x in [1.6, 2.7, 8.6] {
        for z in [0.85, -1.2] {
            b.prism(name, r, d(x, 0.5, z), d(0.0, 0.0, 0.35), 0.5, 16 * n, n);
        }
    }
}
