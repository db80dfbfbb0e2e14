//! The routes on screen, recomputed on every new plan: every connection's route for each of
//! its vehicles (shown from the start), and the ones the planner asked for.

use super::*;
use bevy::prelude::*;
pub use driveway_core::document::RouteRequest;
pub use driveway_core::local_update::ConnectionRoute;
use driveway_core::path::{PathError, PathResult};

#[derive(Resource, Debug)]
pub struct Routes {
    pub requests: Vec<RouteRequest>,
    pub results: Vec<PathResult>,
    /// Generation and requests the results belong to.
    pub generation: Option<u64>,
    computed_for: Vec<RouteRequest>,
    /// Every connection's route for each of its vehicles, and the generation they are of.
    pub connections: Vec<ConnectionRoute>,
    pub connections_generation: Option<u64>,
    /// Whether the connections' routes are drawn, and the connections (from, to) left out.
    pub show_connections: bool,
    pub hidden: Vec<(String, String)>,
}

impl Default for Routes {
    fn default() -> Routes {
        Routes {
            requests: Vec::new(),
            results: Vec::new(),
            generation: None,
            computed_for: Vec::new(),
            connections: Vec::new(),
            connections_generation: None,
            show_connections: true,
            hidden: Vec::new(),
        }
    }
}

impl Routes {
    pub fn new(requests: Vec<RouteRequest>) -> Routes {
        Routes {
            requests,
            ..Default::default()
        }
    }

    /// Routes a drag's local update found for a newer layout than the full plan's.
    pub(super) fn show_preview(
        &mut self,
        generation: u64,
        results: Vec<PathResult>,
        connections: Vec<ConnectionRoute>,
    ) {
        self.results = results;
        self.generation = Some(generation);
        self.computed_for = self.requests.clone();
        self.connections = connections;
        self.connections_generation = Some(generation);
    }

    /// Whether connection route `c` is drawn.
    pub fn shows(&self, c: &ConnectionRoute) -> bool {
        self.show_connections && !self.hidden.iter().any(|(f, t)| *f == c.from && *t == c.to)
    }
}

pub(super) fn update_routes(
    planning: Res<Planning>,
    doc: Res<Document>,
    mut routes: ResMut<Routes>,
) {
    let Some(result) = planning.result.as_ref() else {
        return;
    };
    if routes
        .connections_generation
        .is_none_or(|g| g < result.generation)
    {
        routes.connections = result.connection_routes(&doc.layout);
        routes.connections_generation = Some(result.generation);
    }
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
