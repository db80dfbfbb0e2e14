//! The headless command line: `driveway surface ...` and friends.

use crate::error::{InputError, Result};
use crate::pipeline::{ClassRequest, Planned, ms, plan};
use crate::rects::FramedRects;
use crate::scene::Scene;
use crate::surface::{DrivingSurface, levels};
use crate::vehicle::{Preset, Up, VehicleClass, VehicleOverrides};
use crate::voxel::{Resolution, VoxelParams, Voxels};
use clap::{Args, Parser, Subcommand};
use glam::{DVec3, Vec3};
use serde::Serialize;
use std::ffi::OsString;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Parser, Debug)]
#[command(
    name = "driveway",
    version,
    about = "Driving surfaces, framed rectangles and vehicle routes from a factory's 3D geometry",
    long_about = "Driveway works out where forklifts, AGVs, workers, packets and ceiling cranes \
                  can move in a factory layout, from the layout's own triangles.\n\
                  Without a subcommand it opens the layout editor on the built-in demo factory."
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Grow one or more vehicle classes' driving surfaces from a seed and cut them into
    /// framed rectangles.
    #[command(allow_negative_numbers = true)]
    Surface(SurfaceArgs),
    /// Shortest paths for a vehicle class between 3D points.
    #[command(allow_negative_numbers = true)]
    Path(PathArgs),
    /// Run the layout's material flow ([[station]], [[connection]], [[vehicle]]) with travel
    /// times from real paths, and print its statistics.
    Simulate(SimulateArgs),
    /// Open the layout editor (with no arguments at all: on the demo factory).
    Edit(EditArgs),
    /// Plan the built-in demo factory and print a summary.
    Demo,
    /// Write the demo factory (OBJ meshes + factory.toml) to a folder.
    Factory(FactoryArgs),
}

#[derive(Args, Debug)]
struct SimulateArgs {
    /// Layout (.toml) with stations, connections and vehicles.
    layout: PathBuf,
    /// Simulated time to run (seconds).
    #[arg(long)]
    until: f64,
    /// Seed of the random streams (same seed, same layout: same results).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Scheduling policy: nearest (idle vehicle first), earliest (completion), fifo.
    #[arg(long, default_value = "nearest")]
    policy: String,
    /// Horizontal cell size of the driving surfaces (m).
    #[arg(long, default_value_t = 0.1)]
    cell: f32,
    /// Print the statistics as JSON.
    #[arg(long)]
    json: bool,
    /// Write the full event log as CSV.
    #[arg(long, value_name = "FILE.csv")]
    events: Option<PathBuf>,
}

