//! Picking and dragging objects, homes and stations, route clicks, and the keyboard. Every
//! change is an edit message, so the headless tests exercise the same commands.

use super::*;
use crate::ecs::{Document, DocumentEdit, Edit, RouteRequest, Routes};
use bevy::picking::pointer::PointerButton;
use bevy::prelude::*;
use bevy_egui::input::EguiWantsInput;
use glam::DVec3;

/// The keyboard; the pointer's observers are attached where the entities are spawned.
pub(super) struct InteractionPlugin;

impl Plugin for InteractionPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(Update, (keyboard, zones::draw_draft));
    }
}

/// Where a pointer ray meets the horizontal plane at height `y`.
pub(super) fn pointer_on_plane(
    cameras: &Query<(&Camera, &GlobalTransform), With<OrbitCamera>>,
    screen: Vec2,
    y: f32,
) -> Option<Vec3> {
    let (cam, tf) = cameras.iter().next()?;
    let ray = cam.viewport_to_world(tf, screen).ok()?;
    let t = ray.intersect_plane(Vec3::new(0.0, y, 0.0), InfinitePlane3d::new(Vec3::Y))?;
    Some(ray.get_point(t))
}

/// Offset between the grabbed point and the object's origin while dragging.
#[derive(Component)]
pub(super) struct Grab {
    pub(super) offset: Vec3,
    pub(super) height: f32,
}

pub(super) fn start_drag(
    ev: On<Pointer<DragStart>>,
    mut commands: Commands,
    objects: Query<&ObjectView>,
    doc: Res<Document>,
    mut view: ResMut<View>,
) {
    if zones::start_zone(&ev, &mut view, &doc) || ev.button != PointerButton::Primary {
        return;
    }
    let Ok(v) = objects.get(ev.entity) else {
        return;
    };
    let Some(o) = doc.object(&v.name).filter(|o| o.role.is_movable()) else {
        return;
    };
    let pos = DVec3::from(o.position).as_vec3();
    let hit = ev.hit.position.unwrap_or(pos);
    view.selected = Some(v.name.clone());
    commands.entity(ev.entity).insert(Grab {
        offset: pos - Vec3::new(hit.x, pos.y, hit.z),
        height: pos.y,
    });
}

pub(super) fn drag_object(
    ev: On<Pointer<Drag>>,
    objects: Query<(&ObjectView, Option<&Grab>)>,
    cameras: Query<(&Camera, &GlobalTransform), With<OrbitCamera>>,
    doc: Res<Document>,
    mut view: ResMut<View>,
    mut edits: MessageWriter<DocumentEdit>,
) {
    if zones::drag_zone(&ev, &mut view, &cameras) || ev.button != PointerButton::Primary {
        return;
    }
    let Ok((v, Some(grab))) = objects.get(ev.entity) else {
        return;
    };
    let Some(o) = doc.object(&v.name) else { return };
    let Some(p) = pointer_on_plane(&cameras, ev.pointer_location.position, grab.height) else {
        return;
    };
    let mut target = p + grab.offset;
    if view.snap {
        target.x = (target.x * 2.0).round() / 2.0;
        target.z = (target.z * 2.0).round() / 2.0;
    }
    edits.write(DocumentEdit(Edit::Move {
        object: v.name.clone(),
        position: [target.x as f64, o.position[1], target.z as f64],
        rotation_y_deg: o.rotation_y_deg,
    }));
}

pub(super) fn end_drag(
    ev: On<Pointer<DragEnd>>,
    mut commands: Commands,
    mut view: ResMut<View>,
    doc: Res<Document>,
    mut edits: MessageWriter<DocumentEdit>,
) {
    commands.entity(ev.entity).remove::<Grab>();
    zones::end_zone(&mut view, &doc, &mut edits);
}

/// Taking hold of anything draggable starts a drag's stream of edits: its first move is
/// updated locally too, not replanned in full.
pub(super) fn hold_drag(
    _: On<Pointer<DragStart>>,
    mut started: MessageWriter<crate::ecs::DragStarted>,
) {
    started.write(crate::ecs::DragStarted);
}

/// Letting go of anything draggable ends the drag's stream of edits: replan now.
pub(super) fn release_drag(
    _: On<Pointer<DragEnd>>,
    mut ended: MessageWriter<crate::ecs::DragEnded>,
) {
    ended.write(crate::ecs::DragEnded);
}

pub(super) fn drag_home(
    ev: On<Pointer<Drag>>,
    homes: Query<&HomeMarker>,
    cameras: Query<(&Camera, &GlobalTransform), With<OrbitCamera>>,
    doc: Res<Document>,
    mut edits: MessageWriter<DocumentEdit>,
) {
    let Ok(h) = homes.get(ev.entity) else { return };
    let Some(v) = doc.layout.vehicles.iter().find(|v| v.name == h.vehicle) else {
        return;
    };
    let Some(home) = v.home else { return };
    let Some(p) = pointer_on_plane(&cameras, ev.pointer_location.position, home[1] as f32) else {
        return;
    };
    let mut v = v.clone();
    v.home = Some([p.x as f64, home[1], p.z as f64]);
    edits.write(DocumentEdit(Edit::SetVehicle(v)));
}

