//! The demo factory (paper sections 6 and 7): multi-floor routes, stairs, belts, overhangs, the truck.

use crate::check::Checker;
use crate::paths::query;
use driveway_core::factory::{FactoryParams, factory, named_points};
use driveway_core::path::PathResult;
use driveway_core::pipeline::plan_class;
use driveway_core::vehicle::{Preset, VehicleClass};
use driveway_core::voxel::{Resolution, VoxelParams, Voxels, voxelize};
use glam::DVec3;

struct Factory {
    scene: driveway_core::scene::Scene,
    vox: Voxels,
}

fn build(docked: bool) -> Factory {
    let params = FactoryParams {
        detail: 1,
        truck_docked: docked,
    };
    let scene = factory(&params).build();
    let (_, hi) = scene.local_bounds();
    let grid = VoxelParams::resolve(Resolution::Cell(0.1), None, hi).unwrap();
    let vox = voxelize(&scene, &grid, false);
    Factory { scene, vox }
}

fn path(f: &Factory, c: &VehicleClass, from: DVec3, to: DVec3) -> PathResult {
    let plan = plan_class(&f.vox, c, from).expect("start on the surface");
    query(&f.vox, &plan, from, to)
}

/// Points along a polyline every 0.1 m.
fn samples(points: &[DVec3]) -> Vec<DVec3> {
    let mut out = Vec::new();
    for w in points.windows(2) {
        let n = (w[0].distance(w[1]) / 0.1).ceil().max(1.0) as usize;
        out.extend((0..n).map(|k| w[0].lerp(w[1], k as f64 / n as f64)));
    }
    out.extend(points.last());
    out
}

fn lm() -> driveway_core::factory::NamedPoints {
    named_points(&FactoryParams::default())
}

#[test]
fn forklift_from_floor_three_to_the_truck_bed_uses_both_ramps() {
    let f = build(true);
    let lm = lm();
    let c = Preset::Forklift.class();
    let r = path(&f, &c, lm.floor3_forklift_start, lm.truck_bed);
    assert!(r.found, "{:?}", r.reason);
    // Heights strictly between floors 3 and 2, then between floor 2 and the ground.
    let along = samples(&r.points);
    assert!(
        along.iter().any(|p| p.y > 4.5 && p.y < 7.5 && p.z > 28.5),
        "ramp B"
    );
    assert!(
        along.iter().any(|p| p.y > 0.5 && p.y < 3.5 && p.z < 3.5),
        "ramp A"
    );
    assert!(
        (r.points.last().unwrap().y - 1.2).abs() < 0.01,
        "ends on the load bed"
    );
    let problems = Checker::new(&f.scene).check(&c, &r.points, 0.02);
    assert!(problems.is_empty(), "{problems:?}");
}

#[test]
fn worker_takes_the_stairs_and_beats_the_forklift() {
    let f = build(true);
    let lm = lm();
    let w = path(
        &f,
        &Preset::Worker.class(),
        lm.worker_floor3,
        lm.worker_ground,
    );
    assert!(w.found, "{:?}", w.reason);
    // On the stairs: x 1..4, at heights between the floors.
    let along = samples(&w.points);
    assert!(
        along.iter().any(|p| p.x < 4.2 && p.y > 4.5 && p.y < 7.5),
        "upper stairs"
    );
    assert!(
        along.iter().any(|p| p.x < 4.2 && p.y > 0.5 && p.y < 3.5),
        "lower stairs"
    );
    let fl = path(
        &f,
        &Preset::Forklift.class(),
        lm.worker_floor3,
        lm.worker_ground,
    );
    assert!(fl.found);
    assert!(
        w.length_m < fl.length_m,
        "worker {} vs forklift {}",
        w.length_m,
        fl.length_m
    );
    let problems = Checker::new(&f.scene).check(&Preset::Worker.class(), &w.points, 0.02);
    assert!(problems.is_empty(), "{problems:?}");
}

