//! The planning core's integration tests, in one binary (they build without Bevy).

mod check;
mod common;
mod experiments;
mod factory;
mod files;
mod formats;
mod input;
mod local;
mod meshes;
mod paths;
mod properties;
mod rects;
mod rules;
mod sim;
mod traffic;
mod zones;
