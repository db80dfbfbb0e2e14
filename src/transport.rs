//! Travel times for the simulation from real paths on each vehicle's driving surface,
//! cached per vehicle class and point pair (a new plan, a new cache).

use crate::ecs::class_requests;
use crate::error::{InputError, Result};
use crate::path::NavGraph;
use crate::pipeline::{Planned, plan};
use crate::scene::Layout;
use crate::sim::{SimVehicle, Travel};
use crate::voxel::{Resolution, VoxelParams};
use glam::DVec3;
use std::collections::HashMap;

pub struct PathTravel {
    planned: Planned,
    graphs: Vec<Option<NavGraph>>,
    /// Per simulation vehicle: its class in `planned.classes` and its speed.
    vehicles: Vec<(usize, f64)>,
    cache: HashMap<(usize, [u64; 6]), std::result::Result<f64, String>>,
}

impl PathTravel {
    /// Plans every layout vehicle's surface from its home. Returns the travel model and the
    /// vehicles as the simulation sees them.
    pub fn new(layout: &Layout, res: Resolution) -> Result<(PathTravel, Vec<SimVehicle>)> {
        for v in &layout.vehicles {
            if v.home.is_none() {
                return Err(InputError::file(
                    &layout.path,
                    None,
                    format!("vehicle '{}' needs a home to be simulated", v.name),
                ));
            }
        }
        let scene = layout.to_scene()?;
        let (_, hi) = scene.local_bounds();
        let params = VoxelParams::resolve(res, None, hi)?;
        let requests = class_requests(layout);
        let planned = plan(&scene, &params, &requests);
        let graphs = planned.search_graphs();
        let vehicles = layout
            .vehicles
            .iter()
            .enumerate()
            .map(|(i, v)| (i, v.vehicle_class().speed as f64))
            .collect();
        let sim_vehicles = layout
            .vehicles
            .iter()
            .map(|v| SimVehicle {
                name: v.name.clone(),
                home: DVec3::from(v.home.expect("checked")),
                load_time: v.load_time.unwrap_or(10.0),
                unload_time: v.unload_time.unwrap_or(10.0),
            })
            .collect();
        Ok((
            PathTravel {
                planned,
                graphs,
                vehicles,
                cache: HashMap::new(),
            },
            sim_vehicles,
        ))
    }
}

impl Travel for PathTravel {
    fn time(&mut self, vehicle: usize, from: DVec3, to: DVec3) -> std::result::Result<f64, String> {
        if from.distance(to) < 1e-6 {
            return Ok(0.0);
        }
        let (class, speed) = self.vehicles[vehicle];
        let key = [from.x, from.y, from.z, to.x, to.y, to.z].map(f64::to_bits);
        if let Some(r) = self.cache.get(&(class, key)) {
            return r.clone();
        }
        let c = &self.planned.classes[class];
        let r = match (&c.plan, &self.graphs[class]) {
            (Ok(p), Some(g)) => {
                let vox = self.planned.voxels_for(&c.request.class);
                let r = g.find_path(vox, &p.surface, from, to);
                if r.found {
                    Ok(r.length_m / speed)
                } else {
                    Err(r.reason.unwrap_or_else(|| "no path".into()))
                }
            }
            (Err(e), _) => Err(format!(
                "'{}' has no driving surface at its home: {e}",
                c.request.class.name
            )),
            _ => Err("no search graph".into()),
        };
        self.cache.insert((class, key), r.clone());
        r
    }
}