#[test]
fn packet_stays_on_the_belts_and_runs_through_the_packaging_tunnel() {
    let f = build(true);
    let lm = lm();
    let c = Preset::Packet.class();
    let plan = plan_class(&f.vox, &c, lm.belt_start).unwrap();
    for s in (0..f.vox.spans.len()).filter(|&s| plan.surface.reached[s]) {
        let p = f.vox.to_world(f.vox.span_point(s));
        assert!(p.y >= 8.85, "packet surface left the belts at {p}");
    }
    let r = query(&f.vox, &plan, lm.belt_start, lm.belt_end);
    assert!(r.found, "{:?}", r.reason);
    assert!(
        samples(&r.points)
            .iter()
            .any(|p| p.x > 35.0 && p.x < 38.0 && p.distance(lm.tunnel) < 0.5),
        "through the packaging machine: {:?}",
        r.points
    );
}

#[test]
fn pipes_stop_the_tall_forklift_not_the_short_one() {
    let f = build(true);
    let lm = lm();
    let mut c = Preset::Forklift.class();
    c.height = 1.8;
    let short = path(&f, &c, lm.pipes_near, lm.pipes_far);
    c.height = 2.2;
    let tall = path(&f, &c, lm.pipes_near, lm.pipes_far);
    assert!(short.found && tall.found);
    let under = |r: &PathResult| {
        r.points
            .windows(2)
            .any(|w| (w[0].z - 17.9) * (w[1].z - 17.9) <= 0.0 && w[0].x > 36.3)
    };
    assert!(under(&short), "1.8 m passes under the pipes");
    assert!(!under(&tall), "2.2 m does not");
    assert!(tall.length_m > short.length_m + 5.0, "the bypass is longer");
    let problems = Checker::new(&f.scene).check(&c, &tall.points, 0.02);
    assert!(problems.is_empty(), "{problems:?}");
}

#[test]
fn truck_moved_away_leaves_the_load_bed_unreachable() {
    let lm_docked = lm();
    let f = build(false);
    let away = named_points(&FactoryParams {
        detail: 1,
        truck_docked: false,
    });
    let c = Preset::Forklift.class();
    let r = path(&f, &c, lm_docked.dock_top, away.truck_bed);
    assert!(!r.found);
    let r = path(&f, &c, lm_docked.dock_top, lm_docked.truck_bed);
    assert!(!r.found, "nothing to drive on where the bed was");
}

