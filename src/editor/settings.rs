//! The editor's own settings, kept between sessions in `$XDG_CONFIG_HOME/driveway/editor.toml`
//! (or `~/.config/...`): what the planner chose stays chosen.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, bevy::prelude::Resource)]
#[serde(default)]
pub struct Settings {
    /// Start the live simulation when a layout opens.
    pub autoplay: bool,
}

impl Default for Settings {
    fn default() -> Settings {
        Settings { autoplay: true }
    }
}

fn file() -> Option<PathBuf> {
    let base = std::env::var_os("XDG_CONFIG_HOME")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))?;
    Some(base.join("driveway").join("editor.toml"))
}

impl Settings {
    /// The saved settings; the defaults when there are none or they cannot be read (a bad
    /// file is not worth refusing to open the editor for: it says so in the log).
    pub fn load() -> Settings {
        let Some(path) = file() else {
            return Settings::default();
        };
        match std::fs::read_to_string(&path) {
            Ok(text) => toml::from_str(&text).unwrap_or_else(|e| {
                bevy::log::warn!("{}: {e}; using the default settings", path.display());
                Settings::default()
            }),
            Err(_) => Settings::default(),
        }
    }

    /// Writes them (atomically, the folder made if needed).
    pub fn save(&self) {
        let Some(path) = file() else { return };
        let text = toml::to_string(self).unwrap_or_default();
        let ok = path
            .parent()
            .is_some_and(|d| std::fs::create_dir_all(d).is_ok())
            && driveway_core::io::write_output(&path, text.as_bytes()).is_ok();
        if !ok {
            bevy::log::warn!("could not save the settings to {}", path.display());
        }
    }
}
