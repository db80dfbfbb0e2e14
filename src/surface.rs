//! Driving surfaces (paper 4.2, 6.1, 6.2): everything a vehicle class reaches from a seed.
//!
//! 1. A span top is *walkable* for a class when it faces up within the slope limit and has
//!    the class's headroom above it.
//! 2. Neighbouring walkable spans are *linked* when the height change is within
//!    `max(max_step, cell * tan(max_slope))` and the opening between them is high enough.
//! 3. A walkable span missing any of its four links borders an obstacle, a wall or a drop.
//!    An (almost exact) Euclidean distance transform over the 2.5D link graph removes every
//!    centre closer than the clearance radius to such a border.
//! 4. A flood over the remaining links from the seed gives the driving surface.

use crate::vehicle::VehicleClass;
use crate::voxel::Voxels;
use glam::{DVec3, Vec3};
use rayon::prelude::*;

pub const NONE: u32 = u32::MAX;
/// Neighbour directions: -x, +z, +x, -z.
pub const DX: [i32; 4] = [-1, 0, 1, 0];
pub const DZ: [i32; 4] = [0, 1, 0, -1];

/// The driving surface of one vehicle class.
#[derive(Debug, Clone)]
pub struct DrivingSurface {
    pub class: VehicleClass,
    /// Span the flood started from.
    pub seed: u32,
    /// Per span: whether the vehicle's centre can be there and reach the seed.
    pub reached: Vec<bool>,
    /// Per span, its neighbours on the surface (-x, +z, +x, -z), `NONE` where there is none.
    pub links: Vec<[u32; 4]>,
    /// Number of reached cells.
    pub cells: usize,
}

impl DrivingSurface {
    /// Area where the vehicle's centre may be (m²).
    pub fn area_m2(&self, vox: &Voxels) -> f64 {
        self.cells as f64 * (vox.cell as f64 * vox.cell as f64)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum SeedError {
    OutsideGrid,
    NoFloor,
    /// There is a floor, but this vehicle does not fit there.
    NoFit,
}

impl std::fmt::Display for SeedError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            SeedError::OutsideGrid => "the point lies outside the scene",
            SeedError::NoFloor => {
                "no floor within 0.5 m horizontally and from 1.0 m below to 0.5 m above the point"
            }
            SeedError::NoFit => {
                "there is a floor here, but the vehicle does not fit (too steep, too little \
                 headroom, or closer than its clearance radius to an obstacle or a drop)"
            }
        })
    }
}

/// Per-class quantities the rules need, in local units.
struct Rules {
    min_normal_y: f32,
    height: f32,
    climb: f32,
    radius_cells: f32,
}

impl Rules {
    fn new(class: &VehicleClass, vox: &Voxels) -> Rules {
        let slope = class.max_slope_deg.clamp(0.0, 89.0).to_radians();
        Rules {
            min_normal_y: class.max_slope_deg.to_radians().cos().max(0.02) - 1e-4,
            height: class.height,
            climb: class.max_step.max(vox.cell * slope.tan()) + 1e-3,
            radius_cells: class.radius() / vox.cell,
        }
    }
}

/// A border segment in cell units: its midpoint, direction and half length. A cell edge,
/// or the face of a solid that stands in only part of the neighbouring cell.
#[derive(Clone, Copy)]
struct Edge {
    x: f32,
    z: f32,
    along_x: bool,
    half: f32,
}

impl Edge {
    fn dist2(&self, px: f32, pz: f32) -> f32 {
        let (u, v) = if self.along_x {
            (px - self.x, pz - self.z)
        } else {
            (pz - self.z, px - self.x)
        };
        let u = (u.abs() - self.half).max(0.0);
        u * u + v * v
    }