fn simulate_cmd(a: &SimulateArgs) -> Result<()> {
    if !a.until.is_finite() || a.until <= 0.0 || a.until > 1e8 {
        return Err(InputError::arg(
            "--until",
            format!("must be a positive number of seconds, got {}", a.until),
        ));
    }
    let mut policy: Box<dyn crate::sim::Policy> = match a.policy.as_str() {
        "nearest" => Box::new(crate::sim::NearestIdle),
        "earliest" => Box::new(crate::sim::EarliestCompletion),
        "fifo" => Box::new(crate::sim::Fifo),
        other => {
            return Err(InputError::arg(
                "--policy",
                format!("unknown policy '{other}': nearest, earliest or fifo"),
            ));
        }
    };
    let layout = crate::scene::Layout::load(&a.layout)?;
    if layout.stations.is_empty() || layout.connections.is_empty() {
        return Err(InputError::file(
            &a.layout,
            None,
            "no [[station]] or [[connection]] entries to simulate",
        ));
    }
    let (mut travel, vehicles) =
        crate::transport::PathTravel::new(&layout, Resolution::Cell(a.cell))?;
    let model = crate::sim::Model::new(
        layout.stations.clone(),
        layout.connections.clone(),
        vehicles,
    )
    .map_err(|e| InputError::file(&a.layout, None, e))?;
    let t = Instant::now();
    let report = crate::sim::simulate(
        &model,
        &mut travel,
        policy.as_mut(),
        a.until,
        a.seed,
        a.events.is_some(),
    );
    let sim_ms = ms(t);
    if let Some(path) = &a.events {
        let mut csv = String::from("time,event,station,vehicle,token\n");
        for e in &report.log {
            let _ = writeln!(
                csv,
                "{:.3},{},{},{},{}",
                e.time,
                e.event,
                e.station,
                e.vehicle,
                e.token.map(|t| t.to_string()).unwrap_or_default()
            );
        }
        crate::io::write_atomic(path, csv.as_bytes()).map_err(|e| {
            InputError::arg("--events", format!("cannot write {}: {e}", path.display()))
        })?;
    }
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).expect("report serializes")
        );
        return Ok(());
    }
    println!(
        "{:.0} s simulated in {sim_ms:.0} ms: {} events, {} tokens created, {} delivered, {} in the system, {} failed",
        report.until_s,
        report.events,
        report.tokens_created,
        report.tokens_delivered,
        report.tokens_in_system,
        report.tokens_failed
    );
    for v in &report.vehicles {
        println!(
            "  {:<12} utilisation {:>5.1}%  loaded {:>7.0} s  empty {:>7.0} s  load/unload {:>6.0} s  idle {:>7.0} s  {} jobs",
            v.name,
            v.utilisation * 100.0,
            v.loaded_s,
            v.empty_s,
            v.loading_unloading_s,
            v.idle_s,
            v.jobs
        );
    }
    for c in &report.connections {
        println!(
            "  {} -> {}: {} jobs ({:.1}/h), transport mean {:.0} s, p95 {:.0} s, waiting {:.0} s{}",
            c.from,
            c.to,
            c.jobs,
            c.throughput_per_h,
            c.transport_mean_s,
            c.transport_p95_s,
            c.waiting_mean_s,
            if c.failed > 0 {
                format!(", {} FAILED", c.failed)
            } else {
                String::new()
            }
        );
    }
    for s in &report.stations {
        println!(
            "  station {:<16} queue mean {:.2} max {}  blocked {:.0} s",
            s.name, s.queue_mean, s.queue_max, s.blocked_s
        );
    }
    for f in &report.failures {
        println!(
            "  failed at {:.0} s: {} by {}: {}",
            f.time, f.connection, f.vehicle, f.reason
        );
    }
    Ok(())
}

#[derive(Args, Debug)]
struct EditArgs {
    /// Layout to open [default: the built-in demo factory].
    layout: Option<PathBuf>,
    /// Render, save a PNG screenshot here once the plan is on screen, and exit.
    #[arg(long, value_name = "OUT.png")]
    screenshot: Option<PathBuf>,
    /// Frames to render after the plan arrives before the screenshot.
    #[arg(long, default_value_t = 10)]
    frames: u32,
    /// Hide everything above this height (m), e.g. to show one floor.
    #[arg(long, value_name = "M", allow_hyphen_values = true)]
    cut: Option<f32>,
    /// Camera eye and target: EX,EY,EZ,TX,TY,TZ (world metres).
    #[arg(long, value_name = "EYE,TARGET", allow_hyphen_values = true)]
    camera: Option<String>,
    /// Routes to show: VEHICLE:X,Y,Z:X,Y,Z (repeatable).
    #[arg(long, value_name = "VEHICLE:FROM:TO")]
    route: Vec<String>,
    /// Once the plan is on screen, move an object (as a drag would): OBJECT:X,Y,Z. The log
    /// shows how long the replan took to reach the screen.
    #[arg(long = "move", value_name = "OBJECT:X,Y,Z", allow_hyphen_values = true)]
    then_move: Option<String>,
    /// Start the material-flow simulation paused at this simulation time (s): the vehicles
    /// are shown where they are then.
    #[arg(long, value_name = "SECONDS")]
    sim_time: Option<f64>,
}

