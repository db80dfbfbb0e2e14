//! The side panel, one function per section, and the help and quit windows.

use super::*;
use crate::ecs::{
    Document, DocumentEdit, Edit, LiveSimulation, PlanConfig, Planning, Routes, SimControl,
};
use bevy::ecs::system::SystemParam;
use bevy::prelude::*;
use bevy::tasks::Task;
use bevy_egui::{EguiContexts, EguiGlobalSettings, EguiPrimaryContextPass, egui};
use driveway_core::scene::{Layout, MeshUnit, MeshUp};
use driveway_core::vehicle::Up;
use driveway_core::voxel::Resolution;
use glam::DVec3;
use std::collections::HashMap;

/// The egui side panel and windows.
pub(super) struct PanelsPlugin;

impl Plugin for PanelsPlugin {
    fn build(&self, app: &mut App) {
        // The panels' camera is spawned with the 3D camera.
        if let Some(mut egui) = app.world_mut().get_resource_mut::<EguiGlobalSettings>() {
            egui.auto_create_primary_context = false;
        }
        app.add_systems(Startup, configure_egui)
            .add_systems(EguiPrimaryContextPass, panels);
    }
}

pub(super) fn configure_egui(
    mut settings: ResMut<EguiGlobalSettings>,
    mut gizmos: ResMut<GizmoConfigStore>,
) {
    // Clicks and keys that egui uses never reach the 3D view.
    settings.enable_absorb_bevy_input_system = true;
    // Paths show through the floors above them.
    let (config, _) = gizmos.config_mut::<DefaultGizmoConfigGroup>();
    config.depth_bias = -1.0;
    config.line.width = 4.0;
}

/// What the panel reads and changes.
#[derive(SystemParam)]
pub(super) struct PanelState<'w> {
    view: ResMut<'w, View>,
    doc: ResMut<'w, Document>,
    planning: Res<'w, Planning>,
    config: Res<'w, PlanConfig>,
    routes: ResMut<'w, Routes>,
    edits: MessageWriter<'w, DocumentEdit>,
    dialogs: ResMut<'w, Dialogs>,
    exit: MessageWriter<'w, AppExit>,
    live: Res<'w, LiveSimulation>,
    controls: MessageWriter<'w, SimControl>,
    stats: ResMut<'w, LiveStats>,
    drag: Res<'w, crate::ecs::DragPreview>,
    settings: ResMut<'w, super::settings::Settings>,
    experiments: ResMut<'w, super::experiments::Experiments>,
}

pub(super) fn panels(mut contexts: EguiContexts, mut p: PanelState) -> Result {
    let ctx = contexts.ctx_mut()?.clone();
    let ctx = &ctx;
    let mut root = egui::Ui::new(
        ctx.clone(),
        "viewport".into(),
        egui::UiBuilder::new()
            .layer_id(egui::LayerId::background())
            .max_rect(ctx.viewport_rect()),
    );
    let side = egui::Panel::left("driveway")
        .default_size(340.0)
        .show(&mut root, |ui| {
            ui.heading("Driveway");
            file_bar(ui, &mut p);
            ui.separator();
            planning_status(ui, &p);
            grid(ui, &mut p);
            ui.separator();
            ui.collapsing("Vehicle classes", |ui| vehicle_classes(ui, &mut p));
            ui.collapsing("View", |ui| view_section(ui, &mut p.view));
            ui.collapsing("Inspector", |ui| inspector(ui, &mut p));
            ui.collapsing("Palette", |ui| {
                super::palette::palette_ui(ui, &mut p.view, &p.doc)
            });
            ui.collapsing("Zones", |ui| {
                zones::zones_ui(ui, &mut p.view, &p.doc, &mut p.edits)
            });
            egui::CollapsingHeader::new("Simulation")
                .default_open(p.view.sim_open)
                .show(ui, |ui| simulation(ui, &mut p));
            ui.collapsing("Routes", |ui| routes(ui, &mut p));
            egui::CollapsingHeader::new("Experiments")
                .default_open(p.experiments.running())
                .show(ui, |ui| {
                    super::experiments::experiments_ui(ui, &mut p.experiments, &p.doc.layout)
                });
            ui.separator();
            ui.label("H: help");
        });
    super::experiments::results_window(ctx, &mut p.experiments);
    if p.view.help {
        help_window(ctx);
    }
    if p.view.confirm_quit {
        quit_window(ctx, &mut p);
    }
    if p.view.open_error.is_some() {
        open_error_window(ctx, &mut p);
    }
    p.view.panel_width = side.response.rect.right() * ctx.pixels_per_point();
    Ok(())
}