    /// The border of span `i`'s cell towards `d`, where it has no link: the near face of
    /// what stands in the neighbouring cell within the vehicle's height when that is known
    /// (every such solid stands on a floor covering the cell), else the cell edge.
    fn border(vox: &Voxels, r: &Rules, i: usize, d: usize) -> Edge {
        let (x, z) = vox.span_cell(i);
        let (px, pz) = (x as f32 + 0.5, z as f32 + 0.5);
        let cell_edge = Edge {
            x: px + 0.5 * DX[d] as f32,
            z: pz + 0.5 * DZ[d] as f32,
            along_x: DX[d] == 0,
            half: 0.5,
        };
        let (nx, nz) = (x as i32 + DX[d], z as i32 + DZ[d]);
        if nx < 0 || nz < 0 || nx >= vox.nx as i32 || nz >= vox.nz as i32 {
            return cell_edge;
        }
        let s = &vox.spans[i];
        let (lo, hi) = (s.height + r.climb, s.height + r.height);
        let mut ext: Option<[f32; 4]> = None;
        for j in vox.column_spans(vox.column_index(nx as u32, nz as u32)) {
            let t = &vox.spans[j];
            if t.height <= lo || t.bottom as f32 * vox.cell_height >= hi {
                continue;
            }
            if t.extent == crate::voxel::FULL_EXTENT {
                return cell_edge;
            }
            let e = t.extent.map(|v| v as f32 / 255.0);
            ext = Some(match ext {
                None => e,
                Some(a) => [
                    a[0].min(e[0]),
                    a[1].max(e[1]),
                    a[2].min(e[2]),
                    a[3].max(e[3]),
                ],
            });
        }
        let Some([x0, x1, z0, z1]) = ext else {
            return cell_edge;
        };
        let (ox, oz) = (nx as f32, nz as f32);
        match d {
            // -x: the solid's +x face; +x: its -x face (and likewise in z).
            0 => Edge {
                x: ox + x1,
                z: oz + (z0 + z1) * 0.5,
                along_x: false,
                half: (z1 - z0) * 0.5,
            },
            2 => Edge {
                x: ox + x0,
                z: oz + (z0 + z1) * 0.5,
                along_x: false,
                half: (z1 - z0) * 0.5,
            },
            1 => Edge {
                x: ox + (x0 + x1) * 0.5,
                z: oz + z0,
                along_x: true,
                half: (x1 - x0) * 0.5,
            },
            _ => Edge {
                x: ox + (x0 + x1) * 0.5,
                z: oz + z1,
                along_x: true,
                half: (x1 - x0) * 0.5,
            },
        }
    }
}

fn walkable_spans(vox: &Voxels, r: &Rules) -> Vec<bool> {
    vox.spans
        .par_iter()
        .map(|s| s.normal.y >= r.min_normal_y && s.ceiling - s.height >= r.height)
        .collect()
}

/// The walkable span next to `i` in direction `d` it can step to, if any: the one with the
/// smallest height change within the climb limit and enough opening between the two.
fn raw_link(vox: &Voxels, walkable: &[bool], r: &Rules, i: usize, d: usize) -> u32 {
    let s = &vox.spans[i];
    let (x, z) = vox.span_cell(i);
    let nx = x as i32 + DX[d];
    let nz = z as i32 + DZ[d];
    if nx < 0 || nz < 0 || nx >= vox.nx as i32 || nz >= vox.nz as i32 {
        return NONE;
    }
    let c = vox.column_index(nx as u32, nz as u32);
    let mut best = NONE;
    let mut best_dh = f32::INFINITY;
    for j in vox.column_spans(c) {
        if !walkable[j] {
            continue;
        }
        let t = &vox.spans[j];
        let dh = (t.height - s.height).abs();
        let opening = s.ceiling.min(t.ceiling) - s.height.max(t.height);
        if dh <= r.climb && opening >= r.height && dh < best_dh {
            best = j as u32;
            best_dh = dh;
        }
    }
    best
}

/// Marks a span whose links are not computed yet.
const UNSET: u32 = NONE - 1;

/// Links between walkable spans, computed only for the spans a flood reaches (a class
/// confined to belts or one floor never pays for the rest of the grid) and made mutual:
/// A links B iff B links A, as the flood and the rectangles need.
struct LazyLinks<'a> {
    vox: &'a Voxels,
    walkable: &'a [bool],
    rules: &'a Rules,
    /// Raw links until a span is visited, its mutual links after; `UNSET` before either.
    links: Vec<[u32; 4]>,
}

impl LazyLinks<'_> {
    fn raw(&mut self, i: usize) -> [u32; 4] {
        if self.links[i][0] == UNSET {
            self.links[i] = if self.walkable[i] {
                [0, 1, 2, 3].map(|d| raw_link(self.vox, self.walkable, self.rules, i, d))
            } else {
                [NONE; 4]
            };
        }
        self.links[i]
    }

    /// The mutual links of `i`. Keeping them in place of the raw ones changes no later
    /// check: a mutual link is a raw link whose partner links back.
    fn visit(&mut self, i: usize) -> [u32; 4] {
        let mut l = self.raw(i);
        for (d, slot) in l.iter_mut().enumerate() {
            if *slot != NONE && self.raw(*slot as usize)[(d + 2) % 4] != i as u32 {
                *slot = NONE;
            }
        }
        self.links[i] = l;
        l
    }
}

/// The walkable spans linked to `root`, sorted in raster order; their links are final.
fn component(root: u32, seen: &mut [bool], links: &mut LazyLinks) -> Vec<u32> {
    let mut comp = vec![root];
    seen[root as usize] = true;
    let mut k = 0;
    while k < comp.len() {
        let i = comp[k] as usize;
        k += 1;
        for j in links.visit(i) {
            if j != NONE && !seen[j as usize] {
                seen[j as usize] = true;
                comp.push(j);
            }
        }
    }
    comp.sort_unstable();
    comp
}