/// A facet (a run of coplanar triangles, cut as one polygon) gives the voxels its triangles
/// give one by one, up to where pieces of one curved surface meet in a cell: on the detail-3
/// factory, whose machines' faces are grids of triangles and whose pipes and tanks are
/// tessellated, the same spans but in a handful of columns, the same forklift surface, and
/// the same routes.
#[test]
fn facets_give_the_voxels_and_routes_their_triangles_give() {
    let with = factory(&FactoryParams {
        detail: 3,
        truck_docked: true,
    })
    .build();
    let runs = with.facets.runs.iter().filter(|&&r| r > 0).count();
    assert!(
        runs * 4 < with.triangles.len(),
        "{runs} facets of {} triangles",
        with.triangles.len()
    );
    let mut without = with.clone();
    without.facets = Default::default();
    let (_, hi) = with.local_bounds();
    let grid = VoxelParams::resolve(Resolution::Cell(0.1), None, hi).unwrap();
    let (a, b) = (
        voxelize(&with, &grid, false),
        voxelize(&without, &grid, false),
    );
    assert_eq!(a.spans.len(), b.spans.len());
    // Where pieces of a curved or tessellated face meet in a cell without covering its
    // centre, a span's height is extrapolated from its piece: from the facet's piece rather
    // than one triangle's (a long strip of a tank gives one height along it, not one per
    // triangle's slant). Otherwise levels and heights agree to rounding.
    let columns = a.columns.len() - 1;
    let mut differ = 0;
    let mut floor_dh = 0f32;
    for c in 0..columns {
        let (x, y) = (a.column_spans(c), b.column_spans(c));
        assert_eq!(x.len(), y.len(), "column {c}");
        let mut same = true;
        for (i, j) in x.zip(y) {
            let (p, q) = (a.spans[i], b.spans[j]);
            assert!(
                p.bottom.abs_diff(q.bottom) <= 1 && p.top.abs_diff(q.top) <= 1,
                "span levels at {:?}",
                a.span_cell(i)
            );
            if b.normal(j).y > 0.7 {
                floor_dh = floor_dh.max((p.height - q.height).abs());
            }
            same &= (p.bottom, p.top, p.extent) == (q.bottom, q.top, q.extent)
                && (p.height - q.height).abs() <= 1e-4;
        }
        differ += usize::from(!same);
    }
    assert!(
        differ * 100 < columns,
        "{differ} of {columns} columns differ"
    );
    assert!(
        floor_dh < grid.cell_height,
        "floor heights {floor_dh} apart"
    );
    let lm = lm();
    let c = Preset::Forklift.class();
    let (fa, fb) = (
        Factory {
            scene: with,
            vox: a,
        },
        Factory {
            scene: without,
            vox: b,
        },
    );
    let plan = |f: &Factory| plan_class(&f.vox, &c, lm.floor3_forklift_start).unwrap();
    let (pa, pb) = (plan(&fa), plan(&fb));
    assert!(pa.surface.reached == pb.surface.reached, "the same surface");
    for to in [lm.truck_bed, lm.dock_top] {
        let (ra, rb) = (
            path(&fa, &c, lm.floor3_forklift_start, to),
            path(&fb, &c, lm.floor3_forklift_start, to),
        );
        assert!(ra.found && rb.found);
        assert!(
            (ra.length_m - rb.length_m).abs() <= 1e-6 * rb.length_m,
            "{} vs {}",
            ra.length_m,
            rb.length_m
        );
    }
}

/// Spans name their top triangle by its number in the scene: removing an object renumbers
/// every later object's triangles, so the columns copied from the old grid must be
/// renumbered too, or they would name other triangles than a full run's.
#[test]
fn removing_a_machine_re_rasterizes_its_columns_and_renumbers_the_rest_as_a_full_run() {
    let with = factory(&FactoryParams {
        detail: 1,
        truck_docked: true,
    })
    .build();
    // An object in the middle of the list, inside the site (the bounds stay).
    let k = with
        .objects
        .iter()
        .position(|o| o.name == "packer_g1")
        .expect("a packer in the demo");
    assert!(k + 1 < with.objects.len());
    let gone = with.objects[k].triangles.clone();
    let mut without = with.clone();
    without.triangles.drain(gone.clone());
    without.facets.remove(gone.clone());
    without.objects.remove(k);
    for o in &mut without.objects[k..] {
        o.triangles = o.triangles.start - gone.len()..o.triangles.end - gone.len();
    }
    assert_eq!(without.local_bounds(), with.local_bounds());
    let region = driveway_core::pipeline::changed_region(&with, &without)
        .expect("same grid")
        .expect("the packer went");
    let map = driveway_core::voxel::face_map(&with, &without).expect("renumbered");
    let (_, hi) = with.local_bounds();
    let params = VoxelParams::resolve(Resolution::Cell(0.1), None, hi).unwrap();
    for mirror in [false, true] {
        let old = voxelize(&with, &params, mirror);
        let full = voxelize(&without, &params, mirror);
        let part =
            driveway_core::voxel::revoxelize(&old, &without, &params, mirror, region, Some(&map))
                .expect("same grid");
        assert_eq!(part.columns, full.columns, "mirror {mirror}");
        assert!(part.spans == full.spans, "mirror {mirror}");
        assert!(part.normals == full.normals, "mirror {mirror}");
        // Without the renumbering the copied columns name the wrong triangles.
        let stale = driveway_core::voxel::revoxelize(&old, &without, &params, mirror, region, None)
            .expect("same grid");
        assert!(stale.spans != full.spans, "mirror {mirror}");
    }
}

