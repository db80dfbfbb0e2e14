//! The application's integration tests (ECS layer, CLI) in one binary so Bevy links once; the
//! planning core's tests live in `crates/driveway-core/tests`.

mod cli;
mod common;
mod ecs;
mod experiment;
mod fuzz;
