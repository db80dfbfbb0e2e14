//! Builds scenes from simple solids (boxes, wedges, stairs): for tests, the demo and generators.

use crate::scene::{Role, Scene, WorldObject};
use glam::DVec3;
use std::fmt::Write;
use std::path::Path;

#[derive(Debug, Clone, Default)]
pub struct SceneBuilder {
    pub objects: Vec<WorldObject>,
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
        let (a, b) = (min, max);
        self.hexahedron(
            name,
            role,
            [
                d(a.x, a.y, a.z),
                d(b.x, a.y, a.z),
                d(b.x, a.y, b.z),
                d(a.x, a.y, b.z),
                d(a.x, b.y, a.z),
                d(b.x, b.y, a.z),
                d(b.x, b.y, b.z),
                d(a.x, b.y, b.z),
            ],
        )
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
