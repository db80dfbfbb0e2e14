//! Facets: runs of consecutive coplanar triangles of one mesh object whose union is a convex
//! polygon, which the voxelizer cuts into cells once instead of triangle by triangle.
//!
//! CAD exports and tessellated solids split a flat face into many triangles (a box side
//! into an 18 x 18 grid of quads, a carton's side into two); cut one by one, each cell a face
//! crosses is cut once per triangle reaching into it. Runs are found where an object's shape
//! is defined (its mesh, in the mesh's own coordinates), so moving or turning an object keeps
//! them and a local update rasterizes what planning from scratch would.

use super::Triangle;
use glam::{DVec2, DVec3, Vec3};

/// Triangles in one facet at most: what a drag step re-reads to outline a facet reaching
/// into its window.
pub const RUN_MAX: usize = 1024;
/// Corners of a facet at most (the rasterizer clips it by four more planes).
pub const FACET_MAX: usize = 8;
/// Corners of an outline while a run grows (a run's prefix may be less convex than its end).
const HULL_MAX: usize = 16;
/// Relative tolerance of the convexity and area tests (f64 arithmetic on f32 corners).
const EPS: f64 = 1e-6;
const EPS2: f64 = EPS * EPS;

/// An edge between two corners (their coordinates' bits, the lower first) and which way
/// it runs: +1 from the lower, -1 back (summed: how often it is used each way more).
type Edge = (([u32; 3], [u32; 3]), i32);

/// Marks the end of an outline's corners.
const NO_CORNER: u16 = u16::MAX;

/// The facets of a list of triangles: runs of coplanar triangles (see the module), each
/// with its outline.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Facets {
    /// Per triangle, the length of the facet it starts, or 0 for a triangle inside the
    /// facet before it (a triangle that joins no other starts a facet of 1).
    pub runs: Vec<u16>,
    /// Per facet of more than one triangle, in order: its first triangle and its outline's
    /// corners in order round it, each a corner of one of its triangles (3 x the
    /// triangle's place in the facet + the corner), [`NO_CORNER`] after the last. Found
    /// once where the facet is found, so that placing the object places the outline too.
    pub outlines: Vec<(u32, [u16; FACET_MAX])>,
}

impl Facets {
    /// The facets of `tris` (one object's, in order). A triangle joins the run before it
    /// when it faces the same way, lies in its plane, shares a corner with the run's outline
    /// or the triangle before it, and the run's triangles tile a convex polygon of at most
    /// [`FACET_MAX`] corners.
    pub fn find(tris: &[Triangle]) -> Facets {
        let mut f = Facets {
            runs: vec![0u16; tris.len()],
            outlines: Vec::new(),
        };
        let mut edges = Vec::new();
        let mut i = 0;
        while i < tris.len() {
            let (len, corners) = run_at(tris, i, &mut edges);
            f.runs[i] = len as u16;
            if len > 1 {
                f.outlines.push((i as u32, corners));
            }
            i += len;
        }
        f
    }

    /// Triangles covered.
    pub fn len(&self) -> usize {
        self.runs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.runs.is_empty()
    }

    /// The facets of the triangles `keep` keeps, in order: a facet with a triangle dropped
    /// falls apart into single triangles.
    pub fn kept(&self, keep: impl Fn(usize) -> bool) -> Facets {
        let mut out = Facets {
            runs: Vec::with_capacity(self.runs.len()),
            outlines: Vec::new(),
        };
        let mut i = 0;
        while i < self.runs.len() {
            let len = self.run(i);
            let kept = (i..i + len).filter(|&k| keep(k)).count();
            if kept == len {
                if len > 1
                    && let Some(o) = self.outline_of(i)
                {
                    out.outlines.push((out.runs.len() as u32, o));
                }
                out.runs.push(len as u16);
                out.runs.extend(std::iter::repeat_n(0, len - 1));
            } else {
                out.runs.extend(std::iter::repeat_n(1, kept));
            }
            i += len;
        }
        out
    }

    /// Appends `other`'s facets (the triangles after these).
    pub fn append(&mut self, other: &Facets) {
        let base = self.runs.len() as u32;
        self.runs.extend_from_slice(&other.runs);
        self.outlines
            .extend(other.outlines.iter().map(|&(i, c)| (i + base, c)));
    }

