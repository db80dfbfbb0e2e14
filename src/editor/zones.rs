//! Traffic zones in the editor: drawn by dragging a rectangle on a floor (with the zone tool
//! on), edited, moved and deleted in the Zones section; every change is an undoable edit.

use super::*;
use crate::ecs::{Document, DocumentEdit, Edit};
use bevy::picking::pointer::PointerButton;
use bevy_egui::egui;
use driveway_core::zone::Zone;

/// The zone being drawn: the floor point the drag started at and where the pointer is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ZoneDraft {
    pub(crate) from: Vec3,
    pub(crate) to: Vec3,
}

/// A zone of the box from `a` to `b` on the floor at `a`'s height: 3 m high, a speed limit
/// of 1 m/s to start with (the inspector changes the rule).
pub(super) fn zone_from_drag(doc: &Document, a: Vec3, b: Vec3) -> Option<Zone> {
    let (lo, hi) = (a.min(b), a.max(b));
    if hi.x - lo.x < 0.2 || hi.z - lo.z < 0.2 {
        return None;
    }
    let r = |v: f32| ((v as f64) * 10.0).round() / 10.0;
    Some(Zone {
        name: driveway_core::document::free_zone_name(&doc.layout, "zone"),
        min: Some([r(lo.x), r(a.y) - 0.5, r(lo.z)]),
        max: Some([r(hi.x), r(a.y) + 3.0, r(hi.z)]),
        polygon: None,
        y: None,
        direction: None,
        speed_limit: Some(1.0),
        forbidden: false,
        vehicles: Vec::new(),
    })
}

pub(super) fn start_zone(ev: &Pointer<DragStart>, view: &mut View) -> bool {
    if !view.zone_tool || ev.button != PointerButton::Primary {
        return false;
    }
    if let Some(p) = ev.hit.position {
        view.zone_draft = Some(ZoneDraft { from: p, to: p });
    }
    true
}

pub(super) fn drag_zone(
    ev: &Pointer<Drag>,
    view: &mut View,
    cameras: &Query<(&Camera, &GlobalTransform), With<OrbitCamera>>,
) -> bool {
    if !view.zone_tool {
        return false;
    }
    if let Some(d) = &mut view.zone_draft
        && let Some(p) =
            interaction::pointer_on_plane(cameras, ev.pointer_location.position, d.from.y)
    {
        d.to = p;
    }
    true
}

/// The drag ended: the drawn box becomes a zone (one undo step), selected in the inspector.
pub(super) fn end_zone(view: &mut View, doc: &Document, edits: &mut MessageWriter<DocumentEdit>) {
    let Some(d) = view.zone_draft.take() else {
        return;
    };
    if let Some(z) = zone_from_drag(doc, d.from, d.to) {
        view.selected_zone = Some(z.name.clone());
        edits.write(DocumentEdit(Edit::SetZone(z)));
    }
}

pub(super) fn draw_draft(view: Res<View>, mut gizmos: Gizmos) {
    if let Some(d) = view.zone_draft {
        let (lo, hi) = (d.from.min(d.to), d.from.max(d.to));
        let y = d.from.y + 0.05;
        let c = Color::srgb(1.0, 1.0, 1.0);
        gizmos.linestrip(
            [
                Vec3::new(lo.x, y, lo.z),
                Vec3::new(hi.x, y, lo.z),
                Vec3::new(hi.x, y, hi.z),
                Vec3::new(lo.x, y, hi.z),
                Vec3::new(lo.x, y, lo.z),
            ],
            c,
        );
    }
}

