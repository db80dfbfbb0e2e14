//! The layout on screen: one entity per object (static geometry in height bands), vehicle
//! home and station markers, the green rectangle frames, the red routes and the view cut.

use super::*;
use crate::ecs::{Document, Planning, Routes};
use bevy::asset::RenderAssetUsages;
use bevy::ecs::system::SystemParam;
use bevy::mesh::{Indices, PrimitiveTopology};
use bevy::prelude::*;
use driveway_core::scene::{LayoutObject, ObjMesh, Role};
use glam::DVec3;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

/// The layout's objects, markers, rectangle frames and routes on screen.
pub(super) struct SceneViewPlugin;

impl Plugin for SceneViewPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(
            Update,
            (
                sync_objects,
                sync_home_markers,
                sync_station_markers,
                rebuild_overlays.after(crate::ecs::PlanningSet),
                apply_cut,
                draw_paths,
                draw_zones,
            ),
        );
    }
}

/// One object of the layout on screen (static geometry is cut into height bands so floors
/// above the cut can be hidden).
#[derive(Component)]
pub(super) struct ObjectView {
    pub(super) name: String,
    pub(super) band_min: f32,
    /// How its mesh was read: a change of up axis or unit makes it anew.
    pub(super) frame: driveway_core::scene::MeshFrame,
}

#[derive(Component)]
pub(super) struct RectOverlay {
    pub(super) vehicle: String,
}

/// Draggable marker of a vehicle's home.
#[derive(Component)]
pub(super) struct HomeMarker {
    pub(super) vehicle: String,
}

/// Draggable marker of a material-flow station.
#[derive(Component)]
pub(super) struct StationMarker {
    pub(super) station: String,
}

pub(super) fn role_color(role: Role) -> Color {
    match role {
        Role::Static | Role::Floor => Color::srgb(0.72, 0.72, 0.70),
        Role::Wall => Color::srgb(0.60, 0.62, 0.66),
        Role::Machine => Color::srgb(0.20, 0.42, 0.80),
        Role::Truck => Color::srgb(0.85, 0.55, 0.15),
        Role::Conveyor => Color::srgb(0.25, 0.25, 0.28),
        Role::Shelf => Color::srgb(0.85, 0.35, 0.20),
        Role::Robot => Color::srgb(0.95, 0.75, 0.10),
        Role::Pallet => Color::srgb(0.65, 0.50, 0.30),
    }
}

/// A flat-shaded Bevy mesh from triangles (local coordinates of the OBJ).
pub(super) fn bevy_mesh(tris: &[[Vec3; 3]]) -> Mesh {
    let mut pos = Vec::with_capacity(tris.len() * 3);
    let mut nrm = Vec::with_capacity(tris.len() * 3);
    for t in tris {
        let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
        for p in t {
            pos.push(p.to_array());
            nrm.push(n.to_array());
        }
    }
    let idx: Vec<u32> = (0..pos.len() as u32).collect();
    Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::default(),
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, pos)
    .with_inserted_attribute(Mesh::ATTRIBUTE_NORMAL, nrm)
    .with_inserted_indices(Indices::U32(idx))
}

pub(super) fn object_transform(o: &LayoutObject) -> Transform {
    Transform::from_translation(DVec3::from(o.position).as_vec3()).with_rotation(
        Quat::from_rotation_y((o.rotation_y_deg as f32).to_radians()),
    )
}

pub(super) type MeshKey = (PathBuf, i32, driveway_core::scene::MeshFrame);

#[derive(Clone)]
pub(super) enum RoleMaterial {
    Lit(Handle<StandardMaterial>),
    Flat(Handle<flat::FlatMaterial>),
}

/// Meshes and materials of the layout's objects, made once and shared.
#[derive(SystemParam)]
pub(super) struct ObjectAssets<'w, 's> {
    meshes: ResMut<'w, Assets<Mesh>>,
    materials: ResMut<'w, Assets<StandardMaterial>>,
    flat_materials: ResMut<'w, Assets<flat::FlatMaterial>>,
    flat: Option<Res<'w, FlatShading>>,
    cache: Local<'s, HashMap<MeshKey, Handle<Mesh>>>,
    by_role: Local<'s, HashMap<Role, RoleMaterial>>,
}

