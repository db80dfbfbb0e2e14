// Diffuse light from the sun plus a sky fill, for software rasterizers: one dot product
// per pixel instead of the PBR material's lighting.
#import bevy_pbr::forward_io::VertexOutput

struct FlatMaterial {
    color: vec4<f32>,
    // Unit vector towards the sun (w unused).
    sun: vec4<f32>,
}

@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> material: FlatMaterial;

@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    let n = normalize(in.world_normal);
    // Fitted to what the PBR material with its tonemapping shows for the same colours:
    // lifted darks, and sides away from the sun at about half the brightness of tops.
    let lit = 0.325 + 0.787 * max(dot(n, material.sun.xyz), 0.0);
    let rgb = (material.color.rgb * 1.18 + vec3<f32>(0.1)) * lit;
    return vec4<f32>(min(rgb, vec3<f32>(1.0)), 1.0);
}