/// The Zones section: the draw tool, the list, and the selected zone's rule and place.
pub(super) fn zones_ui(
    ui: &mut egui::Ui,
    view: &mut View,
    doc: &Document,
    edits: &mut MessageWriter<DocumentEdit>,
) {
    ui.checkbox(
        &mut view.zone_tool,
        "draw a zone: drag a rectangle on a floor",
    )
    .on_hover_text("while on, a left drag on a floor draws a zone instead of moving things");
    if doc.layout.zones.is_empty() {
        ui.label("no zones");
        return;
    }
    for z in &doc.layout.zones {
        let rule = if z.forbidden {
            "no entry".to_string()
        } else {
            let mut r = Vec::new();
            if z.direction.is_some() {
                r.push("one-way".to_string());
            }
            if let Some(v) = z.speed_limit {
                r.push(format!("{v} m/s"));
            }
            r.join(", ")
        };
        let on = view.selected_zone.as_deref() == Some(z.name.as_str());
        if ui
            .selectable_label(on, format!("{} · {rule}", z.name))
            .clicked()
        {
            view.selected_zone = Some(z.name.clone());
        }
    }
    let Some(z) = view
        .selected_zone
        .as_ref()
        .and_then(|n| doc.layout.zones.iter().find(|z| &z.name == n))
        .cloned()
    else {
        return;
    };
    ui.separator();
    let mut next = z.clone();
    ui.horizontal(|ui| {
        ui.label("rule");
        ui.checkbox(&mut next.forbidden, "no entry");
    });
    if !next.forbidden {
        ui.horizontal(|ui| {
            let mut limited = next.speed_limit.is_some();
            ui.checkbox(&mut limited, "speed limit");
            let mut v = next.speed_limit.unwrap_or(1.0);
            if limited {
                ui.add(
                    egui::DragValue::new(&mut v)
                        .speed(0.05)
                        .range(0.05..=20.0)
                        .suffix(" m/s"),
                );
            }
            next.speed_limit = limited.then_some(v);
        });
        ui.horizontal(|ui| {
            ui.label("one-way");
            for (label, d) in [
                ("off", None),
                ("+x", Some([1.0, 0.0])),
                ("−x", Some([-1.0, 0.0])),
                ("+z", Some([0.0, 1.0])),
                ("−z", Some([0.0, -1.0])),
            ] {
                if ui.selectable_label(next.direction == d, label).clicked() {
                    next.direction = d;
                }
            }
        });
    }
    let mut who = next.vehicles.join(", ");
    ui.horizontal(|ui| {
        ui.label("for");
        ui.text_edit_singleline(&mut who)
            .on_hover_text("vehicle or class names, comma-separated; empty: every vehicle");
    });
    next.vehicles = who
        .split(',')
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect();
    if let (Some(mut lo), Some(mut hi)) = (next.min, next.max) {
        // Its place: the centre moves it, the size keeps the centre.
        let mut c = [(lo[0] + hi[0]) / 2.0, (lo[2] + hi[2]) / 2.0];
        let mut size = [hi[0] - lo[0], hi[2] - lo[2]];
        ui.horizontal(|ui| {
            ui.label("centre x");
            ui.add(egui::DragValue::new(&mut c[0]).speed(0.1));
            ui.label("z");
            ui.add(egui::DragValue::new(&mut c[1]).speed(0.1));
        });
        ui.horizontal(|ui| {
            ui.label("size x");
            ui.add(
                egui::DragValue::new(&mut size[0])
                    .speed(0.1)
                    .range(0.2..=1000.0),
            );
            ui.label("z");
            ui.add(
                egui::DragValue::new(&mut size[1])
                    .speed(0.1)
                    .range(0.2..=1000.0),
            );
        });
        lo[0] = c[0] - size[0] / 2.0;
        hi[0] = c[0] + size[0] / 2.0;
        lo[2] = c[1] - size[1] / 2.0;
        hi[2] = c[1] + size[1] / 2.0;
        next.min = Some(lo);
        next.max = Some(hi);
    }
    if next != z {
        edits.write(DocumentEdit(Edit::SetZone(next)));
    }
    if ui.button("Delete zone").clicked() {
        edits.write(DocumentEdit(Edit::DeleteZone {
            zone: z.name.clone(),
        }));
        view.selected_zone = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_drag_makes_a_valid_zone_with_a_fresh_name_and_a_click_makes_none() {
        let doc = Document(driveway_core::document::Document::with_meshes(
            driveway_core::scene::Layout::default(),
            driveway_core::scene::MeshCache::new(),
        ));
        let z = zone_from_drag(&doc, Vec3::new(4.0, 0.0, 6.0), Vec3::new(1.0, 0.0, 2.0)).unwrap();
        assert_eq!(z.min, Some([1.0, -0.5, 2.0]));
        assert_eq!(z.max, Some([4.0, 3.0, 6.0]));
        assert!(z.check(|_| true).is_ok());
        assert!(zone_from_drag(&doc, Vec3::ZERO, Vec3::new(0.1, 0.0, 3.0)).is_none());
    }
}