impl ObjectAssets<'_, '_> {
    /// The material of a role: flat on a software renderer, PBR otherwise.
    fn material(&mut self, role: Role) -> RoleMaterial {
        if let Some(m) = self.by_role.get(&role) {
            return m.clone();
        }
        let m = if self.flat.is_some() {
            RoleMaterial::Flat(self.flat_materials.add(flat::FlatMaterial {
                color: role_color(role).to_linear(),
                sun: SUN.normalize().extend(0.0),
            }))
        } else {
            RoleMaterial::Lit(self.materials.add(StandardMaterial {
                base_color: role_color(role),
                perceptual_roughness: 0.8,
                ..default()
            }))
        };
        self.by_role.insert(role, m.clone());
        m
    }
}

/// Keeps one entity per object (per height band for static geometry) in step with the
/// document: spawns new ones, moves moved ones, removes deleted ones.
pub(super) fn sync_objects(
    mut commands: Commands,
    doc: Res<Document>,
    mut assets: ObjectAssets,
    mut views: Query<(Entity, &ObjectView, &mut Transform)>,
) {
    if !doc.is_changed() {
        return;
    }
    let dir = doc.layout.base_dir();
    let mut present: HashMap<String, Vec<Entity>> = HashMap::new();
    for (e, v, _) in &views {
        present.entry(v.name.clone()).or_default().push(e);
    }
    let frames: HashMap<String, driveway_core::scene::MeshFrame> = views
        .iter()
        .map(|(_, v, _)| (v.name.clone(), v.frame))
        .collect();
    present.retain(|name, ents| {
        let keep = doc
            .object(name)
            .is_some_and(|o| frames.get(name) == Some(&o.frame()));
        if !keep {
            for e in ents.iter() {
                commands.entity(*e).despawn();
            }
        }
        keep
    });
    for (_, v, mut tf) in &mut views {
        if let Some(o) = doc.object(&v.name) {
            let t = object_transform(o);
            if *tf != t {
                *tf = t;
            }
        }
    }
    for o in &doc.layout.objects {
        if present.contains_key(&o.name) {
            continue;
        }
        let Some(mesh) = doc.meshes.get(&dir.join(&o.mesh)).cloned() else {
            continue;
        };
        let material = assets.material(o.role);
        for (band, handle) in bands(&mesh, o, &dir, &mut assets.cache, &mut assets.meshes) {
            let mut entity = commands.spawn((
                Mesh3d(handle),
                object_transform(o),
                ObjectView {
                    name: o.name.clone(),
                    band_min: band,
                    frame: o.frame(),
                },
            ));
            match &material {
                RoleMaterial::Lit(m) => entity.insert(MeshMaterial3d(m.clone())),
                RoleMaterial::Flat(m) => entity.insert(MeshMaterial3d(m.clone())),
            };
            // Every object takes drags: movable ones move, and with the zone tool on a drag
            // on any floor draws a zone.
            entity
                .observe(start_drag)
                .observe(drag_object)
                .observe(end_drag);
            if o.role.is_movable() {
                entity.observe(hold_drag).observe(release_drag);
            }
            entity.observe(click_object);
        }
    }
}

/// A marker's shape and colour, made on first use.
fn marker_assets(
    slot: &mut Option<(Handle<Mesh>, Handle<StandardMaterial>)>,
    meshes: &mut Assets<Mesh>,
    materials: &mut Assets<StandardMaterial>,
    mesh: impl Into<Mesh>,
    color: Color,
) -> (Handle<Mesh>, Handle<StandardMaterial>) {
    slot.get_or_insert_with(|| {
        (
            meshes.add(mesh),
            materials.add(StandardMaterial {
                base_color: color,
                unlit: true,
                ..default()
            }),
        )
    })
    .clone()
}

/// Keeps one marker per named point in step with `points`: moves the ones whose point
/// moved, removes those whose point is gone, and `spawn`s the missing.
fn sync_markers<C: Component>(
    commands: &mut Commands,
    markers: &mut Query<(Entity, &C, &mut Transform)>,
    name_of: impl Fn(&C) -> &str,
    points: &[(String, Vec3)],
    mut spawn: impl FnMut(&mut Commands, &str, Vec3),
) {
    let mut have: Vec<&str> = Vec::new();
    for (e, m, mut tf) in markers.iter_mut() {
        match points.iter().find(|(n, _)| n == name_of(m)) {
            Some((name, p)) => {
                if tf.translation != *p {
                    tf.translation = *p;
                }
                have.push(name);
            }
            None => commands.entity(e).despawn(),
        }
    }
    for (name, p) in points {
        if !have.contains(&name.as_str()) {
            spawn(commands, name, *p);
        }
    }
}

