//! An independent path checker: the vehicle's body swept along a path against the scene's
//! triangles with parry3d, the floor found by ray casts, steps measured on that floor.

use driveway_core::scene::Scene;
use driveway_core::vehicle::VehicleClass;
use glam::{DVec3, Vec3};
use parry3d::math::Pose;
use parry3d::query::{Ray, RayCast, intersection_test};
use parry3d::shape::{Cylinder, TriMesh};

pub struct Checker {
    mesh: TriMesh,
    origin: DVec3,
}

impl Checker {
    pub fn new(scene: &Scene) -> Checker {
        let mut verts = Vec::with_capacity(scene.triangles.len() * 3);
        let mut idx = Vec::with_capacity(scene.triangles.len());
        for t in &scene.triangles {
            let b = verts.len() as u32;
            verts.extend_from_slice(t);
            idx.push([b, b + 1, b + 2]);
        }
        Checker {
            mesh: TriMesh::new(verts, idx).expect("scene mesh"),
            origin: scene.origin,
        }
    }

    /// Height of the floor under a local point, looking down from `from_above` over it.
    fn floor(&self, p: Vec3, from_above: f32, reach: f32) -> Option<f32> {
        let ray = Ray::new(p + Vec3::Y * from_above, -Vec3::Y);
        self.mesh
            .cast_ray(&Pose::IDENTITY, &ray, reach, false)
            .map(|t| p.y + from_above - t)
    }

    /// Every problem found along the path (world points): contacts, missing floor or
    /// headroom, steps above the class's limits. `slack` shrinks the body's radius to allow
    /// for the grid's resolution.
    pub fn check(&self, class: &VehicleClass, points: &[DVec3], slack: f32) -> Vec<String> {
        let mut problems = Vec::new();
        let r = (class.radius() - slack).max(0.01);
        // Below this the body may meet the floor it stands on (steps, the slope under its radius).
        let bottom = class
            .max_step
            .max(r * class.max_slope_deg.to_radians().tan())
            + 0.02;
        let half = ((class.height - bottom - 0.02) * 0.5).max(0.01);
        let body = Cylinder::new(half, r);
        let climb = class
            .max_step
            .max(0.1 * class.max_slope_deg.to_radians().tan())
            + 0.02;
        let mut last_floor: Option<(Vec3, f32)> = None;
        for w in points.windows(2) {
            let a = (w[0] - self.origin).as_vec3();
            let b = (w[1] - self.origin).as_vec3();
            let n = ((b - a).length() / 0.05).ceil().max(1.0) as usize;
            for k in 0..=n {
                let p = a.lerp(b, k as f32 / n as f32);
                let Some(h) = self.floor(p, 0.3, 0.6) else {
                    problems.push(format!("no floor under {}", p + self.origin.as_vec3()));
                    continue;
                };
                if let Some((q, hq)) = last_floor {
                    let d = Vec3::new(p.x - q.x, 0.0, p.z - q.z).length().max(0.1);
                    let allowed = climb.max(d * class.max_slope_deg.to_radians().tan() + 0.02);
                    if (h - hq).abs() > allowed {
                        problems.push(format!("step of {:.3} m at {}", h - hq, p));
                    }
                }
                last_floor = Some((p, h));
                let centre = Vec3::new(p.x, h + bottom + half, p.z);
                if intersection_test(
                    &Pose::from_translation(centre),
                    &body,
                    &Pose::IDENTITY,
                    &self.mesh,
                )
                .unwrap_or(false)
                {
                    problems.push(format!(
                        "body touches the scene at {}",
                        centre + self.origin.as_vec3()
                    ));
                }
            }
        }
        problems
    }
}
