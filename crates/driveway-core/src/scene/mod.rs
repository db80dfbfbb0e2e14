//! Scene input: Wavefront OBJ meshes and layout files that place them and define vehicles.
//!
//! Triangles are kept relative to the scene's bounds minimum (`origin`, f64), so a site 5 km
//! from the world origin keeps full f32 precision in everything downstream.

pub mod builder;
pub mod facets;
pub mod formats;
mod quick_obj;
pub use formats::{MeshFrame, MeshUnit, MeshUp};

use crate::error::{InputError, Result};
use crate::vehicle::{Preset, Up, VehicleClass, VehicleOverrides};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::io::{BufRead, Read};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub type Triangle = [Vec3; 3];

/// Meshes loaded once per file, shared between replans.
pub type MeshCache = HashMap<PathBuf, Arc<ObjMesh>>;

/// What an object is in the factory; everything but `Static` may be moved by the planner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    #[default]
    Static,
    Floor,
    Wall,
    Machine,
    Truck,
    Conveyor,
    Shelf,
    Robot,
    Pallet,
}

impl Role {
    pub fn is_movable(self) -> bool {
        !matches!(self, Role::Static | Role::Floor | Role::Wall)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct SceneObject {
    pub name: String,
    pub role: Role,
    /// This object's triangles in `Scene::triangles`.
    pub triangles: Range<usize>,
}

/// Triangles ready for voxelization, plus what the layout said about vehicles.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    /// World position of local (0, 0, 0): the bounds minimum.
    pub origin: DVec3,
    pub triangles: Vec<Triangle>,
    /// The runs of coplanar triangles ([`facets::Facets`]), which the voxelizer cuts as one
    /// polygon each. Empty (a scene made by hand): every triangle alone.
    pub facets: facets::Facets,
    pub objects: Vec<SceneObject>,
    pub vehicles: Vec<LayoutVehicle>,
    /// The layout's traffic zones.
    pub zones: Vec<crate::zone::Zone>,
    /// Skipped input (non-finite or degenerate triangles), for the user to see.
    pub warnings: Vec<String>,
}

impl Scene {
    /// The class of one of the layout's vehicles, with the forbidden zones that apply to it.
    pub fn class_of(&self, v: &LayoutVehicle) -> VehicleClass {
        crate::zone::class_in(v, &self.zones)
    }

    /// Local bounds (min is zero up to rounding).
    pub fn local_bounds(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for t in &self.triangles {
            for p in t {
                lo = lo.min(*p);
                hi = hi.max(*p);
            }
        }
        (lo, hi)
    }

    pub fn to_world(&self, local: Vec3) -> DVec3 {
        self.origin + local.as_dvec3()
    }

    pub fn to_local(&self, world: DVec3) -> Vec3 {
        (world - self.origin).as_vec3()
    }

    /// Builds a scene from world-space objects; drops non-finite and degenerate triangles
    /// (counted in `warnings`). Fails when nothing usable is left.
    pub fn from_world_objects(
        objects: Vec<WorldObject>,
        vehicles: Vec<LayoutVehicle>,
        source: &Path,
    ) -> Result<Scene> {
        let mut non_finite = 0usize;
        let mut degenerate = 0usize;
        let mut lo = DVec3::splat(f64::INFINITY);
        type Kept = (String, Role, Vec<[DVec3; 3]>, Option<facets::Facets>);
        let mut kept: Vec<Kept> = Vec::with_capacity(objects.len());
        for obj in objects {
            let mut tris = Vec::with_capacity(obj.triangles.len());
            let mut keep = Vec::with_capacity(obj.triangles.len());
            let given = obj.triangles.len();
            for t in obj.triangles {
                let usable = if !t.iter().all(|p| p.is_finite()) {
                    non_finite += 1;
                    false
                } else if (t[1] - t[0]).cross(t[2] - t[0]).length() <= 1e-10 {
                    degenerate += 1;
                    false
                } else {
                    true
                };
                keep.push(usable);
                if usable {
                    for p in &t {
                        lo = lo.min(*p);
                    }
                    tris.push(t);
                }
            }
            let runs = (obj.facets.len() == given).then(|| obj.facets.kept(|k| keep[k]));
            kept.push((obj.name, obj.role, tris, runs));
        }
        let total: usize = kept.iter().map(|k| k.2.len()).sum();
        let mut warnings = Vec::new();
        if non_finite > 0 {
            warnings.push(format!(
                "{}: skipped {non_finite} triangle(s) with NaN or infinite coordinates",
                source.display()
            ));
        }
        if degenerate > 0 {
            warnings.push(format!(
                "{}: skipped {degenerate} degenerate (zero-area) triangle(s)",
                source.display()
            ));
        }
        if total == 0 {
            return Err(InputError::file(
                source,
                None,
                format!(
                    "no usable triangles ({non_finite} with NaN/infinite coordinates, {degenerate} degenerate)"
                ),
            ));
        }
        let origin = lo;
        let mut triangles = Vec::with_capacity(total);
        let mut runs = facets::Facets::default();
        let mut objs = Vec::with_capacity(kept.len());
        for (name, role, tris, given) in kept {
            let start = triangles.len();
            triangles.extend(
                tris.iter()
                    .map(|t| [0, 1, 2].map(|i| (t[i] - origin).as_vec3())),
            );
            match given {
                Some(r) => runs.append(&r),
                None => runs.append(&facets::Facets::find(&triangles[start..])),
            }
            objs.push(SceneObject {
                name,
                role,
                triangles: start..triangles.len(),
            });
        }
        Ok(Scene {
            origin,
            triangles,
            facets: runs,
            objects: objs,
            vehicles,
            zones: Vec::new(),
            warnings,
        })
    }

