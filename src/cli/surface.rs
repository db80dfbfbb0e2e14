//! `driveway surface`: driving surfaces grown from a seed, cut into framed rectangles.

use super::args::*;
use clap::Args;
use driveway_core::error::{InputError, Result};
use driveway_core::pipeline::{Planned, ms, plan};
use driveway_core::rects::FramedRects;
use driveway_core::scene::Scene;
use driveway_core::surface::{DrivingSurface, levels};
use driveway_core::vehicle::VehicleClass;
use driveway_core::voxel::Voxels;
use glam::{DVec3, Vec3};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Args, Debug)]
pub struct SurfaceArgs {
    /// Scene: a mesh (.obj, .stl, .gltf, .glb; read as Y-up metres) or a .toml layout (whose objects may say `up = "z"` and `unit = "mm"`).
    pub scene: PathBuf,
    /// Seed point X,Y,Z (world metres) on the floor to grow from [default: the vehicle's home].
    #[arg(long, value_parser = parse_point, allow_hyphen_values = true)]
    pub seed: Option<DVec3>,
    #[command(flatten)]
    pub vehicle: VehicleArgs,
    #[command(flatten)]
    pub grid: GridArgs,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
    /// Write the framed rectangles as OBJ line loops to this file.
    #[arg(long, value_name = "FILE.obj")]
    pub export: Option<PathBuf>,
}

#[derive(Serialize)]
struct Bounds {
    min: [f64; 3],
    max: [f64; 3],
}

#[derive(Serialize)]
struct SurfaceTimings {
    load: f64,
    voxelize: f64,
    surface: f64,
    rectangles: f64,
}

#[derive(Serialize)]
struct VoxelReport {
    cell: f32,
    cell_height: f32,
    columns: [u32; 2],
    spans: usize,
    memory_bytes: usize,
}

#[derive(Serialize)]
struct SurfaceReport {
    vehicle: String,
    class: VehicleClass,
    seed: [f64; 3],
    area_m2: f64,
    cells: usize,
    rectangles: usize,
    portals: usize,
    levels: Vec<f64>,
    bounds: Bounds,
    timings_ms: SurfaceTimings,
    voxels: VoxelReport,
    triangles: usize,
    warnings: Vec<String>,
}

fn surface_bounds(vox: &Voxels, surf: &DrivingSurface) -> Bounds {
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    let half = vox.cell * 0.5;
    for (s, _) in surf.reached.iter().enumerate().filter(|(_, r)| **r) {
        let p = vox.span_point(s);
        for c in [
            p - Vec3::new(half, 0.0, half),
            p + Vec3::new(half, 0.0, half),
        ] {
            let w = vox.to_world(c);
            lo = lo.min(w);
            hi = hi.max(w);
        }
    }
    let r = |v: DVec3| [round(v.x, 3), round(v.y, 3), round(v.z, 3)];
    Bounds {
        min: r(lo),
        max: r(hi),
    }
}

