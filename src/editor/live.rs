//! The live simulation in the 3D view: vehicle models built from primitives, placed where
//! the simulation has them, and its play bar in the panel.

use super::*;
use crate::ecs::{Document, LiveSimulation, SimControl};
use bevy::ecs::system::SystemParam;
use bevy::prelude::*;
use bevy_egui::egui;
use driveway_core::vehicle::{Preset, Up, VehicleClass};
use std::collections::HashMap;

/// The simulated vehicles in the 3D view.
pub(super) struct LiveModelsPlugin;

impl Plugin for LiveModelsPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<LiveStats>().add_systems(
            Update,
            (sync_vehicle_models, draw_traffic).after(crate::ecs::LiveSimulationSet),
        );
    }
}

/// The 3D model of a simulated vehicle (built facing +X).
#[derive(Component)]
pub(super) struct VehicleModel(pub(super) usize);

/// The load a vehicle carries: shown only while it is loaded.
#[derive(Component)]
pub(super) struct LoadModel(pub(super) usize);

/// Simple, recognisable models built from primitives, sized from the vehicle class.
/// One primitive of a vehicle model: its mesh, material, offset from the vehicle's origin,
/// and whether it is the load (shown only while loaded).
type Part = (Mesh, Handle<StandardMaterial>, Vec3, bool);

/// The materials every vehicle model shares.
struct Palette {
    body: Handle<StandardMaterial>,
    steel: Handle<StandardMaterial>,
    carton: Handle<StandardMaterial>,
    wood: Handle<StandardMaterial>,
}

fn mat(
    materials: &mut Assets<StandardMaterial>,
    r: f32,
    g: f32,
    b: f32,
) -> Handle<StandardMaterial> {
    materials.add(StandardMaterial {
        base_color: Color::srgb(r, g, b),
        perceptual_roughness: 0.7,
        ..default()
    })
}

pub(super) fn spawn_vehicle_model(
    commands: &mut Commands,
    meshes: &mut Assets<Mesh>,
    materials: &mut Assets<StandardMaterial>,
    index: usize,
    v: &driveway_core::scene::LayoutVehicle,
) {
    let c = v.vehicle_class();
    let pal = Palette {
        body: mat(materials, 0.95, 0.65, 0.1),
        steel: mat(materials, 0.2, 0.2, 0.22),
        carton: mat(materials, 0.78, 0.6, 0.38),
        wood: mat(materials, 0.55, 0.4, 0.25),
    };
    let parts = match v.class {
        Preset::Forklift => forklift_parts(&c, &pal),
        Preset::Worker => worker_parts(&c, &pal, materials),
        Preset::Packet => packet_parts(&c, &pal),
        Preset::Agv | Preset::Crane => carrier_parts(&c, &pal, materials),
    };
    commands
        .spawn((
            Transform::default(),
            Visibility::Hidden,
            VehicleModel(index),
        ))
        .with_children(|p| {
            for (mesh, m, at, load) in parts {
                let mut e = p.spawn((
                    Mesh3d(meshes.add(mesh)),
                    MeshMaterial3d(m),
                    Transform::from_translation(at),
                ));
                if load {
                    e.insert((LoadModel(index), Visibility::Hidden));
                }
            }
        });
}

/// Counterweighted body at the back, overhead guard, mast and forks in front; a pallet and
/// carton on the forks.
fn forklift_parts(c: &VehicleClass, pal: &Palette) -> Vec<Part> {
    let (l, w, h) = (c.length, c.width, c.height);
    let mut parts = Vec::new();
    // Counterweighted body at the back, overhead guard, mast and forks in front.
    let bl = l * 0.55;
    let bx = -l * 0.5 + bl * 0.5;
    parts.push((
        Cuboid::new(bl, 1.0, w).into(),
        pal.body.clone(),
        Vec3::new(bx, 0.65, 0.0),
        false,
    ));
    parts.push((
        Cuboid::new(bl * 0.9, 0.06, w * 0.95).into(),
        pal.steel.clone(),
        Vec3::new(bx, h - 0.03, 0.0),
        false,
    ));
    for (dx, dz) in [(-0.4, -0.45), (-0.4, 0.45), (0.4, -0.45), (0.4, 0.45)] {
        parts.push((
            Cuboid::new(0.06, h - 1.15, 0.06).into(),
            pal.steel.clone(),
            Vec3::new(bx + dx * bl, 1.15 + (h - 1.15) * 0.5, dz * w),
            false,
        ));
    }
    let mx = bx + bl * 0.5 + 0.08;
    for dz in [-0.3, 0.3] {
        parts.push((
            Cuboid::new(0.1, h, 0.1).into(),
            pal.steel.clone(),
            Vec3::new(mx, h * 0.5, dz * w),
            false,
        ));
    }
    let fl = l - bl - 0.16;
    for dz in [-0.22, 0.22] {
        parts.push((
            Cuboid::new(fl, 0.05, 0.12).into(),
            pal.steel.clone(),
            Vec3::new(mx + 0.05 + fl * 0.5, 0.12, dz * w),
            false,
        ));
    }
    // Pallet and carton on the forks.
    let fx = mx + 0.05 + fl * 0.5;
    parts.push((
        Cuboid::new(fl, 0.14, w * 0.9).into(),
        pal.wood.clone(),
        Vec3::new(fx, 0.22, 0.0),
        true,
    ));
    parts.push((
        Cuboid::new(fl * 0.9, 0.8, w * 0.8).into(),
        pal.carton.clone(),
        Vec3::new(fx, 0.69, 0.0),
        true,
    ));
    parts
}