    /// Loads an `.obj` or a layout `.toml`, chosen by extension.
    pub fn load(path: &Path) -> Result<Scene> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
        {
            Some(e) if e == "toml" => Layout::load(path)?.to_scene(),
            Some(_) if mesh_kind(path).is_some() => {
                let mut mesh = ObjMesh::load(path)?;
                // The facets in parallel; the objects then one by one, each mesh copy let
                // go as its world copy is made (all at once cost the tanks hall 6-8 MB).
                let found: Vec<facets::Facets> = mesh
                    .objects
                    .par_iter()
                    .map(|(_, t)| facets::Facets::find(t))
                    .collect();
                let objects = std::mem::take(&mut mesh.objects)
                    .into_iter()
                    .zip(found)
                    .map(|((name, tris), facets)| WorldObject {
                        name,
                        role: Role::Static,
                        facets,
                        triangles: tris.into_iter().map(|t| t.map(|p| p.as_dvec3())).collect(),
                    })
                    .collect();
                let mut scene = Scene::from_world_objects(objects, Vec::new(), path)?;
                note_repeated(&mut scene.warnings, path, mesh.repeated);
                Ok(scene)
            }
            _ => Err(InputError::file(
                path,
                None,
                "unknown scene type: expected a mesh (.obj, .stl, .gltf, .glb) or a .toml layout",
            )),
        }
    }
}

/// An object's triangles in world coordinates (f64, before the origin shift).
#[derive(Debug, Clone)]
pub struct WorldObject {
    pub name: String,
    pub role: Role,
    pub triangles: Vec<[DVec3; 3]>,
    /// The runs of coplanar triangles in `triangles` ([`facets::Facets`]), found where the
    /// object's shape is defined (its mesh: moving the object keeps them). Empty: found
    /// from `triangles` themselves.
    pub facets: facets::Facets,
}

/// The named objects (`o`/`g`) of one OBJ file, in the file's own coordinates.
#[derive(Debug, Clone, Default)]
pub struct ObjMesh {
    pub objects: Vec<(String, Vec<Triangle>)>,
    /// Faces dropped because their object already had them (CAD exports repeat faces; each
    /// copy would cost a rasterization and nothing else).
    pub repeated: usize,
    /// The objects' runs of coplanar triangles, one after the other (see
    /// [`ObjMesh::facets`]), found once a mesh.
    pub(crate) facets: std::sync::OnceLock<facets::Facets>,
}

/// Counts the newlines a BufRead has handed out, so a parse error can name its line.
struct LineCounter<R> {
    inner: R,
    newlines: usize,
}

impl<R: BufRead> Read for LineCounter<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.newlines += buf[..n].iter().filter(|&&b| b == b'\n').count();
        Ok(n)
    }
}

