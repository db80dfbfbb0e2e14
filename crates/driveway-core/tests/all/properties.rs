//! Property tests: on random rooms with boxes, the surface keeps every rule, checked against
//! the boxes themselves rather than the voxels.

use crate::common::*;
use crate::rects::check_rects;
use driveway_core::scene::Role;
use driveway_core::scene::builder::SceneBuilder;
use driveway_core::vehicle::Preset;
use proptest::prelude::*;

#[derive(Debug, Clone)]
struct Block {
    x: f64,
    z: f64,
    w: f64,
    l: f64,
    bottom: f64,
    top: f64,
}

fn block() -> impl Strategy<Value = Block> {
    (
        0.0..16.0f64,
        0.0..16.0f64,
        0.3..4.0f64,
        0.3..4.0f64,
        prop_oneof![Just(0.0), 0.0..2.5f64],
        0.1..3.0f64,
    )
        .prop_map(|(x, z, w, l, bottom, h)| Block {
            x,
            z,
            w,
            l,
            bottom,
            top: bottom + h,
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn reached_cells_keep_radius_and_headroom(
        blocks in prop::collection::vec(block(), 1..6),
        radius in 0.15..0.8f64,
        height in 1.0..2.5f64,
        sx in 1.0..19.0f64,
        sz in 1.0..19.0f64,
    ) {
        let mut b = SceneBuilder::new();
        floor(&mut b, 20.0, 20.0);
        for (i, k) in blocks.iter().enumerate() {
            b.cuboid(&format!("b{i}"), Role::Machine, d(k.x, k.bottom, k.z), d(k.x + k.w, k.top, k.z + k.l));
        }
        let mut c = Preset::Forklift.class();
        c.width = (radius * 2.0) as f32;
        c.height = height as f32;
        let (vox, p) = surface(&b, &c, d(sx, 0.0, sz));
        prop_assume!(p.is_ok(), "the seed is not on a surface");
        let p = p.unwrap();
        check_rects(&vox, &p);
        for q in reached_points(&vox, &p) {
            if q.y.abs() > 1e-3 {
                // On top of a block: it must be a real block top.
                prop_assert!(blocks.iter().any(|k| (k.top - q.y).abs() < 1e-3), "{q} floats");
                continue;
            }
            prop_assert!(q.x >= radius - 1e-3 && q.x <= 20.0 - radius + 1e-3);
            prop_assert!(q.z >= radius - 1e-3 && q.z <= 20.0 - radius + 1e-3);
            for k in &blocks {
                // A block is in the way unless the vehicle fits under it.
                if k.bottom >= height {
                    continue;
                }
                let dx = (k.x - q.x).max(q.x - (k.x + k.w)).max(0.0);
                let dz = (k.z - q.z).max(q.z - (k.z + k.l)).max(0.0);
                let dist = (dx * dx + dz * dz).sqrt();
                prop_assert!(dist >= radius - 0.01, "{q} is {dist} from {k:?}, radius {radius}");
            }
        }
    }
}