/// A walking worker in a hard hat, carrying a carton.
fn worker_parts(
    c: &VehicleClass,
    pal: &Palette,
    materials: &mut Assets<StandardMaterial>,
) -> Vec<Part> {
    let h = c.height;
    let mut parts = Vec::new();
    let shirt = mat(materials, 0.15, 0.35, 0.8);
    let skin = mat(materials, 0.9, 0.72, 0.6);
    let hat = mat(materials, 1.0, 0.85, 0.0);
    parts.push((
        Capsule3d::new(0.2, h * 0.5).into(),
        shirt,
        Vec3::new(0.0, h * 0.45, 0.0),
        false,
    ));
    parts.push((
        Sphere::new(0.13).into(),
        skin,
        Vec3::new(0.0, h * 0.88, 0.0),
        false,
    ));
    parts.push((
        Cylinder::new(0.15, 0.06).into(),
        hat,
        Vec3::new(0.0, h * 0.95, 0.0),
        false,
    ));
    parts.push((
        Cuboid::new(0.35, 0.3, 0.4).into(),
        pal.carton.clone(),
        Vec3::new(0.3, h * 0.55, 0.0),
        true,
    ));
    parts
}

/// A carrier tray riding the belt, with the work piece on it.
fn packet_parts(c: &VehicleClass, pal: &Palette) -> Vec<Part> {
    let (l, w, h) = (c.length, c.width, c.height);
    vec![
        (
            Cuboid::new(l, 0.04, w).into(),
            pal.steel.clone(),
            Vec3::new(0.0, 0.02, 0.0),
            false,
        ),
        (
            Cuboid::new(l * 0.85, h.min(0.4), w * 0.85).into(),
            pal.carton.clone(),
            Vec3::new(0.0, 0.04 + h.min(0.4) * 0.5, 0.0),
            true,
        ),
    ]
}

/// A low AGV (or crane trolley) with a beacon and its load on top.
fn carrier_parts(
    c: &VehicleClass,
    pal: &Palette,
    materials: &mut Assets<StandardMaterial>,
) -> Vec<Part> {
    let (l, w, h) = (c.length, c.width, c.height);
    let mut parts = Vec::new();
    let teal = mat(materials, 0.1, 0.6, 0.6);
    let lh = h.min(0.35);
    parts.push((
        Cuboid::new(l, lh, w).into(),
        teal,
        Vec3::new(0.0, lh * 0.5, 0.0),
        false,
    ));
    parts.push((
        Cylinder::new(0.08, 0.1).into(),
        pal.steel.clone(),
        Vec3::new(l * 0.4, lh + 0.05, 0.0),
        false,
    ));
    parts.push((
        Cuboid::new(l * 0.8, 0.6, w * 0.8).into(),
        pal.carton.clone(),
        Vec3::new(0.0, lh + 0.3, 0.0),
        true,
    ));
    parts
}

/// Puts each vehicle model where the simulation has it now, facing along its path, with
/// its load shown while it carries one.
/// Meshes and materials the vehicle models are built from.
#[derive(SystemParam)]
pub(super) struct ModelAssets<'w> {
    meshes: ResMut<'w, Assets<Mesh>>,
    materials: ResMut<'w, Assets<StandardMaterial>>,
}