impl<R: BufRead> BufRead for LineCounter<R> {
    fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
        self.inner.fill_buf()
    }
    fn consume(&mut self, amt: usize) {
        if let Ok(buf) = self.inner.fill_buf() {
            let amt_ok = amt.min(buf.len());
            self.newlines += buf[..amt_ok].iter().filter(|&&b| b == b'\n').count();
        }
        self.inner.consume(amt);
    }
}

/// The first line of OBJ text that tobj refuses for a reason we can place: a vertex position
/// that does not parse, a face with fewer than three corners or an index that does not parse,
/// or a face corner naming a position, texture or normal that does not exist by then.
fn first_bad_line(text: &str) -> Option<(usize, &'static str)> {
    let mut counts = [0i64; 3];
    for (i, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                if words.take(3).filter(|w| w.parse::<f32>().is_ok()).count() < 3 {
                    return Some((i + 1, "malformed vertex position (expected 'v x y z')"));
                }
                counts[0] += 1;
            }
            Some("vt") => counts[1] += 1,
            Some("vn") => counts[2] += 1,
            Some("f") => {
                let mut corners = 0;
                for w in words {
                    corners += 1;
                    for (j, part) in w.split('/').enumerate().take(3) {
                        if part.is_empty() && j > 0 {
                            continue;
                        }
                        let Ok(idx) = part.parse::<i64>() else {
                            return Some((i + 1, "malformed face"));
                        };
                        let n = counts[j];
                        if !((idx > 0 && idx <= n) || (idx < 0 && -idx <= n)) {
                            return Some((i + 1, "face refers to a vertex that does not exist"));
                        }
                    }
                }
                if corners < 3 {
                    return Some((i + 1, "malformed face"));
                }
            }
            _ => {}
        }
    }
    None
}

/// Tells the user how many repeated faces a mesh lost.
fn note_repeated(warnings: &mut Vec<String>, path: &Path, n: usize) {
    if n > 0 {
        warnings.push(format!(
            "{}: skipped {n} repeated triangle(s) (the same face twice in one object)",
            path.display()
        ));
    }
}