/// The demo factory written to a per-user scratch folder (it is generated, not stored).
fn demo_layout() -> Result<crate::scene::Layout> {
    let dir = std::env::temp_dir().join(format!("driveway-demo-{}", std::process::id()));
    crate::factory::write_assets(&dir, &crate::factory::FactoryParams::default())
        .map_err(|e| InputError::arg("demo", format!("cannot write {}: {e}", dir.display())))?;
    crate::scene::Layout::load(&dir.join("factory.toml"))
}

fn edit_cmd(a: &EditArgs) -> Result<()> {
    let layout = match &a.layout {
        Some(p) => crate::scene::Layout::load(p)?,
        None => demo_layout()?,
    };
    // Check the meshes now so a bad file is an error message, not an empty window.
    crate::ecs::Document::new(layout.clone())?;
    let camera = match &a.camera {
        None => None,
        Some(s) => {
            let v: Vec<f32> = s
                .split(',')
                .map(|x| x.trim().parse::<f32>())
                .collect::<std::result::Result<_, _>>()
                .map_err(|_| InputError::arg("--camera", format!("'{s}' is not six numbers")))?;
            if v.len() != 6 || !v.iter().all(|x| x.is_finite()) {
                return Err(InputError::arg(
                    "--camera",
                    format!("'{s}' is not six numbers"),
                ));
            }
            Some((Vec3::new(v[0], v[1], v[2]), Vec3::new(v[3], v[4], v[5])))
        }
    };
    let mut routes = Vec::new();
    for r in &a.route {
        let parts: Vec<&str> = r.split(':').collect();
        if parts.len() != 3 {
            return Err(InputError::arg(
                "--route",
                format!("'{r}': expected VEHICLE:X,Y,Z:X,Y,Z"),
            ));
        }
        let from = parse_point(parts[1]).map_err(|e| InputError::arg("--route", e))?;
        let to = parse_point(parts[2]).map_err(|e| InputError::arg("--route", e))?;
        routes.push(crate::ecs::RouteRequest {
            vehicle: parts[0].to_string(),
            from,
            to,
        });
    }
    let then_move = match &a.then_move {
        None => None,
        Some(m) => {
            let (name, p) = m.split_once(':').ok_or_else(|| {
                InputError::arg("--move", format!("'{m}': expected OBJECT:X,Y,Z"))
            })?;
            let p = parse_point(p).map_err(|e| InputError::arg("--move", e))?;
            Some((name.to_string(), p.to_array()))
        }
    };
    if let Some(t) = a.sim_time
        && !(t.is_finite() && t >= 0.0)
    {
        return Err(InputError::arg(
            "--sim-time",
            format!("{t}: expected seconds >= 0"),
        ));
    }
    let sim_time = a.sim_time;
    crate::editor::run(
        layout,
        crate::editor::EditorOptions {
            screenshot: a.screenshot.clone(),
            frames: a.frames,
            cut: a.cut,
            camera,
            routes,
            then_move,
            sim_time,
        },
    );
    Ok(())
}

#[derive(Args, Debug)]
struct FactoryArgs {
    /// Output folder (created if missing).
    #[arg(long, default_value = "assets/factory")]
    out: PathBuf,
    /// Tessellation of machines, shelves, conveyors and the truck: 1 is normal;
    /// 9 reaches the paper's benchmark size (648,140 triangles).
    #[arg(long, default_value_t = 1)]
    detail: u32,
    /// Park the truck 6 m away from the loading dock.
    #[arg(long)]
    truck_away: bool,
}

fn factory_cmd(a: &FactoryArgs) -> Result<()> {
    if a.detail == 0 || a.detail > 40 {
        return Err(InputError::arg(
            "--detail",
            format!("must be between 1 and 40, got {}", a.detail),
        ));
    }
    let params = crate::factory::FactoryParams {
        detail: a.detail,
        truck_docked: !a.truck_away,
    };
    crate::factory::write_assets(&a.out, &params)
        .map_err(|e| InputError::arg("--out", format!("cannot write {}: {e}", a.out.display())))?;
    println!(
        "wrote {} ({} triangles)",
        a.out.join("factory.toml").display(),
        crate::factory::triangle_count(&params)
    );
    Ok(())
}