/// One draggable green disc per vehicle home.
pub(super) fn sync_home_markers(
    mut commands: Commands,
    doc: Res<Document>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    mut homes: Query<(Entity, &HomeMarker, &mut Transform)>,
    mut shape: Local<Option<(Handle<Mesh>, Handle<StandardMaterial>)>>,
) {
    if !doc.is_changed() {
        return;
    }
    let (mesh, mat) = marker_assets(
        &mut shape,
        &mut meshes,
        &mut materials,
        Cylinder::new(0.35, 0.1),
        Color::srgb(0.1, 0.8, 0.3),
    );
    let points: Vec<(String, Vec3)> = doc
        .layout
        .vehicles
        .iter()
        .filter_map(|v| {
            Some((
                v.name.clone(),
                DVec3::from(v.home?).as_vec3() + Vec3::Y * 0.05,
            ))
        })
        .collect();
    sync_markers(
        &mut commands,
        &mut homes,
        |h| &h.vehicle,
        &points,
        |commands, name, p| {
            commands
                .spawn((
                    Mesh3d(mesh.clone()),
                    MeshMaterial3d(mat.clone()),
                    Transform::from_translation(p),
                    HomeMarker {
                        vehicle: name.to_string(),
                    },
                ))
                .observe(drag_home)
                .observe(hold_drag)
                .observe(release_drag);
        },
    );
}

/// One draggable purple box per station, at its drop-off point.
pub(super) fn sync_station_markers(
    mut commands: Commands,
    doc: Res<Document>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    mut stations: Query<(Entity, &StationMarker, &mut Transform)>,
    mut shape: Local<Option<(Handle<Mesh>, Handle<StandardMaterial>)>>,
) {
    if !doc.is_changed() {
        return;
    }
    let (mesh, mat) = marker_assets(
        &mut shape,
        &mut meshes,
        &mut materials,
        Cuboid::new(0.5, 0.5, 0.5),
        Color::srgb(0.6, 0.2, 0.9),
    );
    let points: Vec<(String, Vec3)> = doc
        .layout
        .stations
        .iter()
        .map(|s| {
            (
                s.name.clone(),
                DVec3::from(s.position).as_vec3() + Vec3::Y * 0.25,
            )
        })
        .collect();
    sync_markers(
        &mut commands,
        &mut stations,
        |m| &m.station,
        &points,
        |commands, name, p| {
            commands
                .spawn((
                    Mesh3d(mesh.clone()),
                    MeshMaterial3d(mat.clone()),
                    Transform::from_translation(p),
                    StationMarker {
                        station: name.to_string(),
                    },
                ))
                .observe(drag_station)
                .observe(hold_drag)
                .observe(release_drag);
        },
    );
}

