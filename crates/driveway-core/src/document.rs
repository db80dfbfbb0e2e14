//! The document model of editing: the layout being edited, every edit a planner (or a test)
//! can make, and the undo history. Pure data; the ECS layer wraps edits in messages.

use crate::error::Result;
use crate::scene::{Layout, LayoutObject, LayoutVehicle, MeshCache, ObjMesh, Role};
use crate::vehicle::VehicleClass;
use crate::voxel::Resolution;
use glam::DVec3;
use std::path::Path;
use std::sync::Arc;

/// The layout being edited, with its undo history.
#[derive(Debug, Clone)]
pub struct Document {
    pub layout: Layout,
    pub meshes: Arc<MeshCache>,
    pub undo: Vec<Layout>,
    pub redo: Vec<Layout>,
    /// Changed since the last save.
    pub modified: bool,
}

/// Every change a user (or a test) can make; a drag sends `Move` as it goes.
#[derive(Debug, Clone, PartialEq)]
pub enum Edit {
    Move {
        object: String,
        position: [f64; 3],
        rotation_y_deg: f64,
    },
    Delete {
        object: String,
    },
    Duplicate {
        object: String,
        new_name: String,
        offset: [f64; 3],
    },
    /// Replace one vehicle's definition (parameters, home).
    SetVehicle(LayoutVehicle),
    /// Move a station (its pick-up point moves with it).
    MoveStation {
        station: String,
        position: [f64; 3],
    },
    /// Add a traffic zone, or replace the one of the same name; refused when it is not a
    /// valid zone (see [`Zone::check`](crate::zone::Zone::check)).
    SetZone(crate::zone::Zone),
    DeleteZone {
        zone: String,
    },
    /// How an object reads its mesh: the file's up axis and unit (an import that came in
    /// Z-up or in millimetres is set right here, any object, fixed ones too).
    SetMeshFrame {
        object: String,
        up: crate::scene::MeshUp,
        unit: crate::scene::MeshUnit,
    },
    /// The planning grid: not part of the layout, so the document leaves it to the planner.
    SetResolution(Resolution),
    Undo,
    Redo,
}

/// A route the user asked for: recomputed whenever a new surface arrives.
#[derive(Debug, Clone, PartialEq)]
pub struct RouteRequest {
    pub vehicle: String,
    pub from: DVec3,
    pub to: DVec3,
}

impl Document {
    /// Opens a layout, loading its meshes.
    pub fn new(layout: Layout) -> Result<Document> {
        let mut meshes = MeshCache::new();
        layout.load_meshes(&mut meshes)?;
        Ok(Document::with_meshes(layout, meshes))
    }

    pub fn with_meshes(layout: Layout, meshes: MeshCache) -> Document {
        Document {
            layout,
            meshes: Arc::new(meshes),
            undo: Vec::new(),
            redo: Vec::new(),
            modified: false,
        }
    }

    pub fn object(&self, name: &str) -> Option<&LayoutObject> {
        self.layout.objects.iter().find(|o| o.name == name)
    }

    /// The class of a layout vehicle by name.
    pub fn vehicle_class(&self, name: &str) -> Option<VehicleClass> {
        self.layout
            .vehicles
            .iter()
            .find(|v| v.name == name)
            .map(|v| self.layout.class_of(v))
    }

    /// Applies an edit to the layout and its history; false when nothing changed (it names
    /// nothing that exists, there is nothing to undo, or it is not a layout edit).
    /// `continues_drag`: the previous edit came moments ago, so another move of the object
    /// moved last joins its undo step (a drag undoes as one step).
    pub fn apply(&mut self, edit: &Edit, continues_drag: bool) -> bool {
        let before = self.layout.clone();
        let changed = match edit {
            Edit::Undo => match self.undo.pop() {
                Some(prev) => {
                    self.redo.push(before);
                    self.layout = prev;
                    true
                }
                None => false,
            },
            Edit::Redo => match self.redo.pop() {
                Some(next) => {
                    self.undo.push(before);
                    self.layout = next;
                    true
                }
                None => false,
            },
            other => {
                let ok = apply(&mut self.layout, other);
                if ok {
                    let merge = continues_drag
                        && matches!(other, Edit::Move { object, .. } if self.last_moved(object));
                    if !merge {
                        self.undo.push(before);
                    }
                    self.redo.clear();
                }
                ok
            }
        };
        self.modified |= changed;
        changed
    }

