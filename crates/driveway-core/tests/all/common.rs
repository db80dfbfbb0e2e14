use driveway_core::pipeline::{ClassPlan, plan_class};
use driveway_core::scene::Scene;
use driveway_core::scene::builder::SceneBuilder;
use driveway_core::surface::SeedError;
use driveway_core::vehicle::VehicleClass;
use driveway_core::voxel::{Resolution, VoxelParams, Voxels, voxelize};
use glam::DVec3;
use std::path::{Path, PathBuf};

pub fn d(x: f64, y: f64, z: f64) -> DVec3 {
    DVec3::new(x, y, z)
}

pub fn voxels(scene: &Scene, cell: f32, mirror: bool) -> Voxels {
    let (_, hi) = scene.local_bounds();
    let p = VoxelParams::resolve(Resolution::Cell(cell), None, hi).unwrap();
    voxelize(scene, &p, mirror)
}

/// Surface + rectangles for a class grown from a world seed, at 0.1 m cells.
pub fn surface(
    b: &SceneBuilder,
    c: &VehicleClass,
    seed: DVec3,
) -> (Voxels, Result<ClassPlan, SeedError>) {
    surface_at(b, c, seed, 0.1)
}

pub fn surface_at(
    b: &SceneBuilder,
    c: &VehicleClass,
    seed: DVec3,
    cell: f32,
) -> (Voxels, Result<ClassPlan, SeedError>) {
    let scene = b.build();
    let vox = voxels(&scene, cell, c.up == driveway_core::vehicle::Up::NegY);
    let p = plan_class(&vox, c, seed);
    (vox, p)
}

/// World points of every reached cell centre.
pub fn reached_points(vox: &Voxels, p: &ClassPlan) -> Vec<DVec3> {
    (0..vox.spans.len())
        .filter(|&s| p.surface.reached[s])
        .map(|s| vox.to_world(vox.span_point(s)))
        .collect()
}

/// Whether some reached cell lies within `r` (horizontally) of (x, z) at about height y.
pub fn reaches(vox: &Voxels, p: &ClassPlan, at: DVec3, r: f64) -> bool {
    reached_points(vox, p).iter().any(|q| {
        ((q.x - at.x).powi(2) + (q.z - at.z).powi(2)).sqrt() <= r && (q.y - at.y).abs() < 0.3
    })
}

pub fn floor(b: &mut SceneBuilder, x: f64, z: f64) {
    b.cuboid(
        "floor",
        driveway_core::scene::Role::Floor,
        d(0.0, -0.2, 0.0),
        d(x, 0.0, z),
    );
}

/// A unique scratch folder for one test.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("driveway-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn write(dir: &Path, name: &str, bytes: impl AsRef<[u8]>) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

pub fn shared_mesh(name: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/meshes")
        .join(name);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("skipping: {} not found", p.display());
        None
    }
}

/// An OBJ floor object of flat quads (x0, z0, x1, z1) at y = 0, faces up.
pub fn floor_obj(quads: &[[f64; 4]]) -> String {
    let mut obj = String::from("o floor\n");
    for (i, [x0, z0, x1, z1]) in quads.iter().enumerate() {
        obj += &format!("v {x0} 0 {z0}\nv {x1} 0 {z0}\nv {x1} 0 {z1}\nv {x0} 0 {z1}\n");
        let b = i * 4;
        obj += &format!(
            "f {} {} {}\nf {} {} {}\n",
            b + 1,
            b + 3,
            b + 2,
            b + 1,
            b + 4,
            b + 3
        );
    }
    obj
}