/// Vehicle choice and overrides, shared by every planning command.
#[derive(Args, Debug, Clone, Default)]
pub struct VehicleArgs {
    /// Vehicle preset (forklift, agv, worker, packet, crane) or a vehicle name from the
    /// layout; comma-separated for several, `all` for every vehicle of the layout.
    #[arg(long, value_delimiter = ',')]
    pub vehicle: Vec<String>,
    /// Free height needed above the floor (m).
    #[arg(long)]
    pub height: Option<f32>,
    /// Footprint width (m); the clearance radius is half of it.
    #[arg(long)]
    pub width: Option<f32>,
    /// Footprint length (m).
    #[arg(long)]
    pub length: Option<f32>,
    /// Steepest drivable slope (degrees, 0-90).
    #[arg(long = "max-slope", value_name = "DEG")]
    pub max_slope: Option<f32>,
    /// Highest step (m).
    #[arg(long = "max-step", value_name = "M")]
    pub max_step: Option<f32>,
    /// Travel speed (m/s).
    #[arg(long, value_name = "M/S")]
    pub speed: Option<f32>,
    /// Up vector: +y (floors) or -y (undersides: ceiling cranes, hanging conveyors).
    #[arg(long, value_parser = parse_up)]
    pub up: Option<Up>,
}

/// Grid resolution, shared by every planning command.
#[derive(Args, Debug, Clone, Default)]
pub struct GridArgs {
    /// Horizontal cell size (m) [default: 0.1].
    #[arg(long, conflicts_with = "depth")]
    pub cell: Option<f32>,
    /// Octree depth as in the paper: 2^D cells across the largest extent.
    #[arg(long)]
    pub depth: Option<u32>,
    /// Vertical resolution (m) [default: half the cell].
    #[arg(long = "cell-height")]
    pub cell_height: Option<f32>,
}

#[derive(Args, Debug)]
struct SurfaceArgs {
    /// Scene: a Wavefront .obj mesh or a .toml layout.
    scene: PathBuf,
    /// Seed point X,Y,Z (world metres) on the floor to grow from [default: the vehicle's home].
    #[arg(long, value_parser = parse_point, allow_hyphen_values = true)]
    seed: Option<DVec3>,
    #[command(flatten)]
    vehicle: VehicleArgs,
    #[command(flatten)]
    grid: GridArgs,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    json: bool,
    /// Write the framed rectangles as OBJ line loops to this file.
    #[arg(long, value_name = "FILE.obj")]
    export: Option<PathBuf>,
}

#[derive(Args, Debug)]
struct PathArgs {
    /// Scene: a Wavefront .obj mesh or a .toml layout.
    scene: PathBuf,
    /// Start X,Y,Z (world metres).
    #[arg(long, value_parser = parse_point, allow_hyphen_values = true)]
    from: Option<DVec3>,
    /// Goal X,Y,Z; repeat for several goals from the same start.
    #[arg(long, value_parser = parse_point, allow_hyphen_values = true)]
    to: Vec<DVec3>,
    /// File of queries, one per line: `X,Y,Z X,Y,Z` (start, goal); `#` starts a comment.
    #[arg(long, value_name = "FILE")]
    queries: Option<PathBuf>,
    #[command(flatten)]
    vehicle: VehicleArgs,
    #[command(flatten)]
    grid: GridArgs,
    /// Print JSON instead of a summary.
    #[arg(long)]
    json: bool,
    /// Write the paths as OBJ polylines (and the rectangles as line loops) to this file.
    #[arg(long, value_name = "FILE.obj")]
    export: Option<PathBuf>,
}