/// Squared distance (cells²) from each span's centre in `comp` (raster order) to the nearest
/// border edge, by a forward and a backward raster pass of vector propagation over the link
/// graph (8 neighbours): the nearest border edge reaches every cell within the clearance
/// radius. Entries outside `comp` stay infinite.
fn border_distance(vox: &Voxels, rules: &Rules, comp: &[u32], links: &[[u32; 4]]) -> Vec<f32> {
    let n = vox.spans.len();
    let mut nearest: Vec<Option<Edge>> = vec![None; n];
    let mut d2 = vec![f32::INFINITY; n];
    let pos = |i: usize| {
        let (x, z) = vox.span_cell(i);
        (x as f32 + 0.5, z as f32 + 0.5)
    };
    for &i in comp {
        let i = i as usize;
        let (px, pz) = pos(i);
        for (d, &l) in links[i].iter().enumerate() {
            if l == NONE {
                let e = Edge::border(vox, rules, i, d);
                let dd = e.dist2(px, pz);
                if dd < d2[i] {
                    d2[i] = dd;
                    nearest[i] = Some(e);
                }
            }
        }
    }
    let step = |i: usize, d: usize| -> u32 { links[i][d] };
    let relax = |i: usize, j: u32, nearest: &mut [Option<Edge>], d2: &mut [f32]| {
        if j == NONE {
            return;
        }
        if let Some(e) = nearest[j as usize] {
            let (px, pz) = pos(i);
            let dd = e.dist2(px, pz);
            if dd < d2[i] {
                d2[i] = dd;
                nearest[i] = Some(e);
            }
        }
    };
    let diag = |i: usize, a: usize, b: usize| -> u32 {
        let j = step(i, a);
        if j != NONE {
            let k = step(j as usize, b);
            if k != NONE {
                return k;
            }
        }
        let j = step(i, b);
        if j != NONE { step(j as usize, a) } else { NONE }
    };
    for &i in comp {
        let i = i as usize;
        if d2[i] == 0.0 {
            continue;
        }
        relax(i, step(i, 0), &mut nearest, &mut d2);
        relax(i, step(i, 3), &mut nearest, &mut d2);
        relax(i, diag(i, 0, 3), &mut nearest, &mut d2);
        relax(i, diag(i, 2, 3), &mut nearest, &mut d2);
    }
    for &i in comp.iter().rev() {
        let i = i as usize;
        if d2[i] == 0.0 {
            continue;
        }
        relax(i, step(i, 2), &mut nearest, &mut d2);
        relax(i, step(i, 1), &mut nearest, &mut d2);
        relax(i, diag(i, 2, 1), &mut nearest, &mut d2);
        relax(i, diag(i, 0, 1), &mut nearest, &mut d2);
    }
    d2
}

/// Finds the span a 3D point (local) stands on: the nearest one whose top is within 0.5 m
/// horizontally and from 1.0 m below to 0.5 m above the point, among those `accept` allows.
pub fn snap_point(vox: &Voxels, p: Vec3, accept: impl Fn(usize) -> bool) -> Result<u32, SeedError> {
    const HORIZ: f32 = 0.5;
    let Some(_) = vox.cell_of(p.x.clamp(0.0, f32::MAX), p.z.clamp(0.0, f32::MAX)) else {
        return Err(SeedError::OutsideGrid);
    };
    let extent_x = vox.nx as f32 * vox.cell;
    let extent_z = vox.nz as f32 * vox.cell;
    if p.x < -HORIZ || p.z < -HORIZ || p.x > extent_x + HORIZ || p.z > extent_z + HORIZ {
        return Err(SeedError::OutsideGrid);
    }
    let r = (HORIZ / vox.cell).ceil() as i32;
    let (cx, cz) = (
        (p.x / vox.cell).floor() as i32,
        (p.z / vox.cell).floor() as i32,
    );
    let mut best = None;
    let mut best_d = f32::INFINITY;
    let mut any_floor = false;
    for z in (cz - r)..=(cz + r) {
        for x in (cx - r)..=(cx + r) {
            if x < 0 || z < 0 || x >= vox.nx as i32 || z >= vox.nz as i32 {
                continue;
            }
            let (ccx, ccz) = vox.cell_center(x as u32, z as u32);
            let dxz = ((ccx - p.x).powi(2) + (ccz - p.z).powi(2)).sqrt();
            if dxz > HORIZ + vox.cell * 0.71 {
                continue;
            }
            for s in vox.column_spans(vox.column_index(x as u32, z as u32)) {
                let h = vox.spans[s].height;
                if h < p.y - 1.0 || h > p.y + 0.5 {
                    continue;
                }
                if vox.spans[s].normal.y > 0.0 {
                    any_floor = true;
                }
                if !accept(s) {
                    continue;
                }
                let d = dxz * dxz + (h - p.y).powi(2) * 0.25;
                if d < best_d {
                    best_d = d;
                    best = Some(s as u32);
                }
            }
        }
    }
    match best {
        Some(s) => Ok(s),
        None if any_floor => Err(SeedError::NoFit),
        None => Err(SeedError::NoFloor),
    }
}