/// Open, save, save as and import, and the last file message.
fn file_bar(ui: &mut egui::Ui, p: &mut PanelState) {
    ui.horizontal(|ui| {
        if ui.button("Open…").clicked() {
            p.dialogs.open = Some(spawn_dialog(false, &["toml"]));
        }
        if ui.button("Save").clicked() {
            save(&mut p.doc, &mut p.view, None, &mut p.dialogs);
        }
        if ui.button("Save as…").clicked() {
            p.dialogs.save_as = Some(spawn_dialog(true, &["toml"]));
        }
        if ui.button("Import mesh…").clicked() {
            p.dialogs.import = Some(spawn_dialog(false, &driveway_core::scene::MESH_EXTENSIONS));
        }
    });
    if let Some(m) = &p.view.message {
        ui.colored_label(egui::Color32::from_rgb(200, 120, 0), m);
    }
}

/// Whether the plan is up to date, its stage timings and the last edit's latency.
fn planning_status(ui: &mut egui::Ui, p: &PanelState) {
    let planned = p.planning.result.as_ref().map_or(0, |r| r.generation);
    let following = p
        .drag
        .latest
        .as_ref()
        .filter(|d| d.generation > planned && p.planning.dragging());
    if let Some(d) = following {
        // The drag's local updates: what the view shows while the full replan waits.
        ui.label(
            egui::RichText::new(format!(
                "following the drag: edit {} updated locally in {:.0} ms",
                d.generation, d.update_ms
            ))
            .color(egui::Color32::from_rgb(90, 170, 90)),
        );
    } else if p.planning.busy() {
        // No spinner: it would redraw every frame and slow the replan it reports on.
        ui.label(
            egui::RichText::new(format!("replanning edit {}…", p.planning.generation))
                .color(egui::Color32::from_rgb(200, 120, 0)),
        );
    } else {
        ui.label("plan up to date");
    }
    let Some(r) = &p.planning.result else { return };
    let t = &r.timings;
    ui.label(format!(
        "{} triangles · scene {:.0} ms · voxels {:.0} ms · surfaces {:.0} ms · total {:.0} ms",
        r.triangles, t.scene, t.voxelize, t.surfaces, t.total
    ));
    if let Some(l) = p.planning.last_latency_ms {
        let shown = p
            .view
            .on_screen_ms
            .map_or(String::new(), |s| format!(", on screen after {s:.0} ms"));
        ui.label(format!("last edit: plan ready after {l:.0} ms{shown}"));
    }
    if let Some(e) = &r.error {
        ui.colored_label(egui::Color32::RED, e.to_string());
        if r.planned.is_some() {
            ui.colored_label(
                egui::Color32::from_rgb(200, 120, 0),
                "showing the last plan that worked",
            );
        }
    }
    // A vehicle with no surface says why, where everyone sees it.
    for c in r.planned.iter().flat_map(|p| &p.classes) {
        if let Err(e) = &c.plan {
            let s = c.request.seed;
            ui.colored_label(
                egui::Color32::RED,
                format!(
                    "{}: home {:.2},{:.2},{:.2} is not on a driving surface: {e}{}",
                    c.request.class.name,
                    s.x,
                    s.y,
                    s.z,
                    driveway_core::surface::nearest_note(s, c.nearest)
                ),
            );
        }
    }
}

