//! All integration tests in one binary so Bevy and friends link once.

mod check;
mod common;
mod ecs;
mod factory;
mod input;
mod meshes;
mod paths;
mod properties;
mod rects;
mod rules;
mod sim;