    /// Puts `other` in place of the facets of its length from triangle `at` (an object
    /// placed again).
    pub fn replace(&mut self, at: usize, other: &Facets) {
        let end = at + other.len();
        self.runs[at..end].copy_from_slice(&other.runs);
        let (a, b) = (self.first_outline(at), self.first_outline(end));
        self.outlines.splice(
            a..b,
            other.outlines.iter().map(|&(i, c)| (i + at as u32, c)),
        );
    }

    /// Takes out the triangles `range` (an object removed, whose facets are its own).
    pub fn remove(&mut self, range: std::ops::Range<usize>) {
        let n = range.len() as u32;
        self.runs.drain(range.clone());
        let (a, b) = (
            self.first_outline(range.start),
            self.first_outline(range.end),
        );
        self.outlines.drain(a..b);
        for o in &mut self.outlines[a..] {
            o.0 -= n;
        }
    }

    fn first_outline(&self, i: usize) -> usize {
        self.outlines.partition_point(|o| (o.0 as usize) < i)
    }

    /// The length of the facet starting at triangle `first`.
    pub fn run(&self, first: usize) -> usize {
        (self.runs[first] as usize).clamp(1, self.runs.len() - first)
    }

    /// The first triangle of the facet holding triangle `i`.
    pub fn start(&self, i: usize) -> usize {
        let mut k = i;
        while self.runs[k] == 0 && k > 0 && i - k < RUN_MAX {
            k -= 1;
        }
        k
    }

    fn outline_of(&self, first: usize) -> Option<[u16; FACET_MAX]> {
        let k = self.first_outline(first);
        self.outlines
            .get(k)
            .filter(|o| o.0 as usize == first)
            .map(|o| o.1)
    }

    /// The outline of the facet starting at triangle `first`, from its triangles `tris` as
    /// they stand now: its corners and how many. `None` for a single triangle.
    pub fn outline(&self, first: usize, tris: &[Triangle]) -> Option<([Vec3; FACET_MAX], usize)> {
        let refs = self.outline_of(first)?;
        let mut out = [Vec3::ZERO; FACET_MAX];
        let mut n = 0;
        for &r in refs.iter().take_while(|&&r| r != NO_CORNER) {
            out[n] = tris.get(r as usize / 3)?[r as usize % 3];
            n += 1;
        }
        (n >= 3).then_some((out, n))
    }
}

/// The length of the facet starting at triangle `i`, and its outline's corners.
///
/// A run is a facet when its triangles tile its outline exactly. Their areas adding up to
/// the outline's is the quick test, made as the run grows; the edges decide (areas alone
/// pass an overlap that fills a gap), once, for the longest run the areas pass: see
/// [`tiles`].
fn run_at(tris: &[Triangle], i: usize, edges: &mut Vec<Edge>) -> (usize, [u16; FACET_MAX]) {
    let single = (1, [NO_CORNER; FACET_MAX]);
    let Some(mut hull) = Hull::new(&tris[i]) else {
        return single;
    };
    let (normal, offset) = (hull.normal, hull.normal.dot(tris[i][0].as_dvec3()));
    let view = hull.view;
    let mut sum = hull.area();
    // The last few runs the areas pass, longest last: (length, corners).
    let mut passed = [(0usize, [NO_CORNER; FACET_MAX]); 4];
    let mut npassed = 0;
    let end = tris.len().min(i + RUN_MAX);
    for j in i + 1..end {
        let t = &tris[j];
        if !coplanar(t, normal, offset) {
            break;
        }
        let prev = &tris[j - 1];
        let shares = t
            .iter()
            .any(|p| prev.contains(p) || hull.v[..hull.n].contains(p));
        let k = 3 * (j - i) as u16;
        if !shares || !(0..3).all(|c| hull.insert(t[c], k + c as u16)) {
            break;
        }
        sum += hull.triangle_area(t);
        let area = hull.area();
        // Triangles overlapping: the union is smaller than the sum for good.
        if sum > area * (1.0 + EPS) {
            break;
        }
        if area - sum <= EPS * sum && hull.n <= FACET_MAX {
            let mut corners = [NO_CORNER; FACET_MAX];
            corners[..hull.n].copy_from_slice(&hull.r[..hull.n]);
            passed[npassed % 4] = (j - i + 1, corners);
            npassed += 1;
        } else if area > 4.0 * sum {
            // Far from closing its gaps again: a run of separate faces in one plane.
            break;
        }
    }
    (0..npassed.min(4))
        .map(|k| passed[(npassed - 1 - k) % 4])
        .find(|(len, corners)| tiles(&tris[i..i + len], corners, view, edges))
        .unwrap_or(single)
}

