//! Arguments shared by the planning commands, and their parsers.

use clap::{Args, ValueEnum};
use driveway_core::error::{InputError, Result};
use driveway_core::pipeline::ClassRequest;
use driveway_core::scene::Scene;
use driveway_core::vehicle::{Preset, Up, VehicleOverrides};
use driveway_core::voxel::{DEFAULT_MAX_SPANS, Resolution, VoxelParams, check_budget};
use glam::{DVec3, Vec3};
use std::path::Path;

/// `--up`: which way is up for the vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum UpArg {
    /// Floors (the default).
    #[value(name = "+y", alias = "y", alias = "posy", alias = "up")]
    PosY,
    /// Undersides: ceiling cranes, hanging conveyors.
    #[value(name = "-y", alias = "negy", alias = "down")]
    NegY,
}

impl From<UpArg> for Up {
    fn from(u: UpArg) -> Up {
        match u {
            UpArg::PosY => Up::PosY,
            UpArg::NegY => Up::NegY,
        }
    }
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
    #[arg(long, value_enum, allow_hyphen_values = true)]
    pub up: Option<UpArg>,
}

/// Grid resolution, shared by every planning command.
#[derive(Args, Debug, Clone)]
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
    /// Work and memory budget: the most solid spans the voxels may have (an upper bound
    /// from the triangles' footprints, checked before anything is allocated).
    #[arg(long = "max-spans", value_name = "N", default_value_t = DEFAULT_MAX_SPANS)]
    pub max_spans: u64,
}

pub use driveway_core::scene::parse_point;

impl GridArgs {
    pub fn resolution(&self) -> Resolution {
        match (self.cell, self.depth) {
            (_, Some(d)) => Resolution::Depth(d),
            (Some(c), None) => Resolution::Cell(c),
            (None, None) => Resolution::default(),
        }
    }

    /// The grid for `scene` (read from `source`), within the budget.
    pub fn params(&self, scene: &Scene, source: &Path) -> Result<VoxelParams> {
        let (_, hi) = scene.local_bounds();
        // The grid follows from the scene: name its file too.
        let params = VoxelParams::resolve(self.resolution(), self.cell_height, hi.max(Vec3::ZERO))
            .map_err(|e| InputError::file(source, None, e.to_string()))?;
        check_budget(scene, &params, self.max_spans, source)?;
        Ok(params)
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
            up: self.up.map(Up::from),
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
                    (scene.class_of(v).apply(&o), v.home.map(DVec3::from))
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

pub fn round(v: f64, digits: i32) -> f64 {
    let f = 10f64.powi(digits);
    (v * f).round() / f
}