pub(super) fn sync_vehicle_models(
    mut commands: Commands,
    live: Res<LiveSimulation>,
    doc: Res<Document>,
    view: Res<View>,
    mut assets: ModelAssets,
    mut models: Query<(Entity, &VehicleModel, &mut Transform, &mut Visibility), Without<LoadModel>>,
    mut loads: Query<(&LoadModel, &mut Visibility), Without<VehicleModel>>,
) {
    let Some(sim) = live.sim.as_ref() else {
        for (e, ..) in &models {
            commands.entity(e).despawn();
        }
        return;
    };
    let views = sim.vehicles();
    if models.is_empty() {
        for (i, v) in doc.layout.vehicles.iter().enumerate().take(views.len()) {
            spawn_vehicle_model(
                &mut commands,
                &mut assets.meshes,
                &mut assets.materials,
                i,
                v,
            );
        }
        return;
    }
    let cut = view.cut.unwrap_or(f32::INFINITY);
    for (_, m, mut tf, mut vis) in &mut models {
        let Some(v) = views.get(m.0) else { continue };
        let p = v.position.as_vec3();
        tf.translation = p;
        // Yaw along the path, pitched with the ramp it is on; a crane hangs upside down
        // from its rail.
        let hangs = doc
            .layout
            .vehicles
            .get(m.0)
            .is_some_and(|d| d.vehicle_class().up == Up::NegY);
        tf.rotation = Quat::from_rotation_y((-v.heading.z as f32).atan2(v.heading.x as f32))
            * Quat::from_rotation_z((v.climb as f32).atan())
            * if hangs {
                Quat::from_rotation_x(std::f32::consts::PI)
            } else {
                Quat::IDENTITY
            };
        // Vehicles on floors cut away are hidden with them.
        *vis = if p.y < cut {
            Visibility::Inherited
        } else {
            Visibility::Hidden
        };
    }
    for (l, mut vis) in &mut loads {
        let loaded = views.get(l.0).is_some_and(|v| v.loaded);
        *vis = if loaded {
            Visibility::Inherited
        } else {
            Visibility::Hidden
        };
    }
}