/// Whether `tris` (wound one way) tile the convex outline `corners` exactly. Each edge that
/// meets its reverse cancels out; what is left is the boundary of what the triangles
/// cover, counted as often as it is covered. When every edge left runs along the outline in
/// its own direction and their lengths add up to its perimeter, every point inside is
/// covered once: no gap, no overlap. (`view`: the run's projection and winding.)
fn tiles(tris: &[Triangle], corners: &[u16; FACET_MAX], view: View, edges: &mut Vec<Edge>) -> bool {
    // Two triangles of one winding on an edge they share lie on its two sides: their union
    // is the quadrilateral whose area the caller has checked.
    if let [a, b] = tris {
        let back = |k: usize| (0..3).any(|m| a[k] == b[(m + 1) % 3] && a[(k + 1) % 3] == b[m]);
        if (0..3).any(back) {
            return true;
        }
    }
    let bits = |p: Vec3| p.to_array().map(f32::to_bits);
    // Each edge once, lower corner first, +1 where it runs that way and -1 where back;
    // sorted, so that an edge's uses lie together and add up.
    edges.clear();
    for t in tris {
        let t = if view.flipped { [t[0], t[2], t[1]] } else { *t };
        for k in 0..3 {
            let (a, b) = (bits(t[k]), bits(t[(k + 1) % 3]));
            edges.push(if a < b { ((a, b), 1) } else { ((b, a), -1) });
        }
    }
    edges.sort_unstable_by_key(|e| e.0);
    // Each edge's uses added up, in place.
    let mut m = 0;
    for k in 0..edges.len() {
        if m > 0 && edges[m - 1].0 == edges[k].0 {
            edges[m - 1].1 += edges[k].1;
        } else {
            edges[m] = edges[k];
            m += 1;
        }
    }
    let count = &edges[..m];
    let mut outline = [DVec2::ZERO; FACET_MAX];
    let mut n = 0;
    for &r in corners.iter().take_while(|&&r| r != NO_CORNER) {
        outline[n] = view.project(tris[r as usize / 3][r as usize % 3]);
        n += 1;
    }
    let point = |b: [u32; 3]| view.project(Vec3::from_array(b.map(f32::from_bits)));
    let mut length = 0.0;
    for &((lo, hi), c) in count {
        let (a, b) = match c {
            0 => continue,
            1 => (point(lo), point(hi)),
            -1 => (point(hi), point(lo)),
            _ => return false,
        };
        let d = b - a;
        let on = (0..n).any(|k| {
            let (h0, h1) = (outline[k], outline[(k + 1) % n]);
            let e = h1 - h0;
            let tol = EPS * e.length_squared();
            cross(e, a - h0).abs() <= tol && cross(e, b - h0).abs() <= tol && d.dot(e) > 0.0
        });
        if !on {
            return false;
        }
        length += d.length();
    }
    let perimeter: f64 = (0..n)
        .map(|k| (outline[(k + 1) % n] - outline[k]).length())
        .sum();
    (length - perimeter).abs() <= EPS * perimeter
}

/// Whether `t` faces along `normal` and lies in the plane `normal · p = offset`.
fn coplanar(t: &Triangle, normal: DVec3, offset: f64) -> bool {
    let Some(n) = unit_normal(t) else {
        return false;
    };
    if n.dot(normal) < 1.0 - EPS {
        return false;
    }
    t.iter().all(|p| {
        let p = p.as_dvec3();
        (normal.dot(p) - offset).abs() <= 2e-5 + 2e-7 * p.abs().max_element()
    })
}

fn unit_normal(t: &Triangle) -> Option<DVec3> {
    let [a, b, c] = t.map(|p| p.as_dvec3());
    let n = (b - a).cross(c - a);
    let len = n.length();
    (len > 0.0 && len.is_finite()).then(|| n / len)
}

/// A convex outline in the plane of the run's first triangle, seen along that plane's
/// dominant axis, counter-clockwise there; collinear corners dropped.
struct Hull {
    normal: DVec3,
    view: View,
    n: usize,
    p: [DVec2; HULL_MAX],
    v: [Vec3; HULL_MAX],
    /// Which corner of which triangle of the run each is (see [`Facets::outlines`]).
    r: [u16; HULL_MAX],
}

