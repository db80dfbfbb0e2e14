//! Framed rectangles: few, exact partitions, planar, with symmetric portals.

use crate::common::*;
use driveway_core::pipeline::ClassPlan;
use driveway_core::rects::FramedRects;
use driveway_core::scene::Role;
use driveway_core::scene::builder::SceneBuilder;
use driveway_core::surface::{NONE, SURFACE_TILE};
use driveway_core::vehicle::Preset;
use driveway_core::voxel::Voxels;

/// Checks the invariants every decomposition must hold.
pub fn check_rects(vox: &Voxels, p: &ClassPlan) {
    let rects: &FramedRects = &p.rects;
    let mut covered = 0u64;
    for s in 0..vox.spans.len() {
        let r = rects.rect_of(vox, s);
        assert_eq!(
            r != NONE,
            p.surface.reached[s],
            "span {s}: rect iff reached"
        );
        if r != NONE {
            let rc = &rects.rects[r as usize];
            let (x, z) = vox.span_cell(s);
            assert!(x >= rc.x0 && x < rc.x1 && z >= rc.z0 && z < rc.z1);
            let h = rc.height_at(x as f32 + 0.5, z as f32 + 0.5);
            assert!(
                (h - vox.spans[s].height).abs() < 0.01,
                "planar: {h} vs {}",
                vox.spans[s].height
            );
            covered += 1;
        }
    }
    let total: u64 = rects.rects.iter().map(|r| r.cells()).sum();
    assert_eq!(total, covered, "rectangles exactly partition the surface");
    assert_eq!(covered as usize, p.surface.cells);
    for (r, rc) in rects.rects.iter().enumerate() {
        let frame: Vec<_> = rc.frame().collect();
        let w = (rc.x1 - rc.x0) as usize;
        let h = (rc.z1 - rc.z0) as usize;
        let expect = if w == 1 || h == 1 {
            w * h
        } else {
            2 * (w + h) - 4
        };
        assert_eq!(frame.len(), expect);
        for p in rects.neighbours(r) {
            assert_eq!(p.from as usize, r);
            assert!(p.lo < p.hi);
            let back = rects
                .neighbours(p.to as usize)
                .iter()
                .any(|q| q.to as usize == r && q.side == (p.side + 2) % 4);
            assert!(back, "portal {p:?} has no way back");
        }
    }
}

#[test]
fn empty_hall_is_one_rectangle() {
    let mut b = SceneBuilder::new();
    floor(&mut b, 40.0, 30.0);
    let (vox, p) = surface(&b, &Preset::Forklift.class(), d(20.0, 0.0, 15.0));
    let p = p.unwrap();
    // One rectangle per surface tile (rectangles never cross a tile's border, so an edit
    // recuts only the tiles it reaches): 13 x 10 tiles of 3.2 m.
    let t = SURFACE_TILE;
    assert_eq!(p.rects.rects.len(), 130);
    for r in &p.rects.rects {
        assert_eq!(r.x0 / t, (r.x1 - 1) / t);
        assert!(r.x0 % t == 0 || r.x0 == 6, "{r:?}");
        assert!(r.x1 % t == 0 || r.x1 == 394, "{r:?}");
        assert!(r.z0 % t == 0 || r.z0 == 6, "{r:?}");
        assert!(r.z1 % t == 0 || r.z1 == 294, "{r:?}");
    }
    check_rects(&vox, &p);
    // The forklift's centre keeps 0.6 m from the outer walls' drop.
    let area = p.surface.area_m2(&vox);
    assert!((area - 38.8 * 28.8).abs() < 5.0, "area {area}");
}

#[test]
fn hall_with_machines_is_a_handful_of_rectangles() {
    let mut b = SceneBuilder::new();
    floor(&mut b, 40.0, 30.0);
    for (i, (x, z)) in [(5.0, 5.0), (20.0, 8.0), (30.0, 20.0), (10.0, 22.0)]
        .iter()
        .enumerate()
    {
        b.cuboid(
            &format!("m{i}"),
            Role::Machine,
            d(*x, 0.0, *z),
            d(x + 3.0, 1.5, z + 2.0),
        );
    }
    let (vox, p) = surface(&b, &Preset::Forklift.class(), d(1.0, 0.0, 1.0));
    let p = p.unwrap();
    check_rects(&vox, &p);
    let n = p.rects.rects.len();
    // Rounded erosion corners cost a few rectangles each, on top of one per tile.
    assert!(n <= 130 + 80, "{n} rectangles for four machines");
    assert!(!p.rects.portals.is_empty());
}
