//! The orbit camera, the light, and the 3D view beside the side panel.

use super::*;
use crate::ecs::Document;
use bevy::input::mouse::{AccumulatedMouseMotion, AccumulatedMouseScroll};
use bevy::prelude::*;
use bevy_egui::input::EguiWantsInput;

/// The cameras and the light; the 3D view fitted beside the side panel.
pub(super) struct CameraPlugin {
    /// Camera (eye, target) from the command line.
    pub(super) start: Option<(Vec3, Vec3)>,
}

impl Plugin for CameraPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(StartCamera(self.start))
            .insert_resource(GlobalAmbientLight {
                color: Color::WHITE,
                brightness: 400.0,
                ..default()
            })
            .insert_resource(ClearColor(Color::srgb(0.78, 0.82, 0.86)))
            .add_systems(Startup, setup)
            .add_systems(Update, orbit_camera)
            .add_systems(Last, fit_viewport);
    }
}

#[derive(Component)]
pub(super) struct OrbitCamera {
    pub(super) focus: Vec3,
    pub(super) yaw: f32,
    pub(super) pitch: f32,
    pub(super) distance: f32,
}

impl OrbitCamera {
    pub(super) fn transform(&self) -> Transform {
        let dir = Vec3::new(
            self.yaw.cos() * self.pitch.cos(),
            self.pitch.sin(),
            self.yaw.sin() * self.pitch.cos(),
        );
        Transform::from_translation(self.focus + dir * self.distance)
            .looking_at(self.focus, Vec3::Y)
    }

    pub(super) fn look(eye: Vec3, target: Vec3) -> OrbitCamera {
        let d = eye - target;
        let distance = d.length().max(0.5);
        OrbitCamera {
            focus: target,
            yaw: d.z.atan2(d.x),
            pitch: (d.y / distance).clamp(-1.0, 1.0).asin(),
            distance,
        }
    }
}

#[derive(Resource)]
pub(super) struct StartCamera(pub(super) Option<(Vec3, Vec3)>);

/// Where the sun stands (its light falls towards the origin).
pub(super) const SUN: Vec3 = Vec3::new(-30.0, 60.0, 20.0);

/// Present when the adapter is a software rasterizer: meshes get [`flat::FlatMaterial`].
#[derive(Resource)]
pub(super) struct FlatShading;

