//! `driveway edit`: the layout editor (with no arguments at all: on the demo factory).

use super::args::*;
use clap::Args;
use driveway_core::error::{InputError, Result};
use glam::Vec3;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct EditArgs {
    /// Layout to open [default: the built-in demo factory], or a mesh (.obj, .stl, .gltf,
    /// .glb): a new layout of it as one fixed object, saved beside it as a .toml.
    pub layout: Option<PathBuf>,
    /// For a mesh opened directly: its up axis (y or z; Z-up maps (x, y, z) to (x, z, -y)).
    #[arg(long, value_parser = ["y", "z"], default_value = "y")]
    pub up: String,
    /// For a mesh opened directly: its unit (m, mm, cm, in or ft).
    #[arg(long, value_parser = ["m", "mm", "cm", "in", "ft"], default_value = "m")]
    pub unit: String,
    /// Render, save a PNG screenshot here once the plan is on screen, and exit.
    #[arg(long, value_name = "OUT.png")]
    pub screenshot: Option<PathBuf>,
    /// Frames to render after the plan arrives before the screenshot.
    #[arg(long, default_value_t = 10)]
    pub frames: u32,
    /// Hide everything above this height (m), e.g. to show one floor.
    #[arg(long, value_name = "M", allow_hyphen_values = true)]
    pub cut: Option<f32>,
    /// Camera eye and target: EX,EY,EZ,TX,TY,TZ (world metres).
    #[arg(long, value_name = "EYE,TARGET", allow_hyphen_values = true)]
    pub camera: Option<String>,
    /// Routes to show: VEHICLE:X,Y,Z:X,Y,Z (repeatable).
    #[arg(long, value_name = "VEHICLE:FROM:TO")]
    pub route: Vec<String>,
    /// Once the plan is on screen, move an object (as a drag would): OBJECT:X,Y,Z. The log
    /// shows how long the replan took to reach the screen.
    #[arg(long = "move", value_name = "OBJECT:X,Y,Z", allow_hyphen_values = true)]
    pub then_move: Option<String>,
    /// Start the material-flow simulation paused at this simulation time (s): the vehicles
    /// are shown where they are then.
    #[arg(long, value_name = "SECONDS")]
    pub sim_time: Option<f64>,
    /// Run the whole simulation for this many hours at the start and show its statistics
    /// and Gantt chart (the screenshot waits for them).
    #[arg(long, value_name = "HOURS")]
    pub whole_run: Option<f64>,
    /// Run this experiment file at the start and show its results (the screenshot waits).
    #[arg(long, value_name = "EXP.toml")]
    pub experiment: Option<PathBuf>,
}

/// A mesh opened directly: a layout beside it (`NAME.toml`; one made before is opened as it
/// is) holding it as one fixed object read with the given up axis and unit.
fn mesh_layout(mesh: &std::path::Path, up: &str, unit: &str) -> Result<PathBuf> {
    use driveway_core::scene::{Layout, LayoutObject, MeshUnit, MeshUp, Role};
    let up = if up == "z" { MeshUp::Z } else { MeshUp::Y };
    let unit = MeshUnit::ALL
        .into_iter()
        .find(|u| u.name() == unit)
        .unwrap_or_default();
    let name = mesh
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "hall".into());
    let toml = mesh.with_extension("toml");
    if toml.exists() {
        eprintln!(
            "opening {}, made from this mesh before (its objects keep their up and unit)",
            toml.display()
        );
        return Ok(toml);
    }
    let layout = Layout {
        objects: vec![LayoutObject {
            name,
            mesh: PathBuf::from(mesh.file_name().unwrap_or_default()),
            role: Role::Static,
            position: [0.0; 3],
            rotation_y_deg: 0.0,
            up,
            unit,
        }],
        ..Default::default()
    };
    layout
        .save(&toml)
        .map_err(|e| InputError::arg("LAYOUT", format!("cannot write {}: {e}", toml.display())))?;
    Ok(toml)
}

/// The demo factory written to a per-user scratch folder (it is generated, not stored).
fn demo_layout() -> Result<driveway_core::scene::Layout> {
    let dir = std::env::temp_dir().join(format!("driveway-demo-{}", std::process::id()));
    driveway_core::factory::write_assets(&dir, &driveway_core::factory::FactoryParams::default())
        .map_err(|e| InputError::arg("demo", format!("cannot write {}: {e}", dir.display())))?;
    driveway_core::scene::Layout::load(&dir.join("factory.toml"))
}

/// The layout the editor opens on, and why it is empty if it is: a layout (or a mesh of it)
/// that cannot be opened still opens the editor, empty, with the error in a window, since
/// from a desktop nobody reads stderr. The exit code stays 2.
pub fn open_for_editing(p: &std::path::Path) -> (driveway_core::scene::Layout, Option<InputError>) {
    match driveway_core::scene::Layout::load(p).and_then(|l| {
        driveway_core::document::Document::new(l.clone())?;
        Ok(l)
    }) {
        Ok(l) => (l, None),
        Err(e) => {
            let empty = driveway_core::scene::Layout {
                path: p.to_path_buf(),
                ..Default::default()
            };
            (empty, Some(e))
        }
    }
}

pub fn run(a: &EditArgs) -> Result<()> {
    let (layout, open_error) = match &a.layout {
        Some(p) if driveway_core::scene::mesh_kind(p).is_some() => {
            open_for_editing(&mesh_layout(p, &a.up, &a.unit)?)
        }
        Some(p) => open_for_editing(p),
        None => (demo_layout()?, None),
    };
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
        routes.push(driveway_core::document::RouteRequest {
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
    if let Some(h) = a.whole_run
        && !(h.is_finite() && h > 0.0 && h <= 168.0)
    {
        return Err(InputError::arg(
            "--whole-run",
            format!("{h}: expected hours > 0, at most 168"),
        ));
    }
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
            whole_run: a.whole_run,
            open_error: open_error.as_ref().map(|e| e.to_string()),
            experiment: a.experiment.clone(),
        },
    );
    open_error.map_or(Ok(()), Err)
}
