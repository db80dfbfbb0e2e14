//! All integration tests in one binary so Bevy and friends link once.

mod common;
mod input;
mod meshes;
mod properties;
mod rects;
mod rules;
