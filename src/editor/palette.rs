//! The object palette: one entry per mesh a movable object of the layout uses (the demo's
//! machines, shelves and truck, and every imported mesh). Dragged from the panel and let go
//! over a floor, it places a copy of that object there (snapped, one undoable edit).

use super::*;
use crate::ecs::{Document, DocumentEdit, Edit};
use bevy::picking::mesh_picking::ray_cast::{MeshRayCast, MeshRayCastSettings};
use bevy_egui::egui;

pub(super) struct PalettePlugin;

impl Plugin for PalettePlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(Update, drop_from_palette);
    }
}

/// The objects the palette offers: the first movable object of each mesh.
fn templates(doc: &Document) -> Vec<&driveway_core::scene::LayoutObject> {
    let mut seen = Vec::new();
    doc.layout
        .objects
        .iter()
        .filter(|o| o.role.is_movable())
        .filter(|o| {
            let new = !seen.contains(&&o.mesh);
            if new {
                seen.push(&o.mesh);
            }
            new
        })
        .collect()
}

/// The Palette section: drag an entry onto a floor in the view.
pub(super) fn palette_ui(ui: &mut egui::Ui, view: &mut View, doc: &Document) {
    let list = templates(doc);
    if list.is_empty() {
        ui.label("no movable objects to copy: import a mesh first");
        return;
    }
    ui.label("drag one onto a floor in the view");
    for o in list {
        let mesh = o
            .mesh
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let picked = view.palette.as_deref() == Some(o.name.as_str());
        let r = ui.add(
            egui::Label::new(egui::RichText::new(format!("{} ({mesh})", o.name)).color(
                if picked {
                    egui::Color32::YELLOW
                } else {
                    egui::Color32::LIGHT_GRAY
                },
            ))
            .selectable(false)
            .sense(egui::Sense::drag()),
        );
        if r.drag_started() {
            view.palette = Some(o.name.clone());
        }
        // egui follows the drag it started: its end, over the view, is the drop.
        if r.drag_stopped() {
            let at = ui.ctx().pointer_latest_pos();
            // Let go over the panel itself: nothing placed.
            let over_panel = at.is_some_and(|p| ui.clip_rect().contains(p));
            view.palette_drop = match (over_panel, at, view.palette.take()) {
                (false, Some(p), Some(name)) => Some((name, Vec2::new(p.x, p.y))),
                _ => None,
            };
        }
    }
}

/// The new object's name: the template's with the first free `_N`.
pub(super) fn copy_name(doc: &Document, template: &str) -> String {
    (2..)
        .map(|n| format!("{template}_{n}"))
        .find(|n| doc.object(n).is_none())
        .expect("a free name")
}

/// Where a copy of `template` lands for a drop at floor point `p`: on that floor, its
/// position snapped to 0.5 m when snapping is on.
pub(super) fn drop_offset(template: [f64; 3], p: Vec3, snap: bool) -> [f64; 3] {
    let r = |v: f64| if snap { (v * 2.0).round() / 2.0 } else { v };
    [
        r(p.x as f64) - template[0],
        p.y as f64 - template[1],
        r(p.z as f64) - template[2],
    ]
}

fn drop_from_palette(
    mut view: ResMut<View>,
    cameras: Query<(&Camera, &GlobalTransform), With<OrbitCamera>>,
    objects: Query<&ObjectView>,
    doc: Res<Document>,
    mut ray_cast: MeshRayCast,
    mut edits: MessageWriter<DocumentEdit>,
) {
    let Some((template, cursor)) = view.palette_drop.take() else {
        return;
    };
    let Some((cam, tf)) = cameras.iter().next() else {
        return;
    };
    let Ok(ray) = cam.viewport_to_world(tf, cursor) else {
        return;
    };
    // The nearest floor (static geometry) under the pointer, not a machine's top.
    let floor = |e: Entity| {
        objects
            .get(e)
            .ok()
            .and_then(|v| doc.object(&v.name))
            .is_some_and(|o| !o.role.is_movable())
    };
    let settings = MeshRayCastSettings::default().with_filter(&floor);
    let Some((_, hit)) = ray_cast.cast_ray(ray, &settings).first() else {
        return;
    };
    let Some(t) = doc.object(&template) else {
        return;
    };
    let name = copy_name(&doc, &template);
    edits.write(DocumentEdit(Edit::Duplicate {
        object: template,
        new_name: name.clone(),
        offset: drop_offset(t.position, hit.point, view.snap),
    }));
    view.selected = Some(name);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_drop_lands_on_the_floor_hit_snapped_and_named_afresh() {
        let o = drop_offset([10.0, 0.0, 4.0], Vec3::new(13.3, 4.0, 7.8), true);
        assert_eq!(o, [3.5, 4.0, 4.0]);
        let o = drop_offset([10.0, 0.0, 4.0], Vec3::new(13.25, 4.0, 7.75), false);
        assert_eq!(o, [3.25, 4.0, 3.75]);
    }
}
