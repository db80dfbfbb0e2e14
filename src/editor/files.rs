//! Files and dialogs: open, save (atomic), save as, import, the window title and quitting
//! with unsaved changes. Dialogs run as tasks, so the view keeps drawing.

use super::*;
use crate::ecs::{Document, Planning};
use bevy::prelude::*;
use bevy::tasks::{IoTaskPool, Task, futures::check_ready};
use bevy::window::{PrimaryWindow, WindowCloseRequested};
use driveway_core::scene::{Layout, ObjMesh};
use std::path::PathBuf;

/// File dialogs, saving, the title and quitting.
pub(super) struct FilesPlugin;

impl Plugin for FilesPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(Dialogs {
            sim_hours: 8.0,
            ..default()
        })
        .add_systems(Update, (poll_dialogs, update_title, close_requests));
    }
}

/// File dialogs run as tasks; the app keeps drawing while they are open.
#[derive(Resource, Default)]
pub(super) struct Dialogs {
    pub(super) open: Option<Task<Option<PathBuf>>>,
    pub(super) save_as: Option<Task<Option<PathBuf>>>,
    pub(super) import: Option<Task<Option<PathBuf>>>,
    /// A simulation of the current layout running in the background, and its last result.
    pub(super) simulation: Option<Task<Result<driveway_core::sim::Report, String>>>,
    pub(super) report: Option<driveway_core::sim::Report>,
    pub(super) sim_hours: f64,
}

pub(super) fn spawn_dialog(save: bool, ext: &'static [&'static str]) -> Task<Option<PathBuf>> {
    IoTaskPool::get().spawn(async move {
        let d = rfd::AsyncFileDialog::new().add_filter(ext[0], ext);
        let f = if save {
            d.save_file().await
        } else {
            d.pick_file().await
        };
        f.map(|h| h.path().to_path_buf())
    })
}

pub(super) fn save(
    doc: &mut Document,
    view: &mut View,
    to: Option<PathBuf>,
    dialogs: &mut Dialogs,
) {
    let path = to.unwrap_or_else(|| doc.layout.path.clone());
    if path.as_os_str().is_empty() {
        dialogs.save_as = Some(spawn_dialog(true, &["toml"]));
        return;
    }
    match save_layout(&doc.layout, &path) {
        Ok(layout) => {
            doc.layout.path = layout.path;
            doc.modified = false;
            view.message = Some(format!("saved {}", path.display()));
        }
        Err(e) => view.message = Some(format!("could not save {}: {e}", path.display())),
    }
}

/// Writes the layout (mesh paths made relative to the new file's folder) atomically.
pub(super) fn save_layout(layout: &Layout, path: &std::path::Path) -> std::io::Result<Layout> {
    let mut out = layout.clone();
    let from = layout.base_dir();
    // Saving through a symlink writes its target: mesh paths are relative to the target's
    // folder.
    let real = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    let to = real
        .parent()
        .map(std::path::Path::to_path_buf)
        .unwrap_or_default();
    for o in &mut out.objects {
        let abs = from.join(&o.mesh);
        o.mesh = pathdiff(&abs, &to).unwrap_or(abs);
    }
    out.save(path)?;
    out.path = path.to_path_buf();
    Ok(out)
}

/// `path` relative to `base` when one is inside the other's folder tree.
pub(super) fn pathdiff(path: &std::path::Path, base: &std::path::Path) -> Option<PathBuf> {
    let p = std::fs::canonicalize(path).ok()?;
    let b = std::fs::canonicalize(base).ok()?;
    p.strip_prefix(&b).ok().map(std::path::Path::to_path_buf)
}

pub(super) fn poll_dialogs(
    mut dialogs: ResMut<Dialogs>,
    mut doc: ResMut<Document>,
    mut view: ResMut<View>,
    mut planning: ResMut<Planning>,
) {
    if let Some(t) = dialogs.open.as_mut()
        && let Some(res) = check_ready(t)
    {
        dialogs.open = None;
        if let Some(path) = res {
            match Layout::load(&path).and_then(driveway_core::document::Document::new) {
                Ok(d) => {
                    *doc = Document(d);
                    view.open_error = None;
                    planning.generation += 1;
                    view.message = Some(format!("opened {}", path.display()));
                }
                Err(e) => view.open_error = Some(e.to_string()),
            }
        }
    }
    if let Some(t) = dialogs.save_as.as_mut()
        && let Some(res) = check_ready(t)
    {
        dialogs.save_as = None;
        if let Some(path) = res {
            let mut d = Dialogs::default();
            save(&mut doc, &mut view, Some(path), &mut d);
        }
    }
    if let Some(t) = dialogs.simulation.as_mut()
        && let Some(res) = check_ready(t)
    {
        dialogs.simulation = None;
        match res {
            Ok(r) => dialogs.report = Some(r),
            Err(e) => view.message = Some(format!("simulation failed: {e}")),
        }
    }
    if let Some(t) = dialogs.import.as_mut()
        && let Some(res) = check_ready(t)
    {
        dialogs.import = None;
        if let Some(path) = res {
            match ObjMesh::load(&path) {
                Ok(m) => {
                    let name = doc.import(&path, m);
                    planning.generation += 1;
                    view.selected = Some(name);
                }
                Err(e) => view.message = Some(format!("could not import: {e}")),
            }
        }
    }
}

pub(super) fn update_title(
    doc: Res<Document>,
    mut windows: Query<&mut Window, With<PrimaryWindow>>,
) {
    if !doc.is_changed() {
        return;
    }
    if let Ok(mut w) = windows.single_mut() {
        let t = window_title(&doc.layout, doc.modified);
        if w.title != t {
            w.title = t;
        }
    }
}

pub(super) fn close_requests(
    mut requests: MessageReader<WindowCloseRequested>,
    doc: Res<Document>,
    mut view: ResMut<View>,
    mut exit: MessageWriter<AppExit>,
) {
    for _ in requests.read() {
        if doc.modified {
            view.confirm_quit = true;
        } else {
            exit.write(AppExit::Success);
        }
    }
}