/// How a run is seen: along its plane's dominant axis.
#[derive(Clone, Copy)]
struct View {
    /// The two coordinates kept.
    axes: [usize; 2],
    /// The run's first triangle runs clockwise so (its outline is kept the other way round).
    flipped: bool,
}

impl View {
    fn project(&self, q: Vec3) -> DVec2 {
        let q = q.as_dvec3();
        DVec2::new(q[self.axes[0]], q[self.axes[1]])
    }
}

fn cross(a: DVec2, b: DVec2) -> f64 {
    a.x * b.y - a.y * b.x
}

impl Hull {
    fn new(t: &Triangle) -> Option<Hull> {
        let normal = unit_normal(t)?;
        let a = normal.abs();
        let axes = if a.x >= a.y && a.x >= a.z {
            [1, 2]
        } else if a.y >= a.z {
            [2, 0]
        } else {
            [0, 1]
        };
        let mut h = Hull {
            normal,
            view: View {
                axes,
                flipped: false,
            },
            n: 3,
            p: [DVec2::ZERO; HULL_MAX],
            v: [Vec3::ZERO; HULL_MAX],
            r: [0, 1, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0],
        };
        for (k, &q) in t.iter().enumerate() {
            h.p[k] = h.project(q);
            h.v[k] = q;
        }
        let turn = cross(h.p[1] - h.p[0], h.p[2] - h.p[0]);
        if turn.abs() <= EPS * (h.p[1] - h.p[0]).length() * (h.p[2] - h.p[0]).length() {
            return None;
        }
        if turn < 0.0 {
            h.p.swap(1, 2);
            h.v.swap(1, 2);
            h.r.swap(1, 2);
            h.view.flipped = true;
        }
        Some(h)
    }

    fn project(&self, q: Vec3) -> DVec2 {
        self.view.project(q)
    }

    /// Area of the outline (in the projection).
    fn area(&self) -> f64 {
        let mut s = 0.0;
        for i in 0..self.n {
            s += cross(self.p[i], self.p[(i + 1) % self.n]);
        }
        s / 2.0
    }

    fn triangle_area(&self, t: &Triangle) -> f64 {
        let [a, b, c] = t.map(|q| self.project(q));
        cross(b - a, c - a).abs() / 2.0
    }