    /// Adds an imported mesh as a new machine at the origin, named after its file (made
    /// unique), as one undo step. Returns the new object's name.
    pub fn import(&mut self, path: &Path, mesh: ObjMesh) -> String {
        let before = self.layout.clone();
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned());
        let mut name = stem.unwrap_or_else(|| "imported".into());
        while self.object(&name).is_some() {
            name.push('_');
        }
        let abs = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        let mut meshes = (*self.meshes).clone();
        meshes.insert(abs.clone(), Arc::new(mesh));
        self.meshes = Arc::new(meshes);
        self.layout.objects.push(LayoutObject {
            name: name.clone(),
            mesh: abs,
            role: Role::Machine,
            position: [0.0, 0.0, 0.0],
            rotation_y_deg: 0.0,
            up: Default::default(),
            unit: Default::default(),
        });
        self.undo.push(before);
        self.redo.clear();
        self.modified = true;
        name
    }

    /// Whether the previous undo step differs from the current layout only in `object`'s place.
    fn last_moved(&self, object: &str) -> bool {
        let Some(prev) = self.undo.last() else {
            return false;
        };
        prev.objects.len() == self.layout.objects.len()
            && prev
                .objects
                .iter()
                .zip(&self.layout.objects)
                .all(|(a, b)| a.name == b.name && (a == b || a.name == object))
            && prev.vehicles == self.layout.vehicles
            && prev.zones == self.layout.zones
    }
}

/// Applies one layout edit; false when it names nothing that exists (or is no layout edit).
pub fn apply(layout: &mut Layout, edit: &Edit) -> bool {
    match edit {
        Edit::Move {
            object,
            position,
            rotation_y_deg,
        } => match layout.objects.iter_mut().find(|o| &o.name == object) {
            Some(o) if o.role.is_movable() => {
                o.position = *position;
                o.rotation_y_deg = rotation_y_deg.rem_euclid(360.0);
                true
            }
            _ => false,
        },
        Edit::Delete { object } => {
            let n = layout.objects.len();
            layout
                .objects
                .retain(|o| &o.name != object || !o.role.is_movable());
            layout.objects.len() != n
        }
        Edit::Duplicate {
            object,
            new_name,
            offset,
        } => {
            let Some(o) = layout.objects.iter().find(|o| &o.name == object).cloned() else {
                return false;
            };
            if layout.objects.iter().any(|o| &o.name == new_name) {
                return false;
            }
            let mut copy = o;
            copy.name = new_name.clone();
            for (p, d) in copy.position.iter_mut().zip(offset) {
                *p += d;
            }
            layout.objects.push(copy);
            true
        }
        Edit::SetVehicle(v) => match layout.vehicles.iter_mut().find(|x| x.name == v.name) {
            Some(x) => {
                *x = v.clone();
                true
            }
            None => false,
        },
        Edit::MoveStation { station, position } => {
            match layout.stations.iter_mut().find(|s| &s.name == station) {
                Some(s) => {
                    if let Some(p) = &mut s.pickup {
                        for i in 0..3 {
                            p[i] += position[i] - s.position[i];
                        }
                    }
                    s.position = *position;
                    true
                }
                None => false,
            }
        }
        Edit::SetZone(z) => {
            let known = |n: &str| {
                layout
                    .vehicles
                    .iter()
                    .any(|v| v.name == n || v.class.name() == n)
            };
            if z.name.is_empty() || z.check(known).is_err() {
                return false;
            }
            match layout.zones.iter_mut().find(|x| x.name == z.name) {
                Some(x) if x == z => false,
                Some(x) => {
                    *x = z.clone();
                    true
                }
                None => {
                    layout.zones.push(z.clone());
                    true
                }
            }
        }
        Edit::DeleteZone { zone } => {
            let n = layout.zones.len();
            layout.zones.retain(|z| &z.name != zone);
            layout.zones.len() != n
        }
        Edit::SetMeshFrame { object, up, unit } => {
            match layout.objects.iter_mut().find(|o| &o.name == object) {
                Some(o) if (o.up, o.unit) != (*up, *unit) => {
                    o.up = *up;
                    o.unit = *unit;
                    true
                }
                _ => false,
            }
        }
        Edit::SetResolution(_) | Edit::Undo | Edit::Redo => false,
    }
}