pub(super) fn drag_station(
    ev: On<Pointer<Drag>>,
    markers: Query<&StationMarker>,
    cameras: Query<(&Camera, &GlobalTransform), With<OrbitCamera>>,
    doc: Res<Document>,
    mut edits: MessageWriter<DocumentEdit>,
) {
    let Ok(m) = markers.get(ev.entity) else {
        return;
    };
    let Some(s) = doc.layout.stations.iter().find(|s| s.name == m.station) else {
        return;
    };
    let y = s.position[1];
    let Some(p) = pointer_on_plane(&cameras, ev.pointer_location.position, y as f32) else {
        return;
    };
    edits.write(DocumentEdit(Edit::MoveStation {
        station: m.station.clone(),
        position: [p.x as f64, y, p.z as f64],
    }));
}

/// Click selects; shift-click sets a route's start, then its goal.
pub(super) fn click_object(
    ev: On<Pointer<Click>>,
    objects: Query<&ObjectView>,
    keys: Res<ButtonInput<KeyCode>>,
    doc: Res<Document>,
    mut view: ResMut<View>,
    mut routes: ResMut<Routes>,
) {
    if ev.button != PointerButton::Primary {
        return;
    }
    let shift = keys.pressed(KeyCode::ShiftLeft) || keys.pressed(KeyCode::ShiftRight);
    if shift {
        let Some(p) = ev.hit.position else { return };
        let p = p.as_dvec3();
        let vehicle = view
            .route_vehicle
            .clone()
            .or_else(|| doc.layout.vehicles.first().map(|v| v.name.clone()));
        let Some(vehicle) = vehicle else { return };
        match view.route_start.take() {
            None => view.route_start = Some(p),
            Some(from) => routes.requests.push(RouteRequest {
                vehicle,
                from,
                to: p,
            }),
        }
        return;
    }
    if let Ok(v) = objects.get(ev.entity) {
        view.selected = Some(v.name.clone());
    }
}

#[allow(clippy::too_many_arguments)]
pub(super) fn keyboard(
    keys: Res<ButtonInput<KeyCode>>,
    egui_input: Res<EguiWantsInput>,
    mut view: ResMut<View>,
    mut doc: ResMut<Document>,
    mut edits: MessageWriter<DocumentEdit>,
    mut cams: Query<&mut OrbitCamera>,
    mut dialogs: ResMut<Dialogs>,
) {
    if egui_input.wants_any_keyboard_input() {
        return;
    }
    let ctrl = keys.pressed(KeyCode::ControlLeft) || keys.pressed(KeyCode::ControlRight);
    let shift = keys.pressed(KeyCode::ShiftLeft) || keys.pressed(KeyCode::ShiftRight);
    if keys.just_pressed(KeyCode::F1) || keys.just_pressed(KeyCode::KeyH) {
        view.help = !view.help;
    }
    if keys.just_pressed(KeyCode::KeyF) {
        let (lo, hi) = layout_bounds(&doc);
        if let Ok(mut c) = cams.single_mut() {
            *c = frame(lo, hi);
        }
    }
    if keys.just_pressed(KeyCode::KeyG)
        && let Some(o) = view.selected.as_ref().and_then(|s| doc.object(s))
        && let Ok(mut c) = cams.single_mut()
    {
        c.focus = DVec3::from(o.position).as_vec3();
        c.distance = 15.0;
    }
    if ctrl && keys.just_pressed(KeyCode::KeyZ) {
        edits.write(DocumentEdit(if shift { Edit::Redo } else { Edit::Undo }));
    }
    if ctrl && keys.just_pressed(KeyCode::KeyY) {
        edits.write(DocumentEdit(Edit::Redo));
    }
    if ctrl && keys.just_pressed(KeyCode::KeyS) {
        save(&mut doc, &mut view, None, &mut dialogs);
    }
    if ctrl && keys.just_pressed(KeyCode::KeyO) {
        dialogs.open = Some(spawn_dialog(false, &["toml"]));
    }
    if keys.just_pressed(KeyCode::Escape) {
        view.route_start = None;
        view.selected = None;
    }
    let Some(sel) = view.selected.clone() else {
        return;
    };
    let Some(o) = doc.object(&sel).cloned() else {
        return;
    };
    if keys.just_pressed(KeyCode::KeyR) {
        let step = if shift { 15.0 } else { 90.0 };
        edits.write(DocumentEdit(Edit::Move {
            object: sel.clone(),
            position: o.position,
            rotation_y_deg: o.rotation_y_deg + step,
        }));
    }
    if keys.just_pressed(KeyCode::Delete) || keys.just_pressed(KeyCode::Backspace) {
        edits.write(DocumentEdit(Edit::Delete {
            object: sel.clone(),
        }));
        view.selected = None;
    }
    if ctrl && keys.just_pressed(KeyCode::KeyD) {
        let mut n = 2;
        while doc.object(&format!("{sel}_{n}")).is_some() {
            n += 1;
        }
        edits.write(DocumentEdit(Edit::Duplicate {
            object: sel.clone(),
            new_name: format!("{sel}_{n}"),
            offset: [2.0, 0.0, 2.0],
        }));
    }
}
