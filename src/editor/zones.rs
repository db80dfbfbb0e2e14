//! Traffic zones in the editor: drawn by dragging a rectangle on a floor (with the zone tool
//! on), moved by dragging inside one, edited and deleted in the Zones section; every change
//! is an undoable edit.

use super::*;
use crate::ecs::{Document, DocumentEdit, Edit};
use bevy::picking::pointer::PointerButton;
use bevy_egui::egui;
use driveway_core::zone::Zone;

/// The zone being drawn, or moved when the drag started inside `moving`: the floor point
/// the drag started at and where the pointer is.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ZoneDraft {
    pub(crate) from: Vec3,
    pub(crate) to: Vec3,
    pub(crate) moving: Option<Zone>,
}

impl ZoneDraft {
    /// The moved zone where the pointer is now, its offset rounded to 0.1 m (0.5 m when
    /// snapping) so the saved numbers stay short.
    pub(crate) fn moved(&self, snap: bool) -> Option<Zone> {
        let step = if snap { 0.5 } else { 0.1 };
        let r = |v: f32| ((v as f64) / step).round() * step;
        let d = self.to - self.from;
        Some(self.moving.as_ref()?.shifted(r(d.x), r(d.z)))
    }
}

/// The zone a drag starting at floor point `p` grabs: the selected one if it holds `p`,
/// else the smallest that does (a zone inside another is reachable).
pub(super) fn zone_at(doc: &Document, selected: Option<&str>, p: Vec3) -> Option<Zone> {
    // The hit lies on the floor's top; a zone starting at that height still holds it.
    let q = p.as_dvec3() + glam::DVec3::Y * 0.05;
    let holding = doc.layout.zones.iter().filter(|z| z.contains(q));
    let area = |z: &Zone| match (z.min, z.max, &z.polygon) {
        (Some(lo), Some(hi), _) => (hi[0] - lo[0]) * (hi[2] - lo[2]),
        (_, _, Some(poly)) => {
            let n = poly.len();
            (0..n)
                .map(|i| poly[i][0] * poly[(i + 1) % n][1] - poly[(i + 1) % n][0] * poly[i][1])
                .sum::<f64>()
                .abs()
                / 2.0
        }
        _ => f64::INFINITY,
    };
    let mut all: Vec<&Zone> = holding.collect();
    if let Some(z) = all.iter().find(|z| Some(z.name.as_str()) == selected) {
        return Some((*z).clone());
    }
    all.sort_by(|a, b| area(a).total_cmp(&area(b)));
    all.first().map(|z| (*z).clone())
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

pub(super) fn start_zone(ev: &Pointer<DragStart>, view: &mut View, doc: &Document) -> bool {
    if !view.zone_tool || ev.button != PointerButton::Primary {
        return false;
    }
    if let Some(p) = ev.hit.position {
        let moving = zone_at(doc, view.selected_zone.as_deref(), p);
        if let Some(z) = &moving {
            view.selected_zone = Some(z.name.clone());
        }
        view.zone_draft = Some(ZoneDraft {
            from: p,
            to: p,
            moving,
        });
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

/// The drag ended: the drawn box becomes a zone, or the grabbed zone lands where it was
/// dragged (one undo step either way), selected in the inspector.
pub(super) fn end_zone(view: &mut View, doc: &Document, edits: &mut MessageWriter<DocumentEdit>) {
    let Some(d) = view.zone_draft.take() else {
        return;
    };
    if d.moving.is_some() {
        if let Some(z) = d.moved(view.snap).filter(|z| Some(z) != d.moving.as_ref()) {
            edits.write(DocumentEdit(Edit::SetZone(z)));
        }
        return;
    }
    if let Some(z) = zone_from_drag(doc, d.from, d.to) {
        view.selected_zone = Some(z.name.clone());
        edits.write(DocumentEdit(Edit::SetZone(z)));
    }
}

pub(super) fn draw_draft(view: Res<View>, mut gizmos: Gizmos) {
    let Some(d) = &view.zone_draft else { return };
    if let Some(z) = d.moved(view.snap) {
        // The zone where it will land, outlined at the grabbed floor.
        let y = d.from.y + 0.05;
        let c = Color::srgb(1.0, 1.0, 1.0);
        let ring: Vec<Vec3> = match (z.min, z.max, &z.polygon) {
            (Some(lo), Some(hi), _) => [
                [lo[0], lo[2]],
                [hi[0], lo[2]],
                [hi[0], hi[2]],
                [lo[0], hi[2]],
            ]
            .to_vec(),
            (_, _, Some(poly)) => poly.clone(),
            _ => Vec::new(),
        }
        .iter()
        .map(|c| Vec3::new(c[0] as f32, y, c[1] as f32))
        .collect();
        gizmos.linestrip(ring.iter().chain(ring.first()).copied(), c);
        return;
    }
    {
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

    #[test]
    fn a_drag_inside_a_zone_grabs_the_innermost_or_the_selected_one_and_moves_it() {
        let mut layout = driveway_core::scene::Layout::default();
        let hall = zone_from_drag(
            &Document(driveway_core::document::Document::with_meshes(
                layout.clone(),
                driveway_core::scene::MeshCache::new(),
            )),
            Vec3::new(0.0, 4.0, 0.0),
            Vec3::new(20.0, 4.0, 10.0),
        )
        .unwrap();
        let aisle = Zone {
            name: "aisle".into(),
            polygon: Some(vec![[2.0, 2.0], [6.0, 2.0], [6.0, 4.0], [2.0, 4.0]]),
            y: Some([4.0, 7.0]),
            min: None,
            max: None,
            ..hall.clone()
        };
        layout.zones = vec![hall.clone(), aisle.clone()];
        let doc = Document(driveway_core::document::Document::with_meshes(
            layout,
            driveway_core::scene::MeshCache::new(),
        ));
        let p = Vec3::new(3.0, 4.0, 3.0);
        assert_eq!(zone_at(&doc, None, p).unwrap().name, "aisle");
        assert_eq!(zone_at(&doc, Some(&hall.name), p).unwrap().name, hall.name);
        assert_eq!(
            zone_at(&doc, None, Vec3::new(15.0, 4.0, 8.0)).unwrap().name,
            hall.name
        );
        assert!(
            zone_at(&doc, None, Vec3::new(3.0, 0.0, 3.0)).is_none(),
            "another floor"
        );
        let draft = ZoneDraft {
            from: p,
            to: p + Vec3::new(2.04, 0.3, -1.26),
            moving: zone_at(&doc, None, p),
        };
        let moved = draft.moved(false).unwrap();
        assert_eq!(moved.polygon.as_ref().unwrap()[0], [4.0, 0.7]);
        assert_eq!(moved.y, aisle.y, "a move stays on its floor");
        assert!(moved.contains(glam::DVec3::new(5.0, 5.0, 2.0)));
        assert!(!moved.contains(glam::DVec3::new(2.5, 5.0, 3.5)));
        assert_eq!(draft.moved(true).unwrap().polygon.unwrap()[0], [4.0, 0.5]);
        assert!(moved.check(|_| true).is_ok());
    }
}