/// Reads `X,Y,Z X,Y,Z` lines.
fn read_queries(path: &Path) -> Result<Vec<(DVec3, DVec3)>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| InputError::file(path, None, format!("cannot read: {e}")))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let parts: Vec<&str> = line.split_whitespace().collect();
        if parts.len() != 2 {
            return Err(InputError::file(
                path,
                Some(i + 1),
                "expected a start and a goal: `X,Y,Z X,Y,Z`",
            ));
        }
        let a = parse_point(parts[0]).map_err(|e| InputError::file(path, Some(i + 1), e))?;
        let b = parse_point(parts[1]).map_err(|e| InputError::file(path, Some(i + 1), e))?;
        out.push((a, b));
    }
    if out.is_empty() {
        return Err(InputError::file(path, None, "no queries in the file"));
    }
    Ok(out)
}

#[derive(Serialize)]
struct PathTimings {
    load: f64,
    voxelize: f64,
    surface: f64,
    rectangles: f64,
    query: f64,
}

#[derive(Serialize)]
struct PathReport {
    found: bool,
    from: [f64; 3],
    to: [f64; 3],
    length_m: f64,
    time_s: f64,
    points: Vec<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    reason: Option<String>,
    timings_ms: PathTimings,
}

fn path_cmd(a: &PathArgs) -> Result<()> {
    let t = Instant::now();
    let scene = Scene::load(&a.scene)?;
    let load_ms = ms(t);
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    let mut queries: Vec<(DVec3, DVec3)> = Vec::new();
    if let Some(f) = &a.queries {
        queries.extend(read_queries(f)?);
    }
    match (a.from, a.to.is_empty()) {
        (Some(from), false) => queries.extend(a.to.iter().map(|&to| (from, to))),
        (Some(_), true) => return Err(InputError::arg("--to", "required with --from")),
        (None, false) => return Err(InputError::arg("--from", "required with --to")),
        (None, true) if queries.is_empty() => {
            return Err(InputError::arg(
                "--from",
                "give --from X,Y,Z --to X,Y,Z or --queries FILE",
            ));
        }
        _ => {}
    }
    if a.vehicle.vehicle.len() > 1 {
        return Err(InputError::arg(
            "--vehicle",
            "path answers for one vehicle at a time",
        ));
    }
    let params = a.grid.params(&scene)?;
    let request = a.vehicle.requests(&scene, Some(queries[0].0))?.remove(0);
    let class = request.class.clone();
    let t = Instant::now();
    let vox = crate::voxel::voxelize(&scene, &params, class.up == Up::NegY);
    let voxelize_ms = ms(t);
    // One surface per connected region that holds a start, grown on demand.
    let mut surfaces: Vec<(crate::pipeline::ClassPlan, crate::path::NavGraph)> = Vec::new();
    let (mut surface_ms, mut rects_ms) = (0.0, 0.0);
    let mut reports = Vec::new();
    let mut export = String::from("# Driveway paths and framed rectangles\n");
    let mut base = 1usize;
    for &(from, to) in &queries {
        let local = vox.to_local(from);
        let existing = surfaces.iter().position(|(p, _)| {
            crate::surface::snap_point(&vox, local, |s| p.surface.reached[s]).is_ok()
        });
        let idx = match existing {
            Some(i) => Some(i),
            None => match crate::pipeline::plan_class(&vox, &class, from) {
                Ok(p) => {
                    surface_ms += p.surface_ms;
                    rects_ms += p.rects_ms;
                    let t = Instant::now();
                    let g = crate::path::NavGraph::build(&vox, &p.rects);
                    rects_ms += ms(t);
                    if a.export.is_some() {
                        rects_obj(&vox, &p.surface, &p.rects, &mut export, &mut base);
                    }
                    surfaces.push((p, g));
                    Some(surfaces.len() - 1)
                }
                Err(e) => {
                    let t = Instant::now();
                    let reason = format!(
                        "the start {:.2},{:.2},{:.2} is not on a '{}' surface: {e}",
                        from.x, from.y, from.z, class.name
                    );
                    reports.push((
                        crate::path::PathResult {
                            found: false,
                            points: Vec::new(),
                            length_m: 0.0,
                            reason: Some(reason),
                        },
                        from,
                        to,
                        ms(t),
                    ));
                    None
                }
            },
        };
        if let Some(i) = idx {
            let (p, g) = &surfaces[i];
            let t = Instant::now();
            let r = g.find_path(&vox, &p.surface, from, to);
            reports.push((r, from, to, ms(t)));
        }
    }
    let r3 = |v: DVec3| [round(v.x, 4), round(v.y, 4), round(v.z, 4)];
    let out: Vec<PathReport> = reports
        .iter()
        .map(|(r, from, to, q)| PathReport {
            found: r.found,
            from: r3(*from),
            to: r3(*to),
            length_m: round(r.length_m, 4),
            time_s: round(r.length_m / class.speed as f64, 3),
            points: r.points.iter().map(|&p| r3(p)).collect(),
            reason: r.reason.clone(),
            timings_ms: PathTimings {
                load: round(load_ms, 3),
                voxelize: round(voxelize_ms, 3),
                surface: round(surface_ms, 3),
                rectangles: round(rects_ms, 3),
                query: round(*q, 4),
            },
        })
        .collect();
    if let Some(path) = &a.export {
        for (r, ..) in &reports {
            if r.found {
                let _ = writeln!(export, "o path");
                for p in &r.points {
                    let _ = writeln!(export, "v {:.4} {:.4} {:.4}", p.x, p.y + 0.05, p.z);
                }
                let idx: Vec<String> = (base..base + r.points.len())
                    .map(|i| i.to_string())
                    .collect();
                let _ = writeln!(export, "l {}", idx.join(" "));
                base += r.points.len();
            }
        }
        crate::io::write_atomic(path, export.as_bytes()).map_err(|e| {
            InputError::arg("--export", format!("cannot write {}: {e}", path.display()))
        })?;
    }
    if a.json {
        let text = if out.len() == 1 {
            serde_json::to_string_pretty(&out[0])
        } else {
            serde_json::to_string_pretty(&serde_json::json!({ "queries": out }))
        }
        .expect("reports serialize");
        println!("{text}");
    } else {
        for r in &out {
            if r.found {
                println!(
                    "{}: {:.2} m, {:.1} s at {} m/s, {} points (query {:.3} ms)",
                    class.name,
                    r.length_m,
                    r.time_s,
                    class.speed,
                    r.points.len(),
                    r.timings_ms.query
                );
            } else {
                println!(
                    "{}: no path: {}",
                    class.name,
                    r.reason.as_deref().unwrap_or("")
                );
            }
        }
    }
    Ok(())
}