pub(super) fn clock(t: f64) -> String {
    let s = t.max(0.0) as u64;
    format!("{:02}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// The play bar of the live simulation, its clock and what it reports.
pub(super) fn live_simulation_ui(
    ui: &mut egui::Ui,
    live: &LiveSimulation,
    controls: &mut MessageWriter<SimControl>,
    stats: &mut LiveStats,
) {
    ui.horizontal(|ui| match &live.sim {
        None => {
            if ui
                .button("▶ Start")
                .on_hover_text("run the material flow on the current layout")
                .clicked()
            {
                controls.write(SimControl::Start);
            }
        }
        Some(_) => {
            if live.playing {
                if ui.button("⏸ Pause").clicked() {
                    controls.write(SimControl::Pause);
                }
            } else if ui.button("▶ Play").clicked() {
                controls.write(SimControl::Play);
            }
            if ui
                .button("Step")
                .on_hover_text("run the next event")
                .clicked()
            {
                controls.write(SimControl::Step);
            }
            if ui.button("⟲ Restart").clicked() {
                controls.write(SimControl::Start);
            }
            if ui.button("■ Stop").clicked() {
                controls.write(SimControl::Stop);
            }
        }
    });
    let mut speed = live.speed;
    ui.horizontal(|ui| {
        ui.label("speed ×");
        for s in [1.0, 5.0, 10.0, 50.0, 100.0] {
            if ui
                .selectable_label((speed - s).abs() < 1e-9, format!("{s}"))
                .clicked()
            {
                speed = s;
            }
        }
    });
    if ui
        .add(
            egui::Slider::new(&mut speed, 1.0..=100.0)
                .logarithmic(true)
                .text("sim s per s"),
        )
        .changed()
        || speed != live.speed
    {
        controls.write(SimControl::Speed(speed));
    }
    if let Some(e) = &live.error {
        ui.colored_label(egui::Color32::RED, e);
    }
    let Some(sim) = &live.sim else { return };
    ui.horizontal(|ui| {
        ui.monospace(format!("t = {}", clock(sim.now())));
        if live.waiting_for_plan() {
            ui.label("waiting for the plan");
        }
        if live.reroutes > 0 {
            ui.label(format!("· rerouted {}×", live.reroutes));
        }
    });
    // A report costs a copy of the simulation: refresh it a few times a second only.
    if stats.at != Some(sim.now())
        && stats
            .refreshed
            .is_none_or(|t| t.elapsed().as_millis() > 300)
    {
        stats.report = Some(sim.report());
        stats.at = Some(sim.now());
        stats.refreshed = Some(std::time::Instant::now());
    }
    for v in sim.vehicles() {
        let text = format!(
            "{:<12} {}{}",
            v.name,
            v.activity,
            if v.loaded { " · loaded" } else { "" }
        );
        if v.traffic_wait {
            ui.colored_label(AMBER_UI, text);
        } else {
            ui.label(text);
        }
    }
    ui.checkbox(&mut stats.show_heat, "heat map of where vehicles waited");
    if let Some(r) = &stats.report
        && r.traffic
    {
        let wait: f64 = r.vehicles.iter().map(|v| v.traffic_wait_s).sum();
        ui.label(format!(
            "traffic: {} drives waited, {} drove round, {:.0} s stopped in all",
            r.traffic_conflicts, r.traffic_detours, wait
        ));
    }
    if let Some(r) = &stats.report {
        ui.label(format!(
            "{} created, {} delivered, {} in the system, {} failed",
            r.tokens_created, r.tokens_delivered, r.tokens_in_system, r.tokens_failed
        ));
        for f in r.failures.iter().rev().take(5) {
            ui.colored_label(
                egui::Color32::RED,
                format!("{} {}: {}", clock(f.time), f.connection, f.reason),
            );
        }
    }
}

/// The live simulation's last report, refreshed a few times a second.
#[derive(Resource, Default)]
pub(super) struct LiveStats {
    pub(super) report: Option<driveway_core::sim::Report>,
    pub(super) at: Option<f64>,
    pub(super) refreshed: Option<std::time::Instant>,
    /// Draw the heat map of waits, gathered per 1 m cell of each floor (seconds).
    pub(super) show_heat: bool,
    pub(super) heat: HashMap<(i32, i32, i32), f64>,
    pub(super) heat_at: Option<f64>,
}

const AMBER: Color = Color::srgb(1.0, 0.6, 0.0);
const AMBER_UI: egui::Color32 = egui::Color32::from_rgb(255, 160, 0);

/// Vehicles stopped for others: an amber footprint round them; and, as a toggle, the heat
/// map of where vehicles waited (yellow to red by the time spent).
fn draw_traffic(
    live: Res<LiveSimulation>,
    doc: Res<Document>,
    mut stats: ResMut<LiveStats>,
    mut gizmos: Gizmos,
) {
    let Some(sim) = live.sim.as_ref() else {
        stats.heat.clear();
        stats.heat_at = None;
        return;
    };
    let now = sim.now();
    let dt = match stats.heat_at {
        Some(t) if now >= t => now - t,
        _ => {
            stats.heat.clear();
            0.0
        }
    };
    stats.heat_at = Some(now);
    for (i, v) in sim.vehicles().iter().enumerate() {
        if !v.traffic_wait {
            continue;
        }
        let Some(def) = doc.layout.vehicles.get(i) else {
            continue;
        };
        let c = def.vehicle_class();
        let p = v.position.as_vec3();
        let yaw = (-v.heading.z as f32).atan2(v.heading.x as f32);
        // A box round its body, so it reads at any angle.
        gizmos.cube(
            Transform::from_translation(p + Vec3::Y * (c.height * 0.5))
                .with_rotation(Quat::from_rotation_y(yaw))
                .with_scale(Vec3::new(c.length + 0.3, c.height + 0.1, c.width + 0.3)),
            AMBER,
        );
        let key = (
            p.x.floor() as i32,
            (p.y * 2.0).round() as i32,
            p.z.floor() as i32,
        );
        *stats.heat.entry(key).or_default() += dt;
    }
    if !stats.show_heat {
        return;
    }
    let most = stats.heat.values().copied().fold(1.0, f64::max);
    for (&(x, y, z), &t) in &stats.heat {
        let f = (t / most).sqrt() as f32;
        let color = Color::srgb(1.0, 1.0 - 0.9 * f, 0.1);
        let at = Vec3::new(x as f32 + 0.5, y as f32 * 0.5 + 0.08, z as f32 + 0.5);
        let iso = Isometry3d::new(at, Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2));
        for s in [0.9, 0.6, 0.3] {
            gizmos.rect(iso, Vec2::splat(s), color);
        }
    }
}
