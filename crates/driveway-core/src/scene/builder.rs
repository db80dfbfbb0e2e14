//! Builds scenes from simple solids (boxes, wedges, stairs, tessellated solids, prisms): for
//! tests, the demo factory and generators.

use crate::scene::{Role, Scene, WorldObject};
use glam::DVec3;
use std::f64::consts::TAU;
use std::fmt::Write;
use std::path::Path;

#[derive(Debug, Clone, Default)]
pub struct SceneBuilder {
    pub objects: Vec<WorldObject>,
}

/// The corners of the box `a..b` in [`SceneBuilder::hexahedron`]'s order.
pub(crate) fn box_corners(a: DVec3, b: DVec3) -> [DVec3; 8] {
    [
        d(a.x, a.y, a.z),
        d(b.x, a.y, a.z),
        d(b.x, a.y, b.z),
        d(a.x, a.y, b.z),
        d(a.x, b.y, a.z),
        d(b.x, b.y, a.z),
        d(b.x, b.y, b.z),
        d(a.x, b.y, b.z),
    ]
}

fn d(x: f64, y: f64, z: f64) -> DVec3 {
    DVec3::new(x, y, z)
}

impl SceneBuilder {
    pub fn new() -> Self {
        Self::default()
    }

    fn object(&mut self, name: &str, role: Role) -> &mut WorldObject {
        if self.objects.last().is_none_or(|o| o.name != name) {
            self.objects.push(WorldObject {
                name: name.to_string(),
                role,
                triangles: Vec::new(),
                facets: Default::default(),
            });
        }
        self.objects.last_mut().unwrap()
    }

    /// A one-sided quad; its front (normal) side is where the points run counter-clockwise.
    pub fn quad(&mut self, name: &str, role: Role, p: [DVec3; 4]) -> &mut Self {
        let o = self.object(name, role);
        for t in [[p[0], p[1], p[2]], [p[0], p[2], p[3]]] {
            if (t[1] - t[0]).cross(t[2] - t[0]).length() > 1e-12 {
                o.triangles.push(t);
            }
        }
        self
    }

    /// A closed solid from 8 corners: bottom (x0z0, x1z0, x1z1, x0z1) then top in the same
    /// order. Faces are wound outward; zero-area faces (wedges) are left out.
    pub fn hexahedron(&mut self, name: &str, role: Role, c: [DVec3; 8]) -> &mut Self {
        let centre = c.iter().copied().sum::<DVec3>() / 8.0;
        let faces = [
            [0, 1, 2, 3],
            [4, 5, 6, 7],
            [0, 1, 5, 4],
            [1, 2, 6, 5],
            [2, 3, 7, 6],
            [3, 0, 4, 7],
        ];
        let o = self.object(name, role);
        for f in faces {
            let q = f.map(|i| c[i]);
            let fc = q.iter().copied().sum::<DVec3>() / 4.0;
            for t in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
                let n = (t[1] - t[0]).cross(t[2] - t[0]);
                if n.length() <= 1e-12 {
                    continue;
                }
                if n.dot(fc - centre) < 0.0 {
                    o.triangles.push([t[0], t[2], t[1]]);
                } else {
                    o.triangles.push(t);
                }
            }
        }
        self
    }

    /// Axis-aligned closed box.
    pub fn cuboid(&mut self, name: &str, role: Role, min: DVec3, max: DVec3) -> &mut Self {
        self.hexahedron(name, role, box_corners(min, max))
    }

    /// A solid ramp over x0..x1, z0..z1 whose top rises linearly along +z (from y0 at z0 to
    /// y1 at z1) or along +x (`along_x`), standing on `base`.
    #[allow(clippy::too_many_arguments)]
    pub fn ramp(
        &mut self,
        name: &str,
        (x0, x1): (f64, f64),
        (z0, z1): (f64, f64),
        (y0, y1): (f64, f64),
        base: f64,
        along_x: bool,
    ) -> &mut Self {
        let top = |x: f64, z: f64| {
            let t = if along_x {
                (x - x0) / (x1 - x0)
            } else {
                (z - z0) / (z1 - z0)
            };
            y0 + (y1 - y0) * t
        };
        self.hexahedron(
            name,
            Role::Static,
            [
                d(x0, base, z0),
                d(x1, base, z0),
                d(x1, base, z1),
                d(x0, base, z1),
                d(x0, top(x0, z0), z0),
                d(x1, top(x1, z0), z0),
                d(x1, top(x1, z1), z1),
                d(x0, top(x0, z1), z1),
            ],
        )
    }

    /// Solid stairs climbing along +z from `z0`: `steps` treads of depth `run`, each `rise` higher.
    #[allow(clippy::too_many_arguments)]
    pub fn stairs(
        &mut self,
        name: &str,
        (x0, x1): (f64, f64),
        z0: f64,
        run: f64,
        rise: f64,
        steps: u32,
        base: f64,
    ) -> &mut Self {
        for k in 0..steps {
            let za = z0 + run * k as f64;
            self.cuboid(
                name,
                Role::Static,
                d(x0, base, za),
                d(x1, base + rise * (k + 1) as f64, za + run),
            );
        }
        self
    }

    pub fn build(&self) -> Scene {
        Scene::from_world_objects(self.objects.clone(), Vec::new(), Path::new("<builder>"))
            .expect("a builder scene has triangles")
    }

    /// Wavefront OBJ text, one `o` per object.
    pub fn to_obj(&self) -> String {
        let mut s = String::new();
        let mut base = 1usize;
        for o in &self.objects {
            let _ = writeln!(s, "o {}", o.name);
            for t in &o.triangles {
                for p in t {
                    let _ = writeln!(s, "v {} {} {}", p.x, p.y, p.z);
                }
            }
            for i in 0..o.triangles.len() {
                let v = base + i * 3;
                let _ = writeln!(s, "f {} {} {}", v, v + 1, v + 2);
            }
            base += o.triangles.len() * 3;
        }
        s
    }
}

