//! The routes the planner asked for, recomputed on every new plan.

use super::*;
use bevy::prelude::*;
pub use driveway_core::document::RouteRequest;
use driveway_core::path::{PathError, PathResult};

#[derive(Resource, Default, Debug)]
pub struct Routes {
    pub requests: Vec<RouteRequest>,
    pub results: Vec<PathResult>,
    /// Generation and requests the results belong to.
    pub generation: Option<u64>,
    computed_for: Vec<RouteRequest>,
}

impl Routes {
    pub fn new(requests: Vec<RouteRequest>) -> Routes {
        Routes {
            requests,
            ..Default::default()
        }
    }

    /// Routes a drag's local update found for a newer layout than the full plan's.
    pub(super) fn show_preview(&mut self, generation: u64, results: Vec<PathResult>) {
        self.results = results;
        self.generation = Some(generation);
        self.computed_for = self.requests.clone();
    }
}

pub(super) fn update_routes(planning: Res<Planning>, mut routes: ResMut<Routes>) {
    let Some(result) = planning.result.as_ref() else {
        return;
    };
    let newer = routes.generation.is_some_and(|g| g >= result.generation);
    if newer && routes.computed_for == routes.requests {
        // This plan's routes, or a drag's local update of a newer layout.
        return;
    }
    let results = routes
        .requests
        .iter()
        .map(|r| match result.vehicle(&r.vehicle) {
            Some((plan, vox, graph)) => graph
                .find_path(vox, &plan.surface, r.from, r.to)
                .for_vehicle(&r.vehicle),
            None => PathResult::not_found(PathError::NoSurface {
                vehicle: r.vehicle.clone(),
            }),
        })
        .collect();
    routes.results = results;
    routes.generation = Some(result.generation);
    routes.computed_for = routes.requests.clone();
}
