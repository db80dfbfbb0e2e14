//! Driveway: where forklifts, AGVs, workers and packets can move in a factory layout,
//! computed from the layout's own 3D geometry.
//!
//! The planning core is plain Rust over glam types and runs as pure stages:
//! [`scene`] -> [`voxel`] -> [`surface`] -> [`rects`]. It never imports Bevy.

pub mod cli;
pub mod demo;
pub mod ecs;
pub mod editor;
pub mod error;
pub mod factory;
pub mod flat;
pub mod geom;
pub mod io;
pub mod path;
pub mod pipeline;
pub mod rects;
pub mod scene;
pub mod sim;
pub mod surface;
pub mod transport;
pub mod vehicle;
pub mod voxel;