/// The cell size of the planning grid.
fn grid(ui: &mut egui::Ui, p: &mut PanelState) {
    let mut cell = match p.config.resolution {
        Resolution::Cell(c) => c,
        Resolution::Depth(_) => 0.1,
    };
    ui.horizontal(|ui| {
        ui.label("cell size (m)");
        let resp = ui.add(egui::Slider::new(&mut cell, 0.05..=0.5).step_by(0.01));
        if resp.drag_stopped() || (resp.changed() && !resp.dragged()) {
            p.edits
                .write(DocumentEdit(Edit::SetResolution(Resolution::Cell(cell))));
        }
    });
}

/// Every vehicle's parameters (an edit replans at once), its rectangles toggle, area and
/// rectangle count.
fn vehicle_classes(ui: &mut egui::Ui, p: &mut PanelState) {
    let stats: HashMap<String, (f64, usize)> = p
        .planning
        .result
        .as_ref()
        .and_then(|r| r.planned.as_ref())
        .map(|pl| {
            pl.classes
                .iter()
                .filter_map(|c| {
                    let plan = c.plan.as_ref().ok()?;
                    let vox = pl.voxels_for(&c.request.class);
                    Some((
                        c.request.class.name.clone(),
                        (plan.surface.area_m2(vox), plan.rects.rects.len()),
                    ))
                })
                .collect()
        })
        .unwrap_or_default();
    for v in p.doc.layout.vehicles.clone() {
        let c = v.vehicle_class();
        ui.push_id(&v.name, |ui| {
            ui.horizontal(|ui| {
                let mut shown = p.view.show_rects.get(&v.name).copied().unwrap_or(false);
                if ui
                    .checkbox(&mut shown, egui::RichText::new(&v.name).strong())
                    .changed()
                {
                    p.view.show_rects.insert(v.name.clone(), shown);
                }
                ui.label(format!("({})", v.class.name()));
                if let Some((a, n)) = stats.get(&v.name) {
                    ui.label(format!("{a:.0} m², {n} rects"));
                }
            });
            let mut next = v.clone();
            let mut changed = false;
            let mut field = |ui: &mut egui::Ui,
                             label: &str,
                             val: f32,
                             range: std::ops::RangeInclusive<f32>,
                             slot: &mut Option<f32>| {
                let mut x = val;
                ui.horizontal(|ui| {
                    ui.label(label);
                    let r = ui.add(egui::DragValue::new(&mut x).range(range).speed(0.01));
                    if r.drag_stopped() || (r.changed() && !r.dragged()) {
                        *slot = Some(x);
                        changed = true;
                    }
                });
            };
            field(ui, "height m", c.height, 0.1..=10.0, &mut next.height);
            field(ui, "width m", c.width, 0.1..=10.0, &mut next.width);
            field(ui, "length m", c.length, 0.1..=20.0, &mut next.length);
            field(
                ui,
                "max slope °",
                c.max_slope_deg,
                0.0..=90.0,
                &mut next.max_slope_deg,
            );
            field(ui, "max step m", c.max_step, 0.0..=2.0, &mut next.max_step);
            field(ui, "speed m/s", c.speed, 0.05..=20.0, &mut next.speed);
            let mut down = c.up == Up::NegY;
            if ui
                .checkbox(&mut down, "up = -Y (runs on undersides)")
                .changed()
            {
                next.up = Some(if down { Up::NegY } else { Up::PosY });
                changed = true;
            }
            if changed {
                p.edits.write(DocumentEdit(Edit::SetVehicle(next)));
            }
        });
        ui.separator();
    }
}

/// The view cut (one floor at a time) and drag snapping.
fn view_section(ui: &mut egui::Ui, view: &mut View) {
    let mut cut_on = view.cut.is_some();
    let mut cut = view.cut.unwrap_or(12.0);
    ui.horizontal(|ui| {
        ui.checkbox(&mut cut_on, "cut above");
        ui.add(egui::Slider::new(&mut cut, 0.0..=20.0).suffix(" m"));
    });
    let levels = view.levels.clone();
    ui.horizontal_wrapped(|ui| {
        ui.label("floor:");
        for l in levels.iter().filter(|l| **l >= -0.01) {
            if ui.button(format!("{l:.1}")).clicked() {
                cut_on = true;
                cut = *l as f32 + 3.0;
            }
        }
        if ui.button("all").clicked() {
            cut_on = false;
        }
    });
    let new = cut_on.then_some(cut);
    if new != view.cut {
        view.cut = new;
    }
    ui.checkbox(&mut view.snap, "snap drags to 0.5 m");
}

