//! Framed 3D rectangles (paper 4.2): the driving surface cut into axis-aligned planar
//! rectangles, each with its frame (border cells) and portals to its neighbours.
//!
//! A rectangle's cells are all on the surface, pairwise linked and on one plane (flat, or a
//! constant slope), so a straight segment inside it stays on the surface.

use crate::surface::{DrivingSurface, NONE};
use crate::voxel::Voxels;
use glam::Vec3;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FramedRect {
    /// Cell range, `x0..x1` by `z0..z1` (exclusive ends).
    pub x0: u32,
    pub z0: u32,
    pub x1: u32,
    pub z1: u32,
    /// Surface height at the centre of cell (x0, z0), local metres.
    pub h0: f32,
    /// Height change per cell along x and z.
    pub gx: f32,
    pub gz: f32,
}

impl FramedRect {
    pub fn cells(&self) -> u64 {
        (self.x1 - self.x0) as u64 * (self.z1 - self.z0) as u64
    }

    /// Surface height at a point given in cell units (cell centres at k + 0.5).
    pub fn height_at(&self, cx: f32, cz: f32) -> f32 {
        self.h0 + self.gx * (cx - self.x0 as f32 - 0.5) + self.gz * (cz - self.z0 as f32 - 0.5)
    }

    /// The frame: the border cells of the rectangle, each once.
    pub fn frame(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        let (x0, x1, z0, z1) = (self.x0, self.x1, self.z0, self.z1);
        let top = (x0..x1).map(move |x| (x, z0));
        let bottom = (x0..x1)
            .filter(move |_| z1 - z0 > 1)
            .map(move |x| (x, z1 - 1));
        let sides = (z0 + 1..z1.saturating_sub(1)).flat_map(move |z| {
            let l = std::iter::once((x0, z));
            let r = std::iter::once((x1 - 1, z)).filter(move |_| x1 - x0 > 1);
            l.chain(r)
        });
        top.chain(bottom).chain(sides)
    }

    /// Local 3D corners of the rectangle's outline (cell edges), in order.
    pub fn outline(&self, cell: f32) -> [Vec3; 4] {
        let c = |x: u32, z: u32| {
            let h = self.height_at(x as f32, z as f32);
            Vec3::new(x as f32 * cell, h, z as f32 * cell)
        };
        [
            c(self.x0, self.z0),
            c(self.x1, self.z0),
            c(self.x1, self.z1),
            c(self.x0, self.z1),
        ]
    }
}

/// A shared border between two rectangles: cells `lo..hi` along side `side` of `from`
/// (side = direction index: 0 -x, 1 +z, 2 +x, 3 -z) step into `to`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Portal {
    pub from: u32,
    pub to: u32,
    pub side: u8,
    pub lo: u32,
    pub hi: u32,
}

#[derive(Debug, Clone, Default)]
pub struct FramedRects {
    pub rects: Vec<FramedRect>,
    /// Per span: its rectangle, `NONE` off the surface.
    pub span_rect: Vec<u32>,
    pub portals: Vec<Portal>,
    /// Portals leaving rectangle r: `portals[portal_index[r]..portal_index[r + 1]]`.
    pub portal_index: Vec<u32>,
    /// Per rectangle, its lane rule (an index into the surface's `lanes.rules`): a rectangle
    /// never straddles a lane's border.
    pub rect_rule: Vec<u16>,
    /// The surface's lane rules.
    pub rules: Vec<crate::zone::LaneRule>,
}

impl FramedRects {
    pub fn neighbours(&self, r: usize) -> &[Portal] {
        &self.portals[self.portal_index[r] as usize..self.portal_index[r + 1] as usize]
    }
}

/// Height tolerance for "on the same plane" (m).
const PLANE_TOL: f32 = 0.004;
/// Normals closer than ~1° count as the same plane.
const NORMAL_DOT: f32 = 0.99985;

fn gradient(n: Vec3, cell: f32) -> (f32, f32) {
    let snap = |g: f32| if g.abs() < 1e-6 { 0.0 } else { g };
    (snap(-n.x / n.y * cell), snap(-n.z / n.y * cell))
}

