//! Driveway's planning core: where forklifts, AGVs, workers and packets can move in a factory
//! layout, computed from the layout's own 3D geometry, and the material flow that uses it.
//!
//! Plain Rust over glam types, in pure synchronous stages over plain data:
//! [`scene`] -> [`voxel`] -> [`surface`] -> [`rects`] -> [`path`], run together by
//! [`pipeline`]; [`local_update`] keeps such a plan up to date edit by edit; [`transport`] turns paths into the travel times of the [`sim`]ulation, and
//! [`document`] is the edited layout with its undo history. This crate never depends on Bevy
//! (its manifest has no Bevy dependency, so the compiler enforces it).

pub mod document;
pub mod error;
pub mod experiment;
pub mod factory;
pub mod io;
pub mod local_update;
mod order;
pub mod path;
pub mod pipeline;
pub mod rects;
pub mod scene;
pub mod sim;
pub mod surface;
pub mod transport;
pub mod vehicle;
pub mod voxel;
pub mod zone;