/// The selected object's place and rotation.
fn inspector(ui: &mut egui::Ui, p: &mut PanelState) {
    let Some(o) = p
        .view
        .selected
        .clone()
        .and_then(|s| p.doc.object(&s).cloned())
    else {
        ui.label("click an object to select it");
        return;
    };
    ui.label(format!(
        "{} ({:?}{})",
        o.name,
        o.role,
        if o.role.is_movable() { "" } else { ", fixed" }
    ));
    let mut pos = o.position;
    let mut rot = o.rotation_y_deg;
    let mut changed = false;
    ui.horizontal(|ui| {
        for (i, l) in ["x", "y", "z"].iter().enumerate() {
            ui.label(*l);
            changed |= ui
                .add(egui::DragValue::new(&mut pos[i]).speed(0.05))
                .changed();
        }
    });
    ui.horizontal(|ui| {
        ui.label("rotation °");
        changed |= ui.add(egui::DragValue::new(&mut rot).speed(1.0)).changed();
    });
    if changed && o.role.is_movable() {
        p.edits.write(DocumentEdit(Edit::Move {
            object: o.name.clone(),
            position: pos,
            rotation_y_deg: rot,
        }));
    }
    // How the mesh file is read, and the size that gives: a hall 1000 times too big is a
    // file in millimetres.
    let (mut up, mut unit) = (o.up, o.unit);
    ui.horizontal(|ui| {
        ui.label("file up");
        for (label, u) in [("y", MeshUp::Y), ("z", MeshUp::Z)] {
            ui.selectable_value(&mut up, u, label);
        }
        ui.label("unit");
        for u in MeshUnit::ALL {
            ui.selectable_value(&mut unit, u, u.name());
        }
    });
    if (up, unit) != (o.up, o.unit) {
        p.edits.write(DocumentEdit(Edit::SetMeshFrame {
            object: o.name.clone(),
            up,
            unit,
        }));
    }
    // Measured once per mesh and frame, not every frame (a hall has many triangles).
    let key = (p.doc.layout.base_dir().join(&o.mesh), o.frame());
    let cached = p
        .view
        .mesh_size
        .as_ref()
        .filter(|(k, _)| *k == key)
        .map(|c| c.1);
    let size = cached.or_else(|| {
        let mesh = p.doc.layout.mesh_of(&o, &p.doc.meshes)?;
        let (lo, hi) = mesh
            .objects
            .iter()
            .flat_map(|(_, t)| t.iter().flatten())
            .map(|&q| key.1.apply(q.as_dvec3()))
            .fold(
                (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
                |(lo, hi), q| (lo.min(q), hi.max(q)),
            );
        p.view.mesh_size = Some((key.clone(), hi - lo));
        Some(hi - lo)
    });
    if let Some(size) = size {
        ui.label(format!(
            "size {:.2} × {:.2} × {:.2} m (x, height, z)",
            size.x, size.y, size.z
        ));
    }
}

/// The live simulation's play bar, and a whole run in the background with its statistics.
fn simulation(ui: &mut egui::Ui, p: &mut PanelState) {
    if p.doc.layout.stations.is_empty() {
        ui.label("this layout has no [[station]] / [[connection]] entries");
        return;
    }
    ui.label(egui::RichText::new("Live (animated in the 3D view)").strong());
    if ui
        .checkbox(&mut p.settings.autoplay, "play when a layout opens")
        .on_hover_text("remembered for the next time the editor opens")
        .changed()
    {
        p.settings.save();
    }
    live_simulation_ui(ui, &p.live, &mut p.controls, &mut p.stats);
    ui.separator();
    ui.label(egui::RichText::new("Whole run (background)").strong());
    let dialogs = &mut *p.dialogs;
    ui.horizontal(|ui| {
        ui.add(
            egui::DragValue::new(&mut dialogs.sim_hours)
                .range(0.1..=168.0)
                .speed(0.1)
                .suffix(" h"),
        );
        if dialogs.simulation.is_some() {
            ui.spinner();
        } else if ui.button("Simulate").clicked() {
            let hours = if dialogs.sim_hours > 0.0 {
                dialogs.sim_hours
            } else {
                8.0
            };
            dialogs.simulation = Some(spawn_simulation(p.doc.layout.clone(), hours));
        }
    });
    let Some(r) = &dialogs.report else { return };
    ui.label(format!(
        "{:.1} h: {} tokens created, {} delivered, {} in the system, {} failed",
        r.until_s / 3600.0,
        r.tokens_created,
        r.tokens_delivered,
        r.tokens_in_system,
        r.tokens_failed
    ));
    let down = |s: f64, n: u64| {
        if n > 0 {
            format!(" · down {:.0} min ({n}×)", s / 60.0)
        } else {
            String::new()
        }
    };
    for v in &r.vehicles {
        ui.horizontal(|ui| {
            ui.label(format!("{:<12}", v.name));
            ui.add(egui::ProgressBar::new(v.utilisation as f32).text(format!(
                "{:.0}% · {} jobs{}{}",
                v.utilisation * 100.0,
                v.jobs,
                down(v.down_s, v.breakdowns),
                if v.traffic_wait_s > 0.5 {
                    format!(" · traffic wait {:.0} min", v.traffic_wait_s / 60.0)
                } else {
                    String::new()
                }
            )));
        });
    }
    for s in r.stations.iter().filter(|s| s.breakdowns > 0) {
        ui.label(format!(
            "{}: {} breakdown{}, down {:.0} min ({:.1}% of the run)",
            s.name,
            s.breakdowns,
            if s.breakdowns == 1 { "" } else { "s" },
            s.down_s / 60.0,
            100.0 * s.down_s / r.until_s.max(1.0)
        ));
    }
    for c in &r.connections {
        ui.label(format!(
            "{} -> {}: {} jobs, {:.1}/h, transport {:.0} s (p95 {:.0} s), wait {:.0} s",
            c.from,
            c.to,
            c.jobs,
            c.throughput_per_h,
            c.transport_mean_s,
            c.transport_p95_s,
            c.waiting_mean_s
        ));
    }
    for f in r.failures.iter().take(5) {
        ui.colored_label(
            egui::Color32::RED,
            format!("{:.0} s {}: {}", f.time, f.connection, f.reason),
        );
    }
    gantt(ui, r);
}

/// The vehicle for new routes, and every route with its length and time.
fn routes(ui: &mut egui::Ui, p: &mut PanelState) {
    ui.checkbox(
        &mut p.routes.show_connections,
        "every connection's route, for each of its vehicles",
    );
    if p.routes.connections.is_empty() {
        ui.label("no connections in the layout");
    }
    let mut flip = None;
    for (i, c) in p.routes.connections.iter().enumerate() {
        ui.horizontal(|ui| {
            let mut on = !p
                .routes
                .hidden
                .iter()
                .any(|(f, t)| *f == c.from && *t == c.to);
            if ui
                .checkbox(&mut on, "")
                .on_hover_text("draw this connection's routes")
                .changed()
            {
                flip = Some((c.from.clone(), c.to.clone()));
            }
            let what = if c.path.found {
                format!(
                    "{} -> {} · {}: {:.1} m, {:.0} s",
                    c.from, c.to, c.vehicle, c.path.length_m, c.path.time_s
                )
            } else {
                format!("{} -> {} · {}: no path", c.from, c.to, c.vehicle)
            };
            let picked = p.view.selected_route == Some(i);
            let label = ui.selectable_label(picked, what);
            let label = match &c.path.reason {
                Some(why) if !c.path.found => label.on_hover_text(why.to_string()),
                _ => label.on_hover_text("highlight it in the view"),
            };
            if label.clicked() {
                p.view.selected_route = if picked { None } else { Some(i) };
            }
        });
    }
    if let Some(k) = flip {
        if let Some(at) = p.routes.hidden.iter().position(|h| *h == k) {
            p.routes.hidden.remove(at);
        } else {
            p.routes.hidden.push(k);
        }
    }
    ui.separator();
    let names: Vec<String> = p
        .doc
        .layout
        .vehicles
        .iter()
        .map(|v| v.name.clone())
        .collect();
    let current = p
        .view
        .route_vehicle
        .clone()
        .or_else(|| names.first().cloned())
        .unwrap_or_default();
    egui::ComboBox::from_label("vehicle for new routes")
        .selected_text(current.clone())
        .show_ui(ui, |ui| {
            for n in &names {
                if ui.selectable_label(*n == current, n).clicked() {
                    p.view.route_vehicle = Some(n.clone());
                }
            }
        });
    ui.label(if p.view.route_start.is_some() {
        "shift-click the goal"
    } else {
        "shift-click a start on a floor"
    });
    let mut remove = None;
    for (i, (req, res)) in p.routes.requests.iter().zip(&p.routes.results).enumerate() {
        ui.horizontal(|ui| {
            if res.found {
                ui.label(format!(
                    "{}: {:.1} m, {:.0} s",
                    req.vehicle, res.length_m, res.time_s
                ));
            } else {
                let why = res
                    .reason
                    .as_ref()
                    .map(|e| e.to_string())
                    .unwrap_or_default();
                ui.label(format!("{}: no path", req.vehicle))
                    .on_hover_text(why);
            }
            if ui.small_button("✕").clicked() {
                remove = Some(i);
            }
        });
    }
    if let Some(i) = remove {
        p.routes.requests.remove(i);
    }
}

fn help_window(ctx: &egui::Context) {
    egui::Window::new("Controls")
        .collapsible(false)
        .show(ctx, |ui| {
            for (k, what) in HELP {
                ui.horizontal(|ui| {
                    ui.label(egui::RichText::new(*k).monospace().strong());
                    ui.label(*what);
                });
            }
        });
}

/// A layout that could not be opened: what is wrong, and another try.
fn open_error_window(ctx: &egui::Context, p: &mut PanelState) {
    let message = p.view.open_error.clone().unwrap_or_default();
    egui::Window::new("Could not open the layout")
        .collapsible(false)
        .show(ctx, |ui| {
            ui.colored_label(egui::Color32::RED, message);
            ui.horizontal(|ui| {
                if ui.button("Open…").clicked() {
                    p.dialogs.open = Some(spawn_dialog(false, &["toml"]));
                }
                if ui.button("Close").clicked() {
                    p.view.open_error = None;
                }
            });
        });
}

fn quit_window(ctx: &egui::Context, p: &mut PanelState) {
    egui::Window::new("Unsaved changes")
        .collapsible(false)
        .show(ctx, |ui| {
            ui.label("The layout has unsaved changes.");
            ui.horizontal(|ui| {
                if ui.button("Save and quit").clicked() {
                    save(&mut p.doc, &mut p.view, None, &mut p.dialogs);
                    if !p.doc.modified {
                        p.exit.write(AppExit::Success);
                    }
                }
                if ui.button("Quit without saving").clicked() {
                    p.exit.write(AppExit::Success);
                }
                if ui.button("Cancel").clicked() {
                    p.view.confirm_quit = false;
                }
            });
        });
}

/// Each vehicle's activity over the run: busy from assignment to unloading (green, red when
/// the job failed), broken down (orange); below, each machine that broke down: processing
/// (blue) and down (orange).
pub(super) fn gantt(ui: &mut egui::Ui, report: &driveway_core::sim::Report) {
    const DOWN: egui::Color32 = egui::Color32::from_rgb(230, 140, 30);
    let machines: Vec<&str> = report
        .stations
        .iter()
        .filter(|s| s.breakdowns > 0)
        .map(|s| s.name.as_str())
        .collect();
    let rows = report.vehicles.len() + machines.len();
    let width = ui.available_width().max(100.0);
    let row = 14.0;
    let (rect, _) = ui.allocate_exact_size(
        egui::vec2(width, row * rows as f32 + 4.0),
        egui::Sense::hover(),
    );
    let painter = ui.painter_at(rect);
    let x = |t: f64| rect.left() + 70.0 + (width - 72.0) * (t / report.until_s.max(1.0)) as f32;
    let bar = |y0: f32, from: f64, to: f64, color| {
        painter.rect_filled(
            egui::Rect::from_min_max(
                egui::pos2(x(from), y0 + 2.0),
                egui::pos2(x(to).max(x(from) + 1.0), y0 + row - 2.0),
            ),
            0.0,
            color,
        );
    };
    let label = |y0: f32, name: &str| {
        painter.text(
            egui::pos2(rect.left(), y0 + row * 0.5),
            egui::Align2::LEFT_CENTER,
            name,
            egui::FontId::proportional(10.0),
            egui::Color32::LIGHT_GRAY,
        );
    };
    for (i, v) in report.vehicles.iter().enumerate() {
        let y0 = rect.top() + i as f32 * row;
        label(y0, &v.name);
        let (mut start, mut broke) = (None, None);
        for e in report.log.iter().filter(|e| e.vehicle == v.name) {
            match e.event.as_str() {
                "assign" => start = Some(e.time),
                "unload" | "failed" => {
                    if let Some(s) = start.take() {
                        let color = if e.event == "failed" {
                            egui::Color32::RED
                        } else {
                            egui::Color32::from_rgb(60, 170, 90)
                        };
                        bar(y0, s, e.time, color);
                    }
                }
                "breakdown" => broke = Some(e.time),
                "repaired" => {
                    if let Some(s) = broke.take() {
                        bar(y0, s, e.time, DOWN);
                    }
                }
                _ => {}
            }
        }
        if let Some(s) = broke {
            bar(y0, s, report.until_s, DOWN);
        }
    }
    for (i, name) in machines.iter().enumerate() {
        let y0 = rect.top() + (report.vehicles.len() + i) as f32 * row;
        label(y0, name);
        let mut working = std::collections::HashMap::new();
        let (mut broke, mut downs) = (None, Vec::new());
        // Machine events only (a vehicle's unload there names the station too).
        for e in report
            .log
            .iter()
            .filter(|e| e.station == *name && e.vehicle.is_empty())
        {
            match e.event.as_str() {
                "process" => {
                    working.insert(e.token, e.time);
                }
                "processed" => {
                    if let Some(s) = working.remove(&e.token) {
                        bar(y0, s, e.time, egui::Color32::from_rgb(70, 120, 210));
                    }
                }
                "breakdown" => broke = Some(e.time),
                "repaired" => downs.extend(broke.take().map(|s| (s, e.time))),
                _ => {}
            }
        }
        downs.extend(broke.map(|s| (s, report.until_s)));
        // On top: a paused job's bar spans its machine's repair.
        for (s, t) in downs {
            bar(y0, s, t, DOWN);
        }
    }
}

/// Runs the layout's material flow on real paths for `hours` (in a task).
pub(super) fn spawn_simulation(
    layout: Layout,
    hours: f64,
) -> Task<Result<driveway_core::sim::Report, String>> {
    bevy::tasks::AsyncComputeTaskPool::get().spawn(async move {
        let (mut travel, vehicles) =
            driveway_core::transport::PathTravel::new(&layout, Resolution::Cell(0.1))
                .map_err(|e| e.to_string())?;
        let model = driveway_core::sim::Model::new(
            layout.stations.clone(),
            layout.connections.clone(),
            vehicles,
        )
        .map_err(|e| e.to_string())?;
        Ok(driveway_core::sim::simulate(
            &model,
            &mut travel,
            &mut driveway_core::sim::NearestIdle,
            hours * 3600.0,
            1,
            true,
        ))
    })
}
