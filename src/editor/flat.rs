//! A diffuse-only material for the editor's meshes on a software renderer.
//!
//! Under a CPU rasterizer (no GPU, as under Xvfb) almost all of a frame is per-pixel
//! shading, and the PBR material's per-pixel setup costs more than its lighting. Faces here
//! are flat, so a sun term and a fill show their shape as well.

use bevy::prelude::*;
use bevy::render::render_resource::AsBindGroup;
use bevy::shader::ShaderRef;

#[derive(Asset, TypePath, AsBindGroup, Debug, Clone)]
pub struct FlatMaterial {
    /// Linear base colour.
    #[uniform(0)]
    pub color: LinearRgba,
    /// Unit vector towards the sun (w unused).
    #[uniform(0)]
    pub sun: Vec4,
}

impl Material for FlatMaterial {
    fn fragment_shader() -> ShaderRef {
        "embedded://driveway/editor/flat.wgsl".into()
    }
}

pub struct FlatMaterialPlugin;

impl Plugin for FlatMaterialPlugin {
    fn build(&self, app: &mut App) {
        bevy::asset::embedded_asset!(app, "flat.wgsl");
        app.add_plugins(MaterialPlugin::<FlatMaterial>::default());
    }
}