fn parse_up(s: &str) -> std::result::Result<Up, String> {
    match s.to_ascii_lowercase().as_str() {
        "+y" | "y" | "posy" | "up" => Ok(Up::PosY),
        "-y" | "negy" | "down" => Ok(Up::NegY),
        _ => Err(format!("expected +y or -y, got '{s}'")),
    }
}

/// Parses `X,Y,Z` into a finite point.
pub fn parse_point(s: &str) -> std::result::Result<DVec3, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!(
            "expected three comma-separated numbers X,Y,Z, got '{s}'"
        ));
    }
    let mut v = [0.0f64; 3];
    for (i, p) in parts.iter().enumerate() {
        v[i] = p
            .parse::<f64>()
            .map_err(|_| format!("'{p}' in '{s}' is not a number"))?;
        if !v[i].is_finite() {
            return Err(format!("'{p}' in '{s}' is not a finite number"));
        }
    }
    Ok(DVec3::from(v))
}

impl GridArgs {
    pub fn resolution(&self) -> Resolution {
        match (self.cell, self.depth) {
            (_, Some(d)) => Resolution::Depth(d),
            (Some(c), None) => Resolution::Cell(c),
            (None, None) => Resolution::default(),
        }
    }

    pub fn params(&self, scene: &Scene) -> Result<VoxelParams> {
        let (_, hi) = scene.local_bounds();
        VoxelParams::resolve(self.resolution(), self.cell_height, hi.max(Vec3::ZERO))
    }
}