    /// Grows the outline to take in corner `v` (`r`: which one it is); false when it
    /// would need more than [`HULL_MAX`] corners.
    fn insert(&mut self, v: Vec3, r: u16) -> bool {
        let q = self.project(v);
        let n = self.n;
        // Edges that see q from outside (beyond the tolerance: on an edge is inside).
        let mut seen = [false; HULL_MAX];
        let mut any = false;
        for (i, sees) in seen[..n].iter_mut().enumerate() {
            let (a, b) = (self.p[i], self.p[(i + 1) % n]);
            let c = cross(b - a, q - a);
            // c < -EPS |b - a| |q - a|, without the roots.
            *sees = c < 0.0 && c * c > EPS2 * (b - a).length_squared() * (q - a).length_squared();
            any |= *sees;
        }
        if !any {
            return true;
        }
        // The edges seeing q are consecutive: s is the first, e the last.
        let Some(s) = (0..n).find(|&i| seen[i] && !seen[(i + n - 1) % n]) else {
            return false;
        };
        let mut e = s;
        while seen[(e + 1) % n] {
            e = (e + 1) % n;
        }
        // Keep corners e + 1 round to s, then q.
        let (mut p, mut w) = ([DVec2::ZERO; HULL_MAX + 1], [Vec3::ZERO; HULL_MAX + 1]);
        let mut refs = [0u16; HULL_MAX + 1];
        let mut m = 0;
        let mut k = (e + 1) % n;
        loop {
            p[m] = self.p[k];
            w[m] = self.v[k];
            refs[m] = self.r[k];
            m += 1;
            if k == s {
                break;
            }
            k = (k + 1) % n;
        }
        p[m] = q;
        w[m] = v;
        refs[m] = r;
        m += 1;
        // Drop corners that no longer turn.
        let mut out = 0;
        for i in 0..m {
            let (prev, next) = (p[(i + m - 1) % m], p[(i + 1) % m]);
            let (d0, d1) = (p[i] - prev, next - p[i]);
            let c = cross(d0, d1);
            if c > 0.0 && c * c > EPS2 * d0.length_squared() * d1.length_squared() {
                if out >= HULL_MAX {
                    return false;
                }
                self.p[out] = p[i];
                self.v[out] = w[i];
                self.r[out] = refs[i];
                out += 1;
            }
        }
        self.n = out;
        out >= 3
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn facet_runs(tris: &[Triangle]) -> Vec<u16> {
        Facets::find(tris).runs
    }

    /// The outline of the facet starting at `first`, checked to be one.
    fn outline(f: &Facets, first: usize, tris: &[Triangle]) -> ([Vec3; FACET_MAX], usize) {
        f.outline(first, &tris[first..first + f.run(first)])
            .expect("a facet of several triangles has an outline")
    }

    fn v(x: f32, y: f32, z: f32) -> Vec3 {
        Vec3::new(x, y, z)
    }

    /// An n x n grid of quads on the floor y = 1, two triangles a quad, row by row.
    fn grid(n: usize, size: f32) -> Vec<Triangle> {
        let mut out = Vec::new();
        // Corners from their indices, shared exactly, as an indexed mesh's are.
        let at =
            |c: usize, r: usize| v(c as f32 * size / n as f32, 1.0, r as f32 * size / n as f32);
        for r in 0..n {
            for c in 0..n {
                let (a, b, cc, d) = (at(c, r), at(c + 1, r), at(c + 1, r + 1), at(c, r + 1));
                out.push([a, d, cc]);
                out.push([a, cc, b]);
            }
        }
        out
    }

    #[test]
    fn a_tessellated_face_is_one_facet() {
        let tris = grid(18, 3.6);
        let f = Facets::find(&tris);
        assert_eq!(f.runs[0] as usize, tris.len());
        let (corners, n) = outline(&f, 0, &tris);
        assert_eq!(n, 4);
        for c in &corners[..4] {
            assert!(c.x == 0.0 || (c.x - 3.6).abs() < 1e-5, "{c}");
            assert!(c.z == 0.0 || (c.z - 3.6).abs() < 1e-5, "{c}");
        }
    }

    #[test]
    fn separate_faces_in_one_plane_stay_apart() {
        // Two cartons' tops side by side, a gap between.
        let mut tris = grid(1, 1.0);
        tris.extend(
            grid(1, 1.0)
                .into_iter()
                .map(|t| t.map(|p| p + v(1.5, 0.0, 0.0))),
        );
        assert_eq!(facet_runs(&tris), vec![2, 0, 2, 0]);
    }

    #[test]
    fn an_l_shape_is_cut_where_it_turns() {
        // Row 0 of two quads, then one quad of row 1 at its start: the union is an L.
        let all = grid(2, 2.0);
        let tris = [all[0], all[1], all[2], all[3], all[4], all[5]];
        let runs = facet_runs(&tris);
        assert_eq!(runs[0], 4, "{runs:?}");
        assert_eq!(runs[4], 2, "{runs:?}");
    }

    #[test]
    fn a_disc_becomes_fans_of_at_most_eight_corners() {
        let n = 32;
        let p = |k: usize| {
            let a = k as f32 / n as f32 * std::f32::consts::TAU;
            v(a.cos(), 0.0, -a.sin())
        };
        let tris: Vec<Triangle> = (0..n).map(|k| [v(0.0, 0.0, 0.0), p(k), p(k + 1)]).collect();
        let f = Facets::find(&tris);
        let runs = &f.runs;
        let mut i = 0;
        while i < n {
            let len = runs[i] as usize;
            assert!((2..=6).contains(&len), "{runs:?}");
            assert_eq!(outline(&f, i, &tris).1, len + 2);
            i += len;
        }
        assert!(runs.iter().filter(|&&r| r > 0).count() <= 6, "{runs:?}");
    }

    #[test]
    fn turned_or_doubled_or_tilted_triangles_stay_alone() {
        let q = grid(1, 1.0);
        // The same face wound the other way (a double-sided floor).
        let flipped = [q[0], q[1], [q[0][0], q[0][2], q[0][1]]];
        assert_eq!(facet_runs(&flipped)[..2], [2, 0]);
        assert_eq!(facet_runs(&flipped)[2], 1);
        // A triangle twice: the union is smaller than the sum.
        assert_eq!(facet_runs(&[q[0], q[0]]), vec![1, 1]);
        // The second half of the quad raised at one corner.
        let mut bent = q.clone();
        bent[1][2].y += 0.01;
        assert_eq!(facet_runs(&bent), vec![1, 1]);
    }

    #[test]
    fn runs_fall_apart_where_a_triangle_is_dropped() {
        // Two quads and a triangle on the floor.
        let mut tris = grid(1, 1.0);
        tris.extend(
            grid(1, 1.0)
                .into_iter()
                .map(|t| t.map(|p| p + v(2.0, 0.0, 0.0))),
        );
        tris.push([v(5.0, 1.0, 0.0), v(5.0, 1.0, 1.0), v(6.0, 1.0, 0.0)]);
        let f = Facets::find(&tris);
        assert_eq!(f.runs, vec![2, 0, 2, 0, 1]);
        assert_eq!((f.start(1), f.start(3), f.start(4)), (0, 2, 4));
        let kept = f.kept(|k| k != 1);
        assert_eq!(kept.runs, vec![1, 2, 0, 1]);
        // The second quad's outline, now the second triangle's on.
        let kept_tris: Vec<Triangle> = [0, 2, 3, 4].map(|k| tris[k]).to_vec();
        assert_eq!(outline(&kept, 1, &kept_tris), outline(&f, 2, &tris));
        // Taken out and put back.
        let mut g = f.clone();
        g.remove(0..2);
        assert_eq!(g.runs, vec![2, 0, 1]);
        assert_eq!(outline(&g, 0, &tris[2..]), outline(&f, 2, &tris));
        let mut h = Facets::find(&tris[..2]);
        h.append(&g);
        assert_eq!(h, f);
        h.replace(2, &Facets::find(&[tris[2], tris[4], tris[3]]));
        assert_eq!(h.runs, vec![2, 0, 1, 1, 1]);
        assert_eq!(h.outlines.len(), 1);
    }

    fn inside(t: &Triangle, x: f64, z: f64) -> bool {
        let e = |a: Vec3, b: Vec3| {
            (b.x as f64 - a.x as f64) * (z - a.z as f64)
                - (b.z as f64 - a.z as f64) * (x - a.x as f64)
        };
        let (d0, d1, d2) = (e(t[0], t[1]), e(t[1], t[2]), e(t[2], t[0]));
        let tol = 1e-4;
        (d0 >= -tol && d1 >= -tol && d2 >= -tol) || (d0 <= tol && d1 <= tol && d2 <= tol)
    }

    proptest! {
        /// Whatever coplanar triangles come in, a facet's outline covers only what its
        /// triangles cover (no phantom floor): points spread over the outline each lie in
        /// one of them. Checked by point-in-triangle tests, not by the outline's own area.
        #[test]
        fn a_facet_covers_only_its_triangles(
            // Corners on a small lattice so that triangles share corners and edges often.
            pts in prop::collection::vec((0u8..5, 0u8..5), 3..40),
        ) {
            let p = |(a, b): (u8, u8)| v(a as f32 * 0.5, 2.0, b as f32 * 0.5);
            let tris: Vec<Triangle> = pts
                .windows(3)
                .map(|w| [p(w[0]), p(w[1]), p(w[2])])
                .filter(|t| (t[1] - t[0]).cross(t[2] - t[0]).y < -1e-6)
                .collect();
            let f = Facets::find(&tris);
            let runs = &f.runs;
            let mut i = 0;
            while i < tris.len() {
                let len = runs[i] as usize;
                prop_assert!(len >= 1);
                let members = &tris[i..i + len];
                if len > 1 {
                    let (c, n) = outline(&f, i, &tris);
                    // Points on a fine lattice inside the outline (its corners' fan).
                    for k in 1..n - 1 {
                        for a in 0..=10 {
                            for b in 0..=(10 - a) {
                                let (wa, wb) = (a as f64 / 10.0, b as f64 / 10.0);
                                let q = c[0].as_dvec3() * (1.0 - wa - wb)
                                    + c[k].as_dvec3() * wa
                                    + c[k + 1].as_dvec3() * wb;
                                prop_assert!(
                                    members.iter().any(|t| inside(t, q.x, q.z)),
                                    "point {q} of facet {i}..{} lies in none of its triangles",
                                    i + len
                                );
                            }
                        }
                    }
                }
                i += len;
            }
        }
    }
}
