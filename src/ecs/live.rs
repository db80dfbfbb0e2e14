//! The material-flow simulation running live in simulation time on the latest plan.

use super::*;
use bevy::prelude::*;
use driveway_core::scene::Layout;
use std::sync::Arc;

/// Controls of the live material-flow simulation (the editor's play bar, or a test).
#[derive(Message, Debug, Clone, PartialEq)]
pub enum SimControl {
    /// Start over from t = 0 on the current layout, playing.
    Start,
    Play,
    Pause,
    /// Run the next event, then pause.
    Step,
    /// Simulation seconds per real second.
    Speed(f64),
    /// Run up to this simulation time at once (tests, scripted pictures).
    RunTo(f64),
    Stop,
}

/// The material-flow simulation running in simulation time on the latest plan. When a new
/// plan arrives (the layout changed), waiting jobs use its paths and driving vehicles
/// replan from where they are.
#[derive(Resource)]
pub struct LiveSimulation {
    pub sim: Option<driveway_core::sim::Simulation>,
    travel: Option<driveway_core::transport::PathTravel>,
    /// Plan generation the travel model comes from.
    travel_generation: Option<u64>,
    pub playing: bool,
    pub speed: f64,
    /// Why the simulation could not start.
    pub error: Option<String>,
    /// How often driving vehicles were rerouted onto a new plan.
    pub reroutes: u64,
}

impl Default for LiveSimulation {
    fn default() -> Self {
        LiveSimulation {
            sim: None,
            travel: None,
            travel_generation: None,
            playing: false,
            speed: 10.0,
            error: None,
            reroutes: 0,
        }
    }
}

impl LiveSimulation {
    /// Whether it waits for a plan before it can run.
    pub fn waiting_for_plan(&self) -> bool {
        self.sim.is_some() && self.travel.is_none()
    }
}

pub(super) fn live_model(layout: &Layout) -> Result<driveway_core::sim::Model, String> {
    if layout.stations.is_empty() || layout.connections.is_empty() {
        return Err("the layout has no stations and connections to simulate".into());
    }
    let vehicles = driveway_core::transport::sim_vehicles(layout).map_err(|e| e.to_string())?;
    driveway_core::sim::Model::new(
        layout.stations.clone(),
        layout.connections.clone(),
        vehicles,
    )
    .map_err(|e| e.to_string())
}

pub(super) fn run_live_simulation(
    time: Res<Time>,
    doc: Res<Document>,
    planning: Res<Planning>,
    mut live: ResMut<LiveSimulation>,
    mut controls: MessageReader<SimControl>,
) {
    let live = &mut *live;
    let mut run_to = None;
    let mut step = false;
    for c in controls.read() {
        match c {
            SimControl::Start => match live_model(&doc.layout) {
                Ok(m) => {
                    live.sim = Some(driveway_core::sim::Simulation::new(Arc::new(m), 1, true));
                    live.error = None;
                    live.playing = true;
                    live.reroutes = 0;
                    // A fresh travel model on the current plan: no rerouting to do.
                    live.travel = None;
                    live.travel_generation = None;
                    info!("live simulation started");
                }
                Err(e) => {
                    warn!("cannot simulate: {e}");
                    live.sim = None;
                    live.error = Some(e);
                }
            },
            SimControl::Play => live.playing = live.sim.is_some(),
            SimControl::Pause => live.playing = false,
            SimControl::Step => {
                live.playing = false;
                step = true;
            }
            SimControl::Speed(s) => live.speed = s.clamp(0.1, 1000.0),
            SimControl::RunTo(t) => run_to = Some(*t),
            SimControl::Stop => {
                live.sim = None;
                live.travel = None;
                live.travel_generation = None;
                live.playing = false;
            }
        }
    }
    // Another layout opened, or its vehicles renamed, added or removed: this run no longer
    // matches it.
    if doc.is_changed()
        && let Some(sim) = &live.sim
        && !sim.model().vehicles.iter().map(|v| &v.name).eq(doc
            .layout
            .vehicles
            .iter()
            .map(|v| &v.name))
    {
        live.sim = None;
        live.travel = None;
        live.travel_generation = None;
        live.playing = false;
        live.error = Some("the layout's vehicles changed: start the simulation again".into());
    }
    let Some(sim) = live.sim.as_mut() else {
        return;
    };
    if doc.is_changed() {
        sim.move_stations(&doc.layout.stations);
    }
    // A plan for the current layout that the travel model does not use yet.
    if let Some(plan) = &planning.result
        && plan.generation == planning.generation
        && live.travel_generation != Some(plan.generation)
        && plan.error.is_none()
    {
        let mut travel =
            driveway_core::transport::PathTravel::from_plan(&doc.layout, Arc::clone(plan));
        if live.travel.is_some() {
            sim.reroute(&mut travel);
            live.reroutes += 1;
        }
        live.travel = Some(travel);
        live.travel_generation = Some(plan.generation);
    }
    let Some(travel) = live.travel.as_mut() else {
        return;
    };
    let policy = &mut driveway_core::sim::NearestIdle;
    if let Some(t) = run_to {
        sim.advance(travel, policy, t);
    }
    if step && let Some(t) = sim.next_event() {
        sim.advance(travel, policy, t);
    }
    if live.playing {
        let until = sim.now() + time.delta_secs_f64() * live.speed;
        sim.advance(travel, policy, until);
    }
}