impl VehicleArgs {
    fn overrides(&self) -> VehicleOverrides {
        VehicleOverrides {
            height: self.height,
            width: self.width,
            length: self.length,
            max_slope_deg: self.max_slope,
            max_step: self.max_step,
            speed: self.speed,
            up: self.up,
        }
    }

    /// The requested classes with their seeds: `--seed`, or each vehicle's home.
    pub fn requests(&self, scene: &Scene, seed: Option<DVec3>) -> Result<Vec<ClassRequest>> {
        let mut names = self.vehicle.clone();
        if names.is_empty() {
            names.push(
                scene
                    .vehicles
                    .first()
                    .map(|v| v.name.clone())
                    .unwrap_or_else(|| "forklift".to_string()),
            );
        }
        if names.len() == 1 && names[0] == "all" {
            if scene.vehicles.is_empty() {
                return Err(InputError::arg(
                    "--vehicle",
                    "'all' needs a layout that defines [[vehicle]] entries",
                ));
            }
            names = scene.vehicles.iter().map(|v| v.name.clone()).collect();
        }
        let o = self.overrides();
        names
            .iter()
            .map(|name| {
                let (class, home) = if let Some(v) = scene.vehicles.iter().find(|v| &v.name == name)
                {
                    (v.vehicle_class().apply(&o), v.home.map(DVec3::from))
                } else if let Some(p) = Preset::parse(name) {
                    (p.class().apply(&o), None)
                } else {
                    let mut known: Vec<String> =
                        Preset::ALL.iter().map(|p| p.name().to_string()).collect();
                    known.extend(scene.vehicles.iter().map(|v| v.name.clone()));
                    return Err(InputError::arg(
                        "--vehicle",
                        format!("unknown vehicle '{name}'; known: {}", known.join(", ")),
                    ));
                };
                let class = class.validated_arg()?;
                let seed = seed.or(home).ok_or_else(|| {
                    InputError::arg(
                        "--seed",
                        format!("required: vehicle '{name}' has no home position in the layout"),
                    )
                })?;
                Ok(ClassRequest { class, seed })
            })
            .collect()
    }
}

/// Runs the CLI; returns the process exit code (0 answered, 2 bad input).
pub fn run<I, T>(args: I) -> i32
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { 2 } else { 0 };
        }
    };
    let result = match cli.command {
        Some(Command::Surface(a)) => surface_cmd(&a),
        Some(Command::Factory(a)) => factory_cmd(&a),
        Some(Command::Path(a)) => path_cmd(&a),
        Some(Command::Edit(a)) => edit_cmd(&a),
        Some(Command::Simulate(a)) => simulate_cmd(&a),
        Some(Command::Demo) => crate::demo::print_summary(),
        None => edit_cmd(&EditArgs {
            layout: None,
            screenshot: None,
            sim_time: None,
            frames: 10,
            cut: None,
            camera: None,
            route: Vec::new(),
            then_move: None,
        }),
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e}");
            2
        }
    }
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

fn round(v: f64, digits: i32) -> f64 {
    let f = 10f64.powi(digits);
    (v * f).round() / f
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

fn surface_cmd(a: &SurfaceArgs) -> Result<()> {
    let t = Instant::now();
    let scene = Scene::load(&a.scene)?;
    let load_ms = ms(t);
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    let params = a.grid.params(&scene)?;
    let requests = a.vehicle.requests(&scene, a.seed)?;
    let planned = plan(&scene, &params, &requests);
    let mut reports = Vec::new();
    for res in &planned.classes {
        let req = &res.request;
        let p = res.plan.as_ref().map_err(|e| {
            let s = req.seed;
            InputError::arg(
                "--seed",
                format!(
                    "{},{},{} is not on a driving surface for '{}': {e}",
                    s.x, s.y, s.z, req.class.name
                ),
            )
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
    crate::io::write_atomic(path, out.as_bytes())
        .map_err(|e| InputError::arg("--export", format!("cannot write {}: {e}", path.display())))
}