pub fn run(a: &SurfaceArgs) -> Result<()> {
    let t = Instant::now();
    let scene = Scene::load(&a.scene)?;
    let load_ms = ms(t);
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    let params = a.grid.params(&scene, &a.scene)?;
    let requests = a.vehicle.requests(&scene, a.seed)?;
    let planned = plan(&scene, &params, &requests);
    let mut reports = Vec::new();
    for res in &planned.classes {
        let req = &res.request;
        let p = res.plan.as_ref().map_err(|e| {
            let s = req.seed;
            let why = format!(
                "{},{},{} is not on a driving surface for '{}': {e}{}",
                s.x,
                s.y,
                s.z,
                req.class.name,
                driveway_core::surface::nearest_note(s, res.nearest)
            );
            // Without --seed the point is the vehicle's home: name the layout's field.
            match a.seed {
                Some(_) => InputError::arg("--seed", why),
                None => InputError::file(
                    &a.scene,
                    None,
                    format!("[[vehicle]] \"{}\" home {why}", req.class.name),
                ),
            }
        })?;
        let vox = planned.voxels_for(&req.class);
        let seed_w = vox.to_world(vox.span_point(p.surface.seed as usize));
        reports.push(SurfaceReport {
            vehicle: req.class.name.clone(),
            class: req.class.clone(),
            seed: [round(seed_w.x, 3), round(seed_w.y, 3), round(seed_w.z, 3)],
            area_m2: round(p.surface.area_m2(vox), 3),
            cells: p.surface.cells,
            rectangles: p.rects.rects.len(),
            portals: p.rects.portals.len(),
            levels: levels(vox, &p.surface)
                .into_iter()
                .map(|l| round(l, 3))
                .collect(),
            bounds: surface_bounds(vox, &p.surface),
            timings_ms: SurfaceTimings {
                load: round(load_ms, 3),
                voxelize: round(planned.voxelize_ms, 3),
                surface: round(p.surface_ms, 3),
                rectangles: round(p.rects_ms, 3),
            },
            voxels: VoxelReport {
                cell: vox.cell,
                cell_height: vox.cell_height,
                columns: [vox.nx, vox.nz],
                spans: vox.spans.len(),
                memory_bytes: vox.memory_bytes(),
            },
            triangles: scene.triangles.len(),
            warnings: scene.warnings.clone(),
        });
    }
    if let Some(path) = &a.export {
        export_rects(path, &planned)?;
    }
    if a.json {
        let text = if reports.len() == 1 {
            serde_json::to_string_pretty(&reports[0])
        } else {
            serde_json::to_string_pretty(&serde_json::json!({ "vehicles": reports }))
        }
        .expect("reports serialize");
        println!("{text}");
    } else {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "scene {}: {} triangles, {} objects",
            a.scene.display(),
            scene.triangles.len(),
            scene.objects.len()
        );
        if let Some(r) = reports.first() {
            let _ = writeln!(
                s,
                "voxels: cell {} m, height {} m, {} x {} columns, {} spans, {:.1} MB",
                r.voxels.cell,
                r.voxels.cell_height,
                r.voxels.columns[0],
                r.voxels.columns[1],
                r.voxels.spans,
                r.voxels.memory_bytes as f64 / 1e6
            );
        }
        for r in &reports {
            let lv: Vec<String> = r.levels.iter().map(|l| format!("{l:.2}")).collect();
            let _ = writeln!(
                s,
                "{}: {:.1} m² ({} cells), {} rectangles, {} portals, levels [{}] m",
                r.vehicle,
                r.area_m2,
                r.cells,
                r.rectangles,
                r.portals,
                lv.join(", ")
            );
            let _ = writeln!(
                s,
                "  bounds {:?} .. {:?}; timings: load {:.1} ms, voxelize {:.1} ms, surface {:.1} ms, rectangles {:.1} ms",
                r.bounds.min,
                r.bounds.max,
                r.timings_ms.load,
                r.timings_ms.voxelize,
                r.timings_ms.surface,
                r.timings_ms.rectangles
            );
        }
        if let Some(p) = &a.export {
            let _ = writeln!(s, "rectangles written to {}", p.display());
        }
        print!("{s}");
    }
    Ok(())
}

/// OBJ text with one line loop per framed rectangle, lifted 2 cm above its surface.
pub fn rects_obj(
    vox: &Voxels,
    surf: &DrivingSurface,
    rects: &FramedRects,
    out: &mut String,
    base: &mut usize,
) {
    let _ = writeln!(out, "o rects_{}", surf.class.name);
    for r in &rects.rects {
        for c in r.outline(vox.cell) {
            let w = vox.to_world(c + Vec3::Y * 0.02);
            let _ = writeln!(out, "v {:.4} {:.4} {:.4}", w.x, w.y, w.z);
        }
        let b = *base;
        let _ = writeln!(out, "l {} {} {} {} {}", b, b + 1, b + 2, b + 3, b);
        *base += 4;
    }
}

fn export_rects(path: &Path, planned: &Planned) -> Result<()> {
    let mut out = String::from("# Driveway framed rectangles: one line loop per rectangle\n");
    let mut base = 1;
    for res in &planned.classes {
        if let Ok(p) = &res.plan {
            let vox = planned.voxels_for(&res.request.class);
            rects_obj(vox, &p.surface, &p.rects, &mut out, &mut base);
        }
    }
    driveway_core::io::write_output(path, out.as_bytes())
        .map_err(|e| InputError::arg("--export", format!("cannot write {}: {e}", path.display())))
}