/// Tessellated solids: machines as heavy as real CAD exports.
impl SceneBuilder {
    /// A hexahedron (corners ordered as for [`SceneBuilder::hexahedron`]) with each face split
    /// into an `n` x `n` grid of quads, so machines can weigh as much as real CAD exports.
    /// Each face is wound so that (p1 - p0) x (p2 - p0) points away from the solid's centre,
    /// which is outward for every convex hexahedron whatever order its corners came in.
    pub fn tessellated_hexahedron(&mut self, name: &str, role: Role, c: [DVec3; 8], n: u32) {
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
                    let (p00, p10, p11, p01) =
                        (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                    let quad = if outward {
                        [p00, p10, p11, p01]
                    } else {
                        [p00, p01, p11, p10]
                    };
                    self.quad(name, role, quad);
                }
            }
        }
    }

    /// Axis-aligned box with every face an `n` x `n` grid: 12 n² triangles.
    pub fn tessellated_cuboid(&mut self, name: &str, role: Role, min: DVec3, max: DVec3, n: u32) {
        self.tessellated_hexahedron(name, role, box_corners(min, max), n);
    }

    /// Closed `sides`-gon prism (a cylinder stand-in) from `base` along `axis`, its mantle cut
    /// into `segments` rings: 2 · sides · segments + 2 · sides triangles. With a horizontal axis
    /// and `sides` a multiple of 4 a corner lies exactly `radius` below the axis, so pipes and
    /// wheels have an exact underside.
    #[allow(clippy::too_many_arguments)]
    pub fn prism(
        &mut self,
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
                self.quad(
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
            self.quad(name, role, [base, p1, p0, p0]);
            let (t0, t1) = (ring(k, segments), ring(k + 1, segments));
            self.quad(name, role, [top, t0, t1, t1]);
        }
    }

    /// A box from `p0` to `p1` in a vertical xy-plane (z = 0), `thick` across in that plane
    /// and `width` along z: robot arm links are rarely axis-aligned.
    #[allow(clippy::too_many_arguments)]
    pub fn beam(
        &mut self,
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
        self.tessellated_hexahedron(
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
}