pub(super) fn setup(
    mut commands: Commands,
    doc: Res<Document>,
    start: Res<StartCamera>,
    adapter: Option<Res<bevy::render::renderer::RenderAdapterInfo>>,
) {
    commands.spawn((
        DirectionalLight {
            illuminance: 9000.0,
            shadow_maps_enabled: false,
            ..default()
        },
        Transform::from_translation(SUN).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    let (lo, hi) = layout_bounds(&doc);
    let orbit = match start.0 {
        Some((eye, target)) => OrbitCamera::look(eye, target),
        None => frame(lo, hi),
    };
    let camera = commands
        .spawn((Camera3d::default(), orbit.transform(), orbit))
        .id();
    // The panels get a camera of their own over the whole window, drawn over the 3D view,
    // which draws only beside the side panel ([`fit_viewport`]). Both cameras keep the same
    // multisampling: cameras on one window that differ in it are a known crash in Bevy
    // 0.19 (bevy#25501).
    let panels = commands
        .spawn((
            bevy_egui::PrimaryEguiContext,
            Camera2d,
            bevy::camera::visibility::RenderLayers::none(),
            Camera {
                order: 1,
                output_mode: bevy::camera::CameraOutputMode::Write {
                    blend_state: Some(bevy::render::render_resource::BlendState::ALPHA_BLENDING),
                    clear_color: ClearColorConfig::None,
                },
                clear_color: ClearColorConfig::Custom(Color::NONE),
                ..default()
            },
        ))
        .id();
    // A software rasterizer (no GPU, as under Xvfb) spends its frames shading pixels, and
    // every frame it draws is time the replanning task does not get. 4x MSAA doubles a
    // frame, and the PBR material's per-pixel setup costs more than its lighting: with
    // diffuse-only flat shading a frame of the demo factory takes 35-45 ms, not 140-150.
    if adapter.is_some_and(|a| format!("{:?}", a.device_type) == "Cpu") {
        info!("software renderer: multisampling off, flat shading");
        commands.entity(camera).insert(Msaa::Off);
        commands.entity(panels).insert(Msaa::Off);
        commands.insert_resource(FlatShading);
    }
}

/// Camera that shows the box lo..hi from the south-west, above.
pub(super) fn frame(lo: Vec3, hi: Vec3) -> OrbitCamera {
    let c = (lo + hi) * 0.5;
    let size = (hi - lo).length().max(2.0);
    OrbitCamera {
        focus: c,
        yaw: 1.9,
        pitch: 0.95,
        distance: size * 0.85,
    }
}

pub(super) fn layout_bounds(doc: &Document) -> (Vec3, Vec3) {
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    let dir = doc.layout.base_dir();
    for o in &doc.layout.objects {
        if let Some(m) = doc.meshes.get(&dir.join(&o.mesh)) {
            let tf = object_transform(o);
            let frame = o.frame();
            for (_, tris) in &m.objects {
                for t in tris {
                    for p in t {
                        let w = tf.transform_point(frame.apply_f32(*p));
                        lo = lo.min(w);
                        hi = hi.max(w);
                    }
                }
            }
        }
    }
    if !lo.is_finite() {
        return (Vec3::ZERO, Vec3::ONE);
    }
    (lo, hi)
}

pub(super) fn orbit_camera(
    mut cams: Query<(&mut OrbitCamera, &mut Transform)>,
    buttons: Res<ButtonInput<MouseButton>>,
    keys: Res<ButtonInput<KeyCode>>,
    motion: Res<AccumulatedMouseMotion>,
    scroll: Res<AccumulatedMouseScroll>,
    egui_input: Res<EguiWantsInput>,
    time: Res<Time>,
) {
    let Ok((mut cam, mut tf)) = cams.single_mut() else {
        return;
    };
    let d = motion.delta;
    let pointer_free = !egui_input.wants_any_pointer_input();
    if pointer_free && buttons.pressed(MouseButton::Right) {
        cam.yaw += d.x * 0.005;
        cam.pitch = (cam.pitch + d.y * 0.005).clamp(-1.5, 1.5);
    }
    if pointer_free && buttons.pressed(MouseButton::Middle) {
        let right = tf.right().as_vec3();
        let fwd = Vec3::new(tf.forward().x, 0.0, tf.forward().z).normalize_or_zero();
        let s = cam.distance * 0.0015;
        cam.focus += -right * d.x * s + fwd * d.y * s;
    }
    if pointer_free && scroll.delta.y != 0.0 {
        cam.distance = (cam.distance * (1.0 - scroll.delta.y * 0.1)).clamp(1.0, 500.0);
    }
    if !egui_input.wants_any_keyboard_input() {
        let dt = time.delta_secs();
        let fwd = Vec3::new(tf.forward().x, 0.0, tf.forward().z).normalize_or_zero();
        let right = tf.right().as_vec3();
        let speed = cam.distance * 0.8 * dt;
        let ctrl = keys.pressed(KeyCode::ControlLeft) || keys.pressed(KeyCode::ControlRight);
        if !ctrl {
            for (k, v) in [
                (KeyCode::KeyW, fwd),
                (KeyCode::KeyS, -fwd),
                (KeyCode::KeyA, -right),
                (KeyCode::KeyD, right),
            ] {
                if keys.pressed(k) {
                    cam.focus += v * speed;
                }
            }
        }
        if keys.pressed(KeyCode::KeyQ) {
            cam.yaw -= 1.5 * dt;
        }
        if keys.pressed(KeyCode::KeyE) {
            cam.yaw += 1.5 * dt;
        }
    }
    let t = cam.transform();
    if *tf != t {
        *tf = t;
    }
}

/// The 3D view draws only beside the side panel, so the camera frames the scene (and
/// "frame all" / "frame selection" centre it) in the part the planner sees.
pub(super) fn fit_viewport(
    view: Res<View>,
    windows: Query<&Window, With<bevy::window::PrimaryWindow>>,
    mut cameras: Query<&mut Camera, With<OrbitCamera>>,
) {
    let (Ok(window), Ok(mut camera)) = (windows.single(), cameras.single_mut()) else {
        return;
    };
    let size = window.physical_size();
    let left = (view.panel_width.round().max(0.0) as u32).min(size.x.saturating_sub(1));
    let viewport = (size.x > 1 && size.y > 0).then(|| bevy::camera::Viewport {
        physical_position: UVec2::new(left, 0),
        physical_size: UVec2::new(size.x - left, size.y),
        ..default()
    });
    let same = match (&camera.viewport, &viewport) {
        (Some(a), Some(b)) => {
            a.physical_position == b.physical_position && a.physical_size == b.physical_size
        }
        (None, None) => true,
        _ => false,
    };
    if !same {
        camera.viewport = viewport;
    }
}