/// A face's corners as bits, starting from the smallest so that the same face listed from
/// another corner (same winding) gives the same key; the opposite winding is another face.
fn face_key(t: &Triangle) -> [u32; 9] {
    let c = t.map(|p| [p.x, p.y, p.z].map(f32::to_bits));
    let first = (0..3).min_by_key(|&i| c[i]).unwrap_or(0);
    let mut key = [0u32; 9];
    for k in 0..3 {
        key[3 * k..3 * k + 3].copy_from_slice(&c[(first + k) % 3]);
    }
    key
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeshKind {
    Obj,
    Stl,
    Gltf,
}

/// The mesh format a file's extension names, if any.
pub fn mesh_kind(path: &Path) -> Option<MeshKind> {
    let e = path.extension()?.to_str()?.to_ascii_lowercase();
    match e.as_str() {
        "obj" => Some(MeshKind::Obj),
        "stl" => Some(MeshKind::Stl),
        "gltf" | "glb" => Some(MeshKind::Gltf),
        _ => None,
    }
}

/// The mesh file extensions Driveway reads.
pub const MESH_EXTENSIONS: [&str; 4] = ["obj", "stl", "gltf", "glb"];

/// Largest OBJ we read (bytes): far above any factory, far below a runaway.
pub const MAX_OBJ_BYTES: u64 = 4 << 30;

/// Largest layout we read (bytes): a layout lists objects, it does not hold their meshes.
pub const MAX_LAYOUT_BYTES: u64 = 64 << 20;

impl ObjMesh {
    /// Loads a mesh file by its extension: `.obj`, `.stl`, `.gltf` or `.glb`.
    pub fn load(path: &Path) -> Result<ObjMesh> {
        match mesh_kind(path) {
            Some(MeshKind::Stl) => formats::load_stl(path),
            Some(MeshKind::Gltf) => formats::load_gltf(path),
            _ => {
                let bytes = crate::io::read_input(path, "an OBJ file", MAX_OBJ_BYTES)?;
                Self::parse(&bytes, path)
            }
        }
    }

    /// Parses OBJ text; `path` is only used in messages.
    pub fn parse(bytes: &[u8], path: &Path) -> Result<ObjMesh> {
        if bytes.is_empty() {
            return Err(InputError::file(path, None, "empty file: no triangles"));
        }
        // `contains` on bytes is a memchr; the position is looked for only on failure.
        if bytes.contains(&0)
            && let Some(pos) = bytes.iter().position(|&b| b == 0)
        {
            let line = 1 + bytes[..pos].iter().filter(|&&b| b == b'\n').count();
            return Err(InputError::file(
                path,
                Some(line),
                "binary data (NUL byte): not a Wavefront OBJ text file",
            ));
        }
        let text = match std::str::from_utf8(bytes) {
            Ok(text) => text,
            Err(e) => {
                let line = 1 + bytes[..e.valid_up_to()]
                    .iter()
                    .filter(|&&b| b == b'\n')
                    .count();
                return Err(InputError::file(
                    path,
                    Some(line),
                    "invalid UTF-8 (binary data?): not a Wavefront OBJ text file",
                ));
            }
        };
        let models = match quick_obj::read(text) {
            Some(models) => models,
            None => Self::read_with_tobj(bytes, path)?,
        };
        let mut objects = Vec::with_capacity(models.len());
        let mut repeated = 0usize;
        for (i, (name, all)) in models.into_iter().enumerate() {
            let mut tris = Vec::with_capacity(all.len());
            let mut seen = std::collections::HashSet::with_capacity(all.len());
            for t in all {
                if seen.insert(face_key(&t)) {
                    tris.push(t);
                } else {
                    repeated += 1;
                }
            }
            let name = if name.is_empty() || name == quick_obj::UNNAMED {
                format!("object_{i}")
            } else {
                name
            };
            objects.push((name, tris));
        }
        if objects.iter().all(|o| o.1.is_empty()) {
            return Err(InputError::file(
                path,
                None,
                "no faces found: not a Wavefront OBJ mesh, or it holds no triangles",
            ));
        }
        Ok(ObjMesh {
            objects,
            repeated,
            facets: Default::default(),
        })
    }

    /// The models as `tobj` reads them (names and triangles in face order), or the error
    /// with the line at fault: what [`quick_obj`] leaves to it.
    fn read_with_tobj(bytes: &[u8], path: &Path) -> Result<Vec<quick_obj::Model>> {
        let opts = tobj::LoadOptions {
            triangulate: true,
            single_index: false,
            ignore_points: true,
            ignore_lines: true,
        };
        let mut reader = LineCounter {
            inner: std::io::BufReader::new(bytes),
            newlines: 0,
        };
        // Materials play no part in planning: a missing or broken .mtl is not an error.
        let result =
            tobj::load_obj_buf(&mut reader, &opts, |_| Err(tobj::LoadError::OpenFileFailed));
        let models = match result {
            Ok((models, _materials)) => models,
            Err(e) => {
                // tobj checks a face's indices only where its object ends: find the line.
                let text = std::str::from_utf8(bytes).unwrap_or_default();
                if let Some((line, what)) = first_bad_line(text) {
                    return Err(InputError::file(path, Some(line), what));
                }
                // The line being read when it failed; a last line has no newline to count.
                let mut line = reader.newlines.max(1);
                if reader.newlines == text.matches('\n').count() && !text.ends_with('\n') {
                    line += 1;
                }
                let what = match e {
                    tobj::LoadError::FaceVertexOutOfBounds => {
                        "face refers to a vertex that does not exist".to_string()
                    }
                    tobj::LoadError::PositionParseError => {
                        "malformed vertex position (expected 'v x y z')".to_string()
                    }
                    tobj::LoadError::FaceParseError | tobj::LoadError::InvalidPolygon => {
                        "malformed face".to_string()
                    }
                    other => other.to_string(),
                };
                return Err(InputError::file(path, Some(line), what));
            }
        };
        models
            .into_iter()
            .map(|m| {
                let pos = &m.mesh.positions;
                let nverts = pos.len() / 3;
                let tris = m
                    .mesh
                    .indices
                    .chunks_exact(3)
                    .map(|f| {
                        if f.iter().any(|&i| i as usize >= nverts) {
                            return Err(InputError::file(
                                path,
                                None,
                                format!("object '{}': face index out of range", m.name),
                            ));
                        }
                        Ok([f[0], f[1], f[2]].map(|i| {
                            let i = i as usize * 3;
                            Vec3::new(pos[i], pos[i + 1], pos[i + 2])
                        }))
                    })
                    .collect::<Result<Vec<Triangle>>>()?;
                Ok((m.name, tris))
            })
            .collect()
    }

    pub fn triangle_count(&self) -> usize {
        self.objects.iter().map(|o| o.1.len()).sum()
    }

    /// The runs of coplanar triangles of its objects, in the order [`LayoutObject::place`]
    /// gives the triangles ([`facets::Facets`], in the mesh's own coordinates).
    pub fn facets(&self) -> &facets::Facets {
        self.facets.get_or_init(|| {
            let per: Vec<facets::Facets> = self
                .objects
                .par_iter()
                .map(|(_, t)| facets::Facets::find(t))
                .collect();
            let mut all = facets::Facets::default();
            for f in &per {
                all.append(f);
            }
            all
        })
    }
}

/// A layout file: objects placed from meshes, and the vehicles that serve the factory.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Layout {
    /// Whether simulated vehicles see each other (default on). First: a plain value goes
    /// before the tables in TOML.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub traffic: Option<bool>,
    #[serde(default, rename = "object", skip_serializing_if = "Vec::is_empty")]
    pub objects: Vec<LayoutObject>,
    #[serde(default, rename = "vehicle", skip_serializing_if = "Vec::is_empty")]
    pub vehicles: Vec<LayoutVehicle>,
    /// Material-flow stations (sources, machines, sinks) for `driveway simulate`.
    #[serde(default, rename = "station", skip_serializing_if = "Vec::is_empty")]
    pub stations: Vec<crate::sim::Station>,
    /// Transport connections between stations, served by vehicles.
    #[serde(default, rename = "connection", skip_serializing_if = "Vec::is_empty")]
    pub connections: Vec<crate::sim::Connection>,
    /// Traffic zones: forbidden areas, one-way lanes and speed limits.
    #[serde(default, rename = "zone", skip_serializing_if = "Vec::is_empty")]
    pub zones: Vec<crate::zone::Zone>,
    /// Where the layout was read from; mesh paths are relative to its folder.
    #[serde(skip)]
    pub path: PathBuf,
}