/// A zone name not yet in the layout: `base`, `base_2`, `base_3`, ...
pub fn free_zone_name(layout: &Layout, base: &str) -> String {
    let taken = |n: &str| layout.zones.iter().any(|z| z.name == n);
    if !taken(base) {
        return base.to_string();
    }
    (2..)
        .map(|i| format!("{base}_{i}"))
        .find(|n| !taken(n))
        .expect("a free name")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn object(name: &str, role: Role) -> LayoutObject {
        LayoutObject {
            name: name.into(),
            mesh: "m.obj".into(),
            role,
            position: [1.0, 0.0, 1.0],
            rotation_y_deg: 0.0,
            up: Default::default(),
            unit: Default::default(),
        }
    }

    fn doc() -> Document {
        let layout = Layout {
            objects: vec![object("hall", Role::Static), object("truck", Role::Truck)],
            ..Default::default()
        };
        Document::with_meshes(layout, MeshCache::new())
    }

    fn moved(to: [f64; 3]) -> Edit {
        Edit::Move {
            object: "truck".into(),
            position: to,
            rotation_y_deg: 370.0,
        }
    }

    #[test]
    fn zones_are_added_changed_deleted_and_undone_and_bad_ones_refused() {
        let mut d = doc();
        let zone = |name: &str, limit: Option<f64>| crate::zone::Zone {
            name: name.into(),
            min: Some([0.0, -1.0, 0.0]),
            max: Some([4.0, 3.0, 2.0]),
            polygon: None,
            y: None,
            direction: Some([1.0, 0.0]),
            speed_limit: limit,
            forbidden: false,
            vehicles: Vec::new(),
        };
        assert!(d.apply(&Edit::SetZone(zone("aisle", None)), false));
        assert!(d.apply(&Edit::SetZone(zone("aisle", Some(1.0))), false));
        assert_eq!(d.layout.zones.len(), 1);
        assert_eq!(d.layout.zones[0].speed_limit, Some(1.0));
        // Unchanged, invalid or unknown: nothing happens, no undo step.
        let steps = d.undo.len();
        assert!(!d.apply(&Edit::SetZone(zone("aisle", Some(1.0))), false));
        assert!(!d.apply(&Edit::SetZone(zone("bad", Some(-2.0))), false));
        let mut stranger = zone("z", None);
        stranger.vehicles = vec!["nobody".into()];
        assert!(!d.apply(&Edit::SetZone(stranger), false));
        assert!(!d.apply(
            &Edit::DeleteZone {
                zone: "none".into()
            },
            false
        ));
        assert_eq!(d.undo.len(), steps);
        assert_eq!(free_zone_name(&d.layout, "aisle"), "aisle_2");
        assert!(d.apply(
            &Edit::DeleteZone {
                zone: "aisle".into()
            },
            false
        ));
        assert!(d.layout.zones.is_empty());
        assert!(d.apply(&Edit::Undo, false));
        assert_eq!(d.layout.zones[0].speed_limit, Some(1.0));
        assert!(d.apply(&Edit::Undo, false));
        assert_eq!(d.layout.zones[0].speed_limit, None);
    }

    #[test]
    fn edits_change_only_what_they_name_and_may_change() {
        let mut d = doc();
        assert!(d.apply(&moved([5.0, 0.0, 2.0]), false));
        let t = d.object("truck").unwrap();
        assert_eq!((t.position, t.rotation_y_deg), ([5.0, 0.0, 2.0], 10.0));
        // Fixed geometry and missing objects are refused, and leave no undo step.
        let fixed = Edit::Move {
            object: "hall".into(),
            position: [9.0, 0.0, 9.0],
            rotation_y_deg: 0.0,
        };
        assert!(!d.apply(&fixed, false));
        assert!(!d.apply(
            &Edit::Delete {
                object: "hall".into()
            },
            false
        ));
        assert!(!d.apply(
            &Edit::Delete {
                object: "ghost".into()
            },
            false
        ));
        assert_eq!(d.undo.len(), 1);
        // A duplicate needs a free name and is offset from its original.
        let dup = |name: &str| Edit::Duplicate {
            object: "truck".into(),
            new_name: name.into(),
            offset: [2.0, 0.0, 2.0],
        };
        assert!(!d.apply(&dup("hall"), false));
        assert!(d.apply(&dup("truck_2"), false));
        assert_eq!(d.object("truck_2").unwrap().position, [7.0, 0.0, 4.0]);
        assert!(d.modified);
        // The grid is not the document's: nothing changes.
        assert!(!d.apply(&Edit::SetResolution(Resolution::Cell(0.2)), false));
    }

    #[test]
    fn undo_and_redo_walk_the_history_and_a_drag_is_one_step() {
        let mut d = doc();
        let start = d.layout.clone();
        // A drag: many moves, each continuing the one before.
        assert!(d.apply(&moved([2.0, 0.0, 1.0]), false));
        for x in 3..8 {
            assert!(d.apply(&moved([x as f64, 0.0, 1.0]), true));
        }
        assert_eq!(d.undo.len(), 1);
        let dragged = d.layout.clone();
        assert!(d.apply(&Edit::Undo, false));
        assert_eq!(d.layout, start);
        assert!(!d.apply(&Edit::Undo, false));
        assert!(d.apply(&Edit::Redo, false));
        assert_eq!(d.layout, dragged);
        assert!(!d.apply(&Edit::Redo, false));
        // A new edit after an undo drops the redo history.
        assert!(d.apply(&Edit::Undo, false));
        assert!(d.apply(
            &Edit::Delete {
                object: "truck".into()
            },
            false
        ));
        assert!(d.redo.is_empty());
        assert!(d.object("truck").is_none());
    }

    #[test]
    fn a_moved_station_takes_its_pickup_point_along() {
        let text = r#"
            [[station]]
            name = "press"
            kind = "machine"
            position = [1.0, 0.0, 1.0]
            pickup = [2.0, 0.0, 1.5]
            process = { dist = "fixed", value = 10.0 }
        "#;
        let layout: Layout = toml::from_str(text).unwrap();
        let mut d = Document::with_meshes(layout, MeshCache::new());
        let edit = Edit::MoveStation {
            station: "press".into(),
            position: [4.0, 1.0, 0.0],
        };
        assert!(d.apply(&edit, false));
        let s = &d.layout.stations[0];
        assert_eq!(s.position, [4.0, 1.0, 0.0]);
        assert_eq!(s.pickup, Some([5.0, 1.0, 0.5]));
    }

    #[test]
    fn an_import_is_a_new_machine_with_a_unique_name() {
        let mut d = doc();
        let mesh = ObjMesh::parse(
            b"o box\nv 0 0 0\nv 1 0 0\nv 1 0 1\nf 1 2 3\n",
            Path::new("truck.obj"),
        )
        .unwrap();
        let name = d.import(Path::new("/nonexistent/truck.obj"), mesh);
        assert_eq!(name, "truck_");
        let o = d.object(&name).unwrap();
        assert_eq!(o.role, Role::Machine);
        assert!(d.meshes.get(&o.mesh).is_some());
        assert!(d.apply(&Edit::Undo, false));
        assert!(d.object(&name).is_none());
    }
}