/// The driving surface of `class` grown from the world point `seed`.
///
/// Only the walkable region connected to the seed is eroded, so a class confined to a small
/// part of the scene (a packet on its belts) costs little.
pub fn driving_surface(
    vox: &Voxels,
    class: &VehicleClass,
    seed: DVec3,
) -> Result<DrivingSurface, SeedError> {
    let rules = Rules::new(class, vox);
    let walkable = walkable_spans(vox, &rules);
    let local = vox.to_local(seed);
    let n = vox.spans.len();
    let mut seen = vec![false; n];
    let mut lazy = LazyLinks {
        vox,
        walkable: &walkable,
        rules: &rules,
        links: vec![[UNSET; 4]; n],
    };
    let r2 = rules.radius_cells * rules.radius_cells;
    let mut usable = vec![false; n];
    let mut start = None;
    // Grow the region of the nearest walkable span; if the vehicle fits nowhere near the seed
    // there, try the next region within reach (a floor below a mezzanine edge, say).
    for _ in 0..4 {
        let root = match snap_point(vox, local, |s| walkable[s] && !seen[s]) {
            Ok(r) => r,
            Err(SeedError::NoFloor) if start.is_none() && seen.iter().any(|&b| b) => {
                return Err(SeedError::NoFit);
            }
            Err(SeedError::NoFit) | Err(SeedError::NoFloor) if seen.iter().any(|&b| b) => break,
            Err(e) => return Err(e),
        };
        let comp = component(root, &mut seen, &mut lazy);
        let links = &lazy.links;
        if rules.radius_cells <= 0.0 {
            for &i in &comp {
                usable[i as usize] = true;
            }
        } else {
            let d2 = border_distance(vox, &rules, &comp, links);
            for &i in &comp {
                usable[i as usize] = d2[i as usize] >= r2 * (1.0 - 1e-4);
            }
        }
        if let Ok(s) = snap_point(vox, local, |s| usable[s]) {
            start = Some(s);
            break;
        }
    }
    let start = start.ok_or(SeedError::NoFit)?;
    let links = lazy.links;
    let mut reached = vec![false; n];
    let mut stack = vec![start];
    reached[start as usize] = true;
    let mut cells = 0usize;
    while let Some(i) = stack.pop() {
        cells += 1;
        for &j in &links[i as usize] {
            if j != NONE && usable[j as usize] && !reached[j as usize] {
                reached[j as usize] = true;
                stack.push(j);
            }
        }
    }
    let links = links
        .into_par_iter()
        .enumerate()
        .map(|(i, l)| {
            if !reached[i] {
                return [NONE; 4];
            }
            l.map(|j| {
                if j != NONE && reached[j as usize] {
                    j
                } else {
                    NONE
                }
            })
        })
        .collect();
    Ok(DrivingSurface {
        class: class.clone(),
        seed: start,
        reached,
        links,
        cells,
    })
}

/// Distinct floor heights (world y) the surface reaches: heights of flat ground that
/// holds at least 2 m² or 1% of the surface, clustered within 0.5 m.
pub fn levels(vox: &Voxels, surf: &DrivingSurface) -> Vec<f64> {
    let mut flat: Vec<f32> = (0..vox.spans.len())
        .filter(|&i| surf.reached[i] && vox.spans[i].normal.y > 0.9998)
        .map(|i| vox.spans[i].height)
        .collect();
    flat.sort_by(f32::total_cmp);
    let cell_area = vox.cell * vox.cell;
    let min_area = (surf.cells as f32 * cell_area * 0.01).max(2.0);
    let mut out = Vec::new();
    let mut i = 0;
    while i < flat.len() {
        let start = flat[i];
        let mut j = i;
        while j < flat.len() && flat[j] - start <= 0.5 {
            j += 1;
        }
        // The dominant height of the cluster: its most common value.
        let count = j - i;
        if count as f32 * cell_area >= min_area {
            let mut best = flat[i];
            let mut best_run = 0;
            let mut k = i;
            while k < j {
                let mut m = k;
                while m < j && flat[m] - flat[k] <= 0.01 {
                    m += 1;
                }
                if m - k > best_run {
                    best_run = m - k;
                    best = flat[k];
                }
                k = m;
            }
            out.push(vox.to_world(Vec3::new(0.0, best, 0.0)).y);
        }
        i = j;
    }
    out.sort_by(f64::total_cmp);
    out
}