/// Mesh handles for an object: one for movable objects, one per 0.5 m height band (by
/// triangle centre, in world height) for static geometry.
pub(super) fn bands(
    mesh: &Arc<ObjMesh>,
    o: &LayoutObject,
    dir: &std::path::Path,
    cache: &mut HashMap<MeshKey, Handle<Mesh>>,
    meshes: &mut Assets<Mesh>,
) -> Vec<(f32, Handle<Mesh>)> {
    let path = dir.join(&o.mesh);
    let frame = o.frame();
    let all: Vec<[Vec3; 3]> = mesh
        .objects
        .iter()
        .flat_map(|(_, t)| t.iter().map(|t| t.map(|p| frame.apply_f32(p))))
        .collect();
    if o.role.is_movable() {
        let h = cache
            .entry((path, i32::MIN, frame))
            .or_insert_with(|| meshes.add(bevy_mesh(&all)))
            .clone();
        return vec![(o.position[1] as f32, h)];
    }
    let lift = o.position[1] as f32;
    let mut by_band: HashMap<i32, Vec<[Vec3; 3]>> = HashMap::new();
    for t in all {
        let y = (t[0].y.min(t[1].y).min(t[2].y) + lift + 0.01) / 0.5;
        by_band.entry(y.floor() as i32).or_default().push(t);
    }
    let mut out: Vec<(f32, Handle<Mesh>)> = by_band
        .into_iter()
        .map(|(b, tris)| {
            let h = cache
                .entry((path.clone(), b, frame))
                .or_insert_with(|| meshes.add(bevy_mesh(&tris)))
                .clone();
            (b as f32 * 0.5, h)
        })
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

const RECT_GREEN: Color = Color::srgb(0.05, 0.85, 0.15);

/// One vehicle's rectangle frames as a retained gizmo, shown as the panel's toggle says.
fn spawn_rect_overlay(
    commands: &mut Commands,
    view: &mut View,
    gizmos: &mut Assets<GizmoAsset>,
    name: &str,
    asset: GizmoAsset,
) {
    let first = view.show_rects.is_empty();
    let shown = *view.show_rects.entry(name.to_string()).or_insert(first);
    commands.spawn((
        Gizmo {
            handle: gizmos.add(asset),
            line_config: GizmoLineConfig {
                width: 1.5,
                ..default()
            },
            ..default()
        },
        if shown {
            Visibility::Visible
        } else {
            Visibility::Hidden
        },
        RectOverlay {
            vehicle: name.to_string(),
        },
    ));
}

/// Rebuilds the retained rectangle frames when a new plan arrives (not every frame), or a
/// drag's local update.
pub(super) fn rebuild_overlays(
    mut commands: Commands,
    planning: Res<Planning>,
    drag: Res<crate::ecs::DragPreview>,
    mut view: ResMut<View>,
    mut gizmos: ResMut<Assets<GizmoAsset>>,
    old: Query<Entity, With<RectOverlay>>,
) {
    let Some(result) = planning.result.as_ref() else {
        return;
    };
    // A drag's local update of a newer layout goes first.
    if let Some(p) = drag
        .latest
        .as_ref()
        .filter(|p| p.generation > result.generation)
    {
        if view.drawn_generation != Some(p.generation) {
            view.drawn_generation = Some(p.generation);
            for e in &old {
                commands.entity(e).despawn();
            }
            for (name, outlines) in &p.rects {
                let mut asset = GizmoAsset::new();
                for o in outlines {
                    let q = o.map(|v| v.as_vec3());
                    asset.linestrip([q[0], q[1], q[2], q[3], q[0]], RECT_GREEN);
                }
                spawn_rect_overlay(&mut commands, &mut view, &mut gizmos, name, asset);
            }
        }
        return;
    }
    if view.drawn_generation == Some(result.generation) {
        return;
    }
    view.drawn_generation = Some(result.generation);
    for e in &old {
        commands.entity(e).despawn();
    }
    let Some(planned) = result.planned.as_ref() else {
        return;
    };
    let mut levels = Vec::new();
    for c in &planned.classes {
        let Ok(p) = &c.plan else { continue };
        let vox = planned.voxels_for(&c.request.class);
        if levels.is_empty() {
            levels = driveway_core::surface::levels(vox, &p.surface);
        }
        let mut asset = GizmoAsset::new();
        for r in &p.rects.rects {
            let pts = r
                .outline(vox.cell)
                .map(|q| vox.to_world(q + Vec3::Y * 0.03).as_vec3());
            asset.linestrip([pts[0], pts[1], pts[2], pts[3], pts[0]], RECT_GREEN);
        }
        spawn_rect_overlay(
            &mut commands,
            &mut view,
            &mut gizmos,
            &c.request.class.name,
            asset,
        );
    }
    // First plan: cut the roof away above the highest floor unless the user chose a cut.
    if view.levels.is_empty()
        && !view.cut_chosen
        && let Some(top) = levels.iter().copied().reduce(f64::max)
    {
        view.cut = Some(top as f32 + 2.5);
    }
    view.levels = levels;
}

pub(super) fn apply_cut(
    view: Res<View>,
    doc: Res<Document>,
    mut objects: Query<(&ObjectView, &mut Visibility), Without<RectOverlay>>,
    mut overlays: Query<(&RectOverlay, &mut Visibility), Without<ObjectView>>,
) {
    if !view.is_changed() && !doc.is_changed() {
        return;
    }
    for (o, mut vis) in &mut objects {
        let show = view.cut.is_none_or(|c| o.band_min < c);
        vis.set_if_neq(if show {
            Visibility::Inherited
        } else {
            Visibility::Hidden
        });
    }
    for (r, mut vis) in &mut overlays {
        let show = view.show_rects.get(&r.vehicle).copied().unwrap_or(false);
        vis.set_if_neq(if show {
            Visibility::Visible
        } else {
            Visibility::Hidden
        });
    }
}

pub(super) fn draw_paths(routes: Res<Routes>, view: Res<View>, mut gizmos: Gizmos) {
    let red = Color::srgb(0.95, 0.05, 0.05);
    let cut = view.cut.unwrap_or(f32::INFINITY);
    let mut draw = |r: &driveway_core::path::PathResult, color: Color, lift: f32| {
        // The parts on floors the view shows: a route leaves with its floor when cut away.
        let pts: Vec<Vec3> = r.points.iter().map(|p| p.as_vec3()).collect();
        for run in pts.split(|p| p.y >= cut) {
            let run: Vec<Vec3> = run.iter().map(|p| *p + Vec3::Y * lift).collect();
            gizmos.linestrip(run.iter().copied(), color);
            // Doubled just above, so the path reads at a distance.
            gizmos.linestrip(run.iter().map(|p| *p + Vec3::Y * 0.04), color);
        }
    };
    for (i, c) in routes.connections.iter().enumerate() {
        if !c.path.found || !routes.shows(c) {
            continue;
        }
        if view.selected_route == Some(i) {
            // The one picked in the Routes panel, in yellow and just above the others.
            draw(&c.path, Color::srgb(1.0, 0.85, 0.1), 0.2);
        } else {
            draw(&c.path, red, 0.12);
        }
    }
    for r in routes.results.iter().filter(|r| r.found) {
        draw(r, red, 0.12);
    }
    if let Some(s) = view.route_start {
        gizmos.sphere(Isometry3d::from_translation(s.as_vec3()), 0.3, red);
    }
}

/// The layout's traffic zones: outlines hatched over the floor they cover, red where
/// forbidden, blue with an arrow where one-way, amber with a speed limit, grey otherwise.
pub(super) fn draw_zones(doc: Res<crate::ecs::Document>, view: Res<View>, mut gizmos: Gizmos) {
    for z in &doc.layout.zones {
        let color = if z.forbidden {
            Color::srgb(0.9, 0.1, 0.2)
        } else if z.direction.is_some() {
            Color::srgb(0.2, 0.4, 0.95)
        } else if z.speed_limit.is_some() {
            Color::srgb(0.95, 0.65, 0.1)
        } else {
            Color::srgb(0.6, 0.6, 0.6)
        };
        let (centre, floor) = if let (Some(lo), Some(hi)) = (z.min, z.max) {
            let (lo, hi) = (DVec3::from(lo).as_vec3(), DVec3::from(hi).as_vec3());
            // The floor it covers: the lowest level inside its heights.
            let floor = view
                .levels
                .iter()
                .map(|&l| l as f32)
                .filter(|&l| l >= lo.y && l <= hi.y)
                .fold(f32::INFINITY, f32::min);
            let floor = if floor.is_finite() {
                floor
            } else {
                lo.y.max(0.0)
            };
            // A zone on a floor the view cuts away goes with it.
            if view.cut.is_some_and(|c| floor > c) {
                continue;
            }
            gizmos.cube(
                Transform::from_translation((lo + hi) * 0.5).with_scale(hi - lo),
                color,
            );
            let hatch = color.with_alpha(0.35);
            let y = floor + 0.04;
            let mut x = lo.x + 0.5;
            while x < hi.x {
                gizmos.line(Vec3::new(x, y, lo.z), Vec3::new(x, y, hi.z), hatch);
                x += 0.5;
            }
            ((lo + hi) * 0.5, floor)
        } else if let (Some(poly), Some([y0, y1])) = (&z.polygon, z.y) {
            if view.cut.is_some_and(|c| y0 as f32 > c) {
                continue;
            }
            let ring = |y: f64| {
                poly.iter()
                    .chain(poly.first())
                    .map(move |c| Vec3::new(c[0] as f32, y as f32, c[1] as f32))
            };
            gizmos.linestrip(ring(y0), color);
            gizmos.linestrip(ring(y1), color);
            for c in poly {
                let (x, zz) = (c[0] as f32, c[1] as f32);
                gizmos.line(
                    Vec3::new(x, y0 as f32, zz),
                    Vec3::new(x, y1 as f32, zz),
                    color,
                );
            }
            let n = poly.len() as f32;
            let (sx, sz) = poly
                .iter()
                .fold((0.0, 0.0), |a, c| (a.0 + c[0], a.1 + c[1]));
            let c = Vec3::new(sx as f32 / n, ((y0 + y1) * 0.5) as f32, sz as f32 / n);
            (c, y0 as f32)
        } else {
            continue;
        };
        if let Some([dx, dz]) = z.direction {
            let d = Vec3::new(dx as f32, 0.0, dz as f32).normalize_or_zero() * 2.0;
            let at = Vec3::new(centre.x, floor + 0.15, centre.z);
            gizmos.arrow(at - d, at + d, color);
        }
    }
}
