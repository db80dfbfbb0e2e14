//! Driveway, the application: the Bevy ECS layer over the planning core
//! ([`driveway_core`], which never imports Bevy), the editor's view layer and the headless CLI.

pub mod cli;
pub mod ecs;
pub mod editor;