#[test]
fn moving_the_truck_re_rasterizes_only_its_columns_with_the_same_voxels_as_a_full_run() {
    let scene = |docked| {
        factory(&FactoryParams {
            detail: 1,
            truck_docked: docked,
        })
        .build()
    };
    let (away, docked) = (scene(false), scene(true));
    let region = driveway_core::pipeline::changed_region(&away, &docked)
        .expect("same objects")
        .expect("the truck moved");
    // Only the truck's old and new places: a small part of the site.
    let (_, hi) = docked.local_bounds();
    let size = region.1 - region.0;
    assert!(size.x * size.y < 0.1 * hi.x * hi.z, "{region:?}");
    for cell in [0.1f32, 0.07] {
        let params = VoxelParams::resolve(Resolution::Cell(cell), None, hi).unwrap();
        for mirror in [false, true] {
            let old = voxelize(&away, &params, mirror);
            let full = voxelize(&docked, &params, mirror);
            let part =
                driveway_core::voxel::revoxelize(&old, &docked, &params, mirror, region, None)
                    .expect("same grid");
            assert_eq!(part.columns, full.columns, "cell {cell}, mirror {mirror}");
            assert_eq!(part.span_column, full.span_column);
            assert!(part.spans == full.spans, "cell {cell}, mirror {mirror}");
            assert!(part.normals == full.normals, "cell {cell}, mirror {mirror}");
            assert_ne!(old.spans, full.spans, "the move changed something");
        }
    }
    // Nothing moved: nothing to redo.
    assert_eq!(
        driveway_core::pipeline::changed_region(&docked, &scene(true)),
        Some(None)
    );
}

/// Every corpus style makes about the triangles asked for (`huge` stays small on purpose),
/// and Recast's agent (2.0 m high, 1.2 m wide, 0.9 m climb, 45°) drives from the ground
/// floor up the ramp to the mezzanine across it.
#[test]
fn every_corpus_style_is_its_size_and_crosses_the_floors() {
    use driveway_core::factory::corpus::{GROUND_POINT, MEZZANINE_POINT, Style, corpus};
    use driveway_core::path::NavGraph;
    let mut agent = driveway_core::vehicle::Preset::Worker.class();
    (
        agent.height,
        agent.width,
        agent.max_step,
        agent.max_slope_deg,
    ) = (2.0, 1.2, 0.9, 45.0);
    let target = 20_000;
    for style in Style::ALL {
        let b = corpus(style, target);
        let raw: usize = b.objects.iter().map(|o| o.triangles.len()).sum();
        if style == Style::Huge {
            assert!(raw < 1_000, "{}: {raw}", style.name());
        } else {
            assert!(
                raw > target / 2 && raw < target * 2,
                "{}: {raw} triangles for {target}",
                style.name()
            );
        }
        let scene = b.build();
        if style == Style::Degenerate {
            assert!(
                !scene.warnings.is_empty(),
                "the degenerate and repeated ones are counted"
            );
        }
        let (vox, p) = crate::common::surface(&b, &agent, GROUND_POINT);
        let p = p.unwrap_or_else(|e| panic!("{}: {e}", style.name()));
        let r = NavGraph::build(&vox, &p.rects).find_path(
            &vox,
            &p.surface,
            GROUND_POINT,
            MEZZANINE_POINT,
        );
        assert!(r.found, "{}: {:?}", style.name(), r.reason);
        assert!(
            r.length_m > 76.0 && r.length_m < 140.0,
            "{}: {} m",
            style.name(),
            r.length_m
        );
    }
}