impl LayoutObject {
    /// Its mesh's triangles where it stands (world).
    /// How it reads its mesh's coordinates.
    pub fn frame(&self) -> MeshFrame {
        MeshFrame {
            up: self.up,
            unit: self.unit,
        }
    }

    pub fn place(&self, mesh: &ObjMesh) -> Vec<[DVec3; 3]> {
        let (s, c) = self.rotation_y_deg.to_radians().sin_cos();
        let pos = DVec3::from(self.position);
        let frame = self.frame();
        // Rotation about +Y by the given angle (counter-clockwise seen from above).
        let place = |p: Vec3| {
            let p = frame.apply(p.as_dvec3());
            DVec3::new(c * p.x + s * p.z, p.y, -s * p.x + c * p.z) + pos
        };
        // Object by object, each written straight into place (an indexed extend: no lists
        // of pieces copied together, which cost a drag step of a detailed machine 1-2 ms).
        let mut out = Vec::with_capacity(mesh.objects.iter().map(|(_, t)| t.len()).sum());
        for (_, t) in &mesh.objects {
            out.par_extend(t.par_iter().with_min_len(4096).map(|t| t.map(place)));
        }
        out
    }
}

/// Parses `X,Y,Z` into a finite point.
pub fn parse_point(s: &str) -> std::result::Result<DVec3, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!(
            "expected three comma-separated numbers X,Y,Z, got '{s}'"
        ));
    }
    let mut v = [0.0f64; 3];
    for (i, p) in parts.iter().enumerate() {
        v[i] = p
            .parse::<f64>()
            .map_err(|_| format!("'{p}' in '{s}' is not a number"))?;
        if !v[i].is_finite() {
            return Err(format!("'{p}' in '{s}' is not a finite number"));
        }
    }
    Ok(DVec3::from(v))
}