/// Greedy maximal rectangles: from each unassigned cell in raster order, grow along +x while
/// the plane holds, then add whole rows along +z while every cell still fits.
pub fn framed_rects(vox: &Voxels, surf: &DrivingSurface) -> FramedRects {
    let n = vox.spans.len();
    let mut span_rect = vec![NONE; n];
    let mut rects: Vec<FramedRect> = Vec::new();
    let mut rect_rule = Vec::new();
    let links = &surf.links;
    for c in 0..(vox.nx as usize * vox.nz as usize) {
        for s in vox.column_spans(c) {
            if !surf.reached[s] || span_rect[s] != NONE {
                continue;
            }
            let sp = vox.spans[s];
            let (gx, gz) = gradient(sp.normal, vox.cell);
            let (x0, z0) = vox.span_cell(s);
            let rule = surf.lanes.rule(s);
            let fits = |t: u32, i: u32, k: u32, span_rect: &[u32]| -> bool {
                if t == NONE || span_rect[t as usize] != NONE || surf.lanes.rule(t as usize) != rule
                {
                    return false;
                }
                let ts = &vox.spans[t as usize];
                let expect = sp.height + gx * i as f32 + gz * k as f32;
                (ts.height - expect).abs() <= PLANE_TOL && ts.normal.dot(sp.normal) >= NORMAL_DOT
            };
            // Row along +x.
            let mut row = vec![s as u32];
            loop {
                let t = links[*row.last().unwrap() as usize][2];
                if !fits(t, row.len() as u32, 0, &span_rect) {
                    break;
                }
                row.push(t);
            }
            let w = row.len();
            let id = rects.len() as u32;
            for &t in &row {
                span_rect[t as usize] = id;
            }
            // Further rows along +z: each cell must link up from the row below and across.
            let mut depth = 1u32;
            let mut prev = row;
            loop {
                let mut next = Vec::with_capacity(w);
                let mut ok = true;
                for (i, &p) in prev.iter().enumerate() {
                    let t = links[p as usize][1];
                    if !fits(t, i as u32, depth, &span_rect) {
                        ok = false;
                        break;
                    }
                    if i > 0 && links[next[i - 1] as usize][2] != t {
                        ok = false;
                        break;
                    }
                    next.push(t);
                }
                if !ok {
                    break;
                }
                for &t in &next {
                    span_rect[t as usize] = id;
                }
                depth += 1;
                prev = next;
            }
            rect_rule.push(rule);
            rects.push(FramedRect {
                x0,
                z0,
                x1: x0 + w as u32,
                z1: z0 + depth,
                h0: sp.height,
                gx,
                gz,
            });
        }
    }
    let (portals, portal_index) = build_portals(vox, surf, &rects, &span_rect);
    FramedRects {
        rects,
        span_rect,
        portals,
        portal_index,
        rect_rule,
        rules: surf.lanes.rules.clone(),
    }
}

/// Walks each rectangle's four sides and groups border cells by the rectangle they step into.
fn build_portals(
    vox: &Voxels,
    surf: &DrivingSurface,
    rects: &[FramedRect],
    span_rect: &[u32],
) -> (Vec<Portal>, Vec<u32>) {
    // Span of each rectangle's first cell, to walk its frame through the links.
    let mut corner = vec![NONE; rects.len()];
    for (s, &r) in span_rect.iter().enumerate() {
        if r != NONE {
            let (x, z) = vox.span_cell(s);
            let rc = &rects[r as usize];
            if x == rc.x0 && z == rc.z0 {
                corner[r as usize] = s as u32;
            }
        }
    }
    let links = &surf.links;
    let mut portals = Vec::new();
    let mut index = Vec::with_capacity(rects.len() + 1);
    for (r, rc) in rects.iter().enumerate() {
        index.push(portals.len() as u32);
        // Span at (x0 + i, z0 + k) reached by walking links inside the rectangle.
        let walk = |mut s: u32, dir: usize, steps: u32| {
            for _ in 0..steps {
                s = links[s as usize][dir];
            }
            s
        };
        let w = rc.x1 - rc.x0;
        let h = rc.z1 - rc.z0;
        let c00 = corner[r];
        // (side, start span, direction to walk along the side, length, coordinate of start)
        let sides = [
            (0usize, c00, 1usize, h, rc.z0),
            (3, c00, 2, w, rc.x0),
            (2, walk(c00, 2, w - 1), 1, h, rc.z0),
            (1, walk(c00, 1, h - 1), 2, w, rc.x0),
        ];
        for (side, start, along, len, coord0) in sides {
            let mut s = start;
            let mut run: Option<Portal> = None;
            for i in 0..len {
                let out = links[s as usize][side];
                let to = if out == NONE {
                    NONE
                } else {
                    span_rect[out as usize]
                };
                let pos = coord0 + i;
                match &mut run {
                    Some(p) if p.to == to && to != NONE => p.hi = pos + 1,
                    _ => {
                        if let Some(p) = run.take() {
                            portals.push(p);
                        }
                        if to != NONE {
                            run = Some(Portal {
                                from: r as u32,
                                to,
                                side: side as u8,
                                lo: pos,
                                hi: pos + 1,
                            });
                        }
                    }
                }
                if i + 1 < len {
                    s = links[s as usize][along];
                }
            }
            if let Some(p) = run.take() {
                portals.push(p);
            }
        }
    }
    index.push(portals.len() as u32);
    (portals, index)
}
