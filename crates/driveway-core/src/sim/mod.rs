//! Material-flow simulation (paper section 5): a discrete-event engine whose motion-planning
//! blocks move tokens between stations with a pool of vehicles under a global scheduler.
//! Plain Rust: travel times come from a [`Travel`] model (real paths in the CLI and editor,
//! fixed distances in tests).

use crate::order::TotalOrd;
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap, VecDeque};
use std::sync::Arc;

mod engine;
mod give_way;
mod model;
mod policy;
mod report;
mod traffic;

pub use engine::*;
pub use model::*;
pub use policy::*;
pub use report::*;
pub use traffic::*;