/// Whether `from_world_objects` keeps a triangle: finite, not degenerate.
pub fn usable_triangle(t: &[DVec3; 3]) -> bool {
    t.iter().all(|p| p.is_finite()) && (t[1] - t[0]).cross(t[2] - t[0]).length() > 1e-10
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LayoutObject {
    pub name: String,
    pub mesh: PathBuf,
    #[serde(default)]
    pub role: Role,
    #[serde(default)]
    pub position: [f64; 3],
    #[serde(default)]
    pub rotation_y_deg: f64,
    /// The mesh file's up axis and unit (glTF is Y-up metres by its specification).
    #[serde(default, skip_serializing_if = "is_default")]
    pub up: MeshUp,
    #[serde(default, skip_serializing_if = "is_default")]
    pub unit: MeshUnit,
}

fn is_default<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LayoutVehicle {
    pub name: String,
    pub class: Preset,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub width: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_slope_deg: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_step: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub up: Option<Up>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub home: Option<[f64; 3]>,
    /// Seconds to pick up / set down a load (simulation).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub load_time: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unload_time: Option<f64>,
    /// How it fails and is repaired (simulation); never when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub breakdown: Option<crate::sim::Breakdown>,
}

impl LayoutVehicle {
    pub fn overrides(&self) -> VehicleOverrides {
        VehicleOverrides {
            height: self.height,
            width: self.width,
            length: self.length,
            max_slope_deg: self.max_slope_deg,
            max_step: self.max_step,
            speed: self.speed,
            up: self.up,
        }
    }

    pub fn vehicle_class(&self) -> VehicleClass {
        let mut c = self.class.class().apply(&self.overrides());
        c.name = self.name.clone();
        c
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    1 + text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
}

/// Finds the line of the n-th `[[table]]` header for messages about a whole entry.
fn table_line(text: &str, table: &str, index: usize) -> Option<usize> {
    let header = format!("[[{table}]]");
    text.lines()
        .enumerate()
        .filter(|(_, l)| l.trim_start().starts_with(&header))
        .nth(index)
        .map(|(i, _)| i + 1)
}

impl Layout {
    /// The class of one of its vehicles, with the forbidden zones that apply to it.
    pub fn class_of(&self, v: &LayoutVehicle) -> VehicleClass {
        crate::zone::class_in(v, &self.zones)
    }

    pub fn load(path: &Path) -> Result<Layout> {
        let bytes = crate::io::read_input(path, "a TOML layout", MAX_LAYOUT_BYTES)?;
        let text = String::from_utf8(bytes).map_err(|e| {
            InputError::file(
                path,
                Some(line_of(
                    &String::from_utf8_lossy(e.as_bytes()),
                    e.utf8_error().valid_up_to(),
                )),
                "invalid UTF-8 (binary data?): not a TOML layout",
            )
        })?;
        Self::parse(&text, path)
    }

    pub fn parse(text: &str, path: &Path) -> Result<Layout> {
        if text.trim().is_empty() {
            return Err(InputError::file(
                path,
                None,
                "empty layout: no [[object]] entries",
            ));
        }
        let mut layout: Layout = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| line_of(text, s.start));
            InputError::file(path, line, e.message().trim().to_string())
        })?;
        layout.path = path.to_path_buf();
        if layout.objects.is_empty() {
            return Err(InputError::file(
                path,
                None,
                "layout has no [[object]] entries",
            ));
        }
        for (i, o) in layout.objects.iter().enumerate() {
            let line = table_line(text, "object", i);
            if o.mesh.as_os_str().is_empty() {
                return Err(InputError::file(
                    path,
                    line,
                    format!(
                        "object '{}': empty mesh path (mesh = \"\"): give the OBJ file, relative to the layout",
                        o.name
                    ),
                ));
            }
            if !o.position.iter().all(|v| v.is_finite()) || !o.rotation_y_deg.is_finite() {
                return Err(InputError::file(
                    path,
                    line,
                    format!(
                        "object '{}': position and rotation must be finite numbers",
                        o.name
                    ),
                ));
            }
        }
        for (i, v) in layout.vehicles.iter().enumerate() {
            let line = table_line(text, "vehicle", i);
            v.vehicle_class().validate().map_err(|(field, msg)| {
                InputError::file(path, line, format!("vehicle '{}': {field} {msg}", v.name))
            })?;
            if let Some(h) = v.home
                && !h.iter().all(|x| x.is_finite())
            {
                return Err(InputError::file(
                    path,
                    line,
                    format!("vehicle '{}': home must be finite", v.name),
                ));
            }
            for (field, t) in [("load_time", v.load_time), ("unload_time", v.unload_time)] {
                if let Some(t) = t
                    && !(t.is_finite() && t >= 0.0)
                {
                    return Err(InputError::file(
                        path,
                        line,
                        format!(
                            "[[vehicle]] \"{}\" {field}: {t} is not a time >= 0 s",
                            v.name
                        ),
                    ));
                }
            }
            if let Some(Err((field, what))) = v.breakdown.as_ref().map(|b| b.check()) {
                return Err(InputError::file(
                    path,
                    line,
                    format!("[[vehicle]] \"{}\" {field}: {what}", v.name),
                ));
            }
        }
        for (i, z) in layout.zones.iter().enumerate() {
            let known =
                |n: &str| layout.vehicles.iter().any(|v| v.name == n) || Preset::parse(n).is_some();
            z.check(known).map_err(|(field, what)| {
                InputError::file(
                    path,
                    table_line(text, "zone", i),
                    format!("[[zone]] \"{}\" {field}: {what}", z.name),
                )
            })?;
        }
        // Every time and count of the material flow, before anything runs.
        for (i, st) in layout.stations.iter().enumerate() {
            st.check().map_err(|(field, what)| {
                InputError::file(
                    path,
                    table_line(text, "station", i),
                    format!("[[station]] \"{}\" {field}: {what}", st.name),
                )
            })?;
        }
        for (i, c) in layout.connections.iter().enumerate() {
            if c.vehicles.is_empty() {
                return Err(InputError::file(
                    path,
                    table_line(text, "connection", i),
                    format!("[[connection]] {} -> {} vehicles: none given", c.from, c.to),
                ));
            }
        }
        Ok(layout)
    }

    pub fn base_dir(&self) -> PathBuf {
        self.path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from("."))
    }

    /// Loads every referenced mesh not yet in `cache`.
    pub fn load_meshes(&self, cache: &mut MeshCache) -> Result<()> {
        use rayon::prelude::*;
        let dir = self.base_dir();
        let mut seen = std::collections::HashSet::new();
        let missing: Vec<PathBuf> = self
            .objects
            .iter()
            .map(|o| dir.join(&o.mesh))
            .filter(|p| !cache.contains_key(p) && seen.insert(p.clone()))
            .collect();
        // Read in parallel; the first failure in the layout's order is the one reported.
        let loaded: Vec<Result<ObjMesh>> = missing.par_iter().map(|p| ObjMesh::load(p)).collect();
        for (p, m) in missing.into_iter().zip(loaded) {
            cache.insert(p, Arc::new(m?));
        }
        Ok(())
    }

    /// Loads every referenced mesh once and places its objects.
    pub fn to_scene(&self) -> Result<Scene> {
        let mut cache = MeshCache::new();
        self.load_meshes(&mut cache)?;
        self.to_scene_from(&cache)
    }

    /// Places the objects from already loaded meshes (see [`Layout::load_meshes`]).
    /// The mesh of object `o` as loaded, if it is.
    pub fn mesh_of<'a>(&self, o: &LayoutObject, cache: &'a MeshCache) -> Option<&'a ObjMesh> {
        cache.get(&self.base_dir().join(&o.mesh)).map(|m| &**m)
    }

    pub fn to_scene_from(&self, cache: &MeshCache) -> Result<Scene> {
        let dir = self.base_dir();
        let mut objects = Vec::with_capacity(self.objects.len());
        for o in &self.objects {
            let mesh_path = dir.join(&o.mesh);
            let mesh = cache.get(&mesh_path).ok_or_else(|| {
                InputError::file(
                    &mesh_path,
                    None,
                    format!("mesh of '{}' is not loaded", o.name),
                )
            })?;
            let tris = o.place(mesh);
            objects.push(WorldObject {
                name: o.name.clone(),
                role: o.role,
                triangles: tris,
                facets: mesh.facets().clone(),
            });
        }
        let mut scene = Scene::from_world_objects(objects, self.vehicles.clone(), &self.path)?;
        scene.zones = self.zones.clone();
        let mut noted: Vec<PathBuf> = Vec::new();
        for o in &self.objects {
            let mesh_path = dir.join(&o.mesh);
            if let Some(m) = cache.get(&mesh_path)
                && !noted.contains(&mesh_path)
            {
                note_repeated(&mut scene.warnings, &mesh_path, m.repeated);
                noted.push(mesh_path);
            }
        }
        Ok(scene)
    }

    /// Serializes to TOML and writes atomically (temporary file, then rename).
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        let text = toml::to_string_pretty(self)
            .map_err(|e| std::io::Error::other(format!("cannot serialize layout: {e}")))?;
        crate::io::write_output(path, text.as_bytes())
    }
}
