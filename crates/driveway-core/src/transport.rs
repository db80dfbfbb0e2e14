//! Travel times and paths for the simulation from real paths on each vehicle's driving
//! surface, cached per vehicle class and point pair (a new plan, a new cache).

use crate::error::{InputError, Result};
use crate::pipeline::{PlanOutput, replan};
use crate::scene::{Layout, MeshCache};
use crate::sim::{Body, Route, SimVehicle, Travel, TravelError};
use crate::voxel::Resolution;
use glam::DVec3;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

type Found = std::result::Result<(f64, Arc<Route>), TravelError>;

/// Paths found on one plan, by the plan's vehicle name and the two points: shared by every
/// run on that plan (the paths do not depend on the run, so sharing changes no result).
#[derive(Clone, Default)]
pub struct PathCache(Arc<Mutex<HashMap<PathKey, Found>>>);

/// A plan's vehicle name and the bits of the two points.
type PathKey = (Arc<str>, [u64; 6]);

pub struct PathTravel {
    plan: Arc<PlanOutput>,
    /// Per simulation vehicle: the name of the plan's vehicle whose surface it drives.
    vehicles: Vec<Arc<str>>,
    cache: PathCache,
}

/// The layout's vehicles as the simulation sees them; each needs a home.
pub fn sim_vehicles(layout: &Layout) -> Result<Vec<SimVehicle>> {
    layout
        .vehicles
        .iter()
        .map(|v| {
            let home = v.home.ok_or_else(|| {
                InputError::file(
                    &layout.path,
                    None,
                    format!("vehicle '{}' needs a home to be simulated", v.name),
                )
            })?;
            Ok(SimVehicle {
                name: v.name.clone(),
                home: DVec3::from(home),
                load_time: v.load_time.unwrap_or(10.0),
                unload_time: v.unload_time.unwrap_or(10.0),
                breakdown: v.breakdown.clone(),
                body: Some({
                    let c = v.vehicle_class();
                    Body {
                        length: c.length as f64,
                        width: c.width as f64,
                        height: c.height as f64,
                        hangs: c.up == crate::vehicle::Up::NegY,
                    }
                }),
            })
        })
        .collect()
}

impl PathTravel {
    /// Plans every layout vehicle's surface from its home. Returns the travel model and the
    /// vehicles as the simulation sees them.
    pub fn new(layout: &Layout, res: Resolution) -> Result<(PathTravel, Vec<SimVehicle>)> {
        let vehicles = sim_vehicles(layout)?;
        let mut meshes = MeshCache::new();
        layout.load_meshes(&mut meshes)?;
        let plan = replan(layout, &meshes, res, 0, None);
        if let Some(e) = &plan.error {
            return Err(InputError::file(&layout.path, None, e.to_string()));
        }
        Ok((PathTravel::from_plan(layout, Arc::new(plan)), vehicles))
    }

    /// Travel on an existing plan of `layout` (the editor's latest result).
    pub fn from_plan(layout: &Layout, plan: Arc<PlanOutput>) -> PathTravel {
        let names = layout.vehicles.iter().map(|v| v.name.as_str());
        PathTravel::sharing(plan, names, PathCache::default())
    }

    /// Travel on `plan` for simulation vehicles that drive the surfaces of the plan's
    /// vehicles `names` (in simulation order; a copy of a vehicle names the original),
    /// keeping the paths it finds in `cache`.
    pub fn sharing<'a>(
        plan: Arc<PlanOutput>,
        names: impl IntoIterator<Item = &'a str>,
        cache: PathCache,
    ) -> PathTravel {
        PathTravel {
            plan,
            vehicles: names.into_iter().map(Arc::from).collect(),
            cache,
        }
    }

    fn find(&mut self, vehicle: usize, from: DVec3, to: DVec3) -> Found {
        let key = [from.x, from.y, from.z, to.x, to.y, to.z].map(f64::to_bits);
        let name = &self.vehicles[vehicle];
        let entry = (Arc::clone(name), key);
        if let Some(r) = self.cache.0.lock().expect("path cache").get(&entry) {
            return r.clone();
        }
        let r = match self.plan.vehicle(name) {
            Some((p, vox, g)) => {
                let r = g.find_path(vox, &p.surface, from, to).for_vehicle(name);
                if r.found {
                    let route = Route {
                        points: r.points,
                        times: r.times,
                    };
                    Ok((r.time_s, Arc::new(route)))
                } else {
                    Err(r.reason.map_or(TravelError::NoPath, TravelError::Path))
                }
            }
            None => Err(match self.plan.class_error(name) {
                Some(c) => TravelError::NotPlaced {
                    vehicle: name.to_string(),
                    home: c.request.seed,
                    cause: c.plan.as_ref().expect_err("a failed class").clone(),
                    nearest: c.nearest,
                },
                None => TravelError::NoSurface {
                    vehicle: name.to_string(),
                },
            }),
        };
        self.cache
            .0
            .lock()
            .expect("path cache")
            .insert(entry, r.clone());
        r
    }
}

impl Travel for PathTravel {
    fn time(
        &mut self,
        vehicle: usize,
        from: DVec3,
        to: DVec3,
    ) -> std::result::Result<f64, TravelError> {
        if from.distance(to) < 1e-6 {
            return Ok(0.0);
        }
        self.find(vehicle, from, to).map(|r| r.0)
    }

    fn route(&mut self, vehicle: usize, from: DVec3, to: DVec3) -> Option<Arc<Route>> {
        if from.distance(to) < 1e-6 {
            return None;
        }
        self.find(vehicle, from, to).ok().map(|r| r.1)
    }

    fn detour(
        &mut self,
        vehicle: usize,
        from: DVec3,
        to: DVec3,
        avoid: &[(DVec3, f64)],
        max_time: f64,
    ) -> Option<Route> {
        let (p, vox, g) = self.plan.vehicle(&self.vehicles[vehicle])?;
        let r = g.find_path_avoiding(vox, &p.surface, from, to, avoid, max_time);
        r.found.then_some(Route {
            points: r.points,
            times: r.times,
        })
    }
}
