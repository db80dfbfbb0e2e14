//! Vehicle classes: the dimensions and limits that decide where something can drive.

use crate::error::{InputError, Result};
use serde::{Deserialize, Serialize};

/// Which way is up for a class. `NegY` (`up = "-y"`) mirrors the scene so ceiling cranes and hanging
/// conveyors run on the undersides of rails and ceilings (paper section 9).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, Hash)]
#[serde(rename_all = "lowercase")]
pub enum Up {
    #[default]
    #[serde(alias = "+y", alias = "y")]
    PosY,
    #[serde(alias = "-y")]
    NegY,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Hash)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    Forklift,
    Agv,
    Worker,
    Packet,
    Crane,
}

impl Preset {
    pub const ALL: [Preset; 5] = [
        Preset::Forklift,
        Preset::Agv,
        Preset::Worker,
        Preset::Packet,
        Preset::Crane,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Preset::Forklift => "forklift",
            Preset::Agv => "agv",
            Preset::Worker => "worker",
            Preset::Packet => "packet",
            Preset::Crane => "crane",
        }
    }

    pub fn parse(s: &str) -> Option<Preset> {
        Preset::ALL.into_iter().find(|p| p.name() == s)
    }

    /// Realistic defaults: a counterbalance forklift with lowered mast, a low under-ride AGV,
    /// a walking person, a parcel on a belt, a bridge-crane trolley hanging below its rail.
    pub fn class(self) -> VehicleClass {
        let (height, width, length, max_slope_deg, max_step, speed, up) = match self {
            Preset::Forklift => (2.1, 1.2, 2.2, 10.0, 0.03, 2.0, Up::PosY),
            Preset::Agv => (0.5, 0.8, 1.2, 4.0, 0.01, 1.0, Up::PosY),
            Preset::Worker => (1.9, 0.6, 0.4, 30.0, 0.25, 1.3, Up::PosY),
            Preset::Packet => (0.3, 0.3, 0.4, 20.0, 0.01, 0.5, Up::PosY),
            Preset::Crane => (1.5, 0.4, 0.6, 2.0, 0.01, 0.8, Up::NegY),
        };
        VehicleClass {
            name: self.name().to_string(),
            preset: self,
            height,
            width,
            length,
            max_slope_deg,
            max_step,
            speed,
            up,
            no_go: Vec::new(),
            lanes: Vec::new(),
        }
    }
}

/// Everything the surface computation needs to know about a vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleClass {
    pub name: String,
    pub preset: Preset,
    /// Free height needed above the floor (m).
    pub height: f32,
    /// Footprint width (m); the clearance radius is half of it.
    pub width: f32,
    pub length: f32,
    pub max_slope_deg: f32,
    /// Highest step it can climb or descend (m).
    pub max_step: f32,
    /// Travel speed (m/s).
    pub speed: f32,
    pub up: Up,
    /// Forbidden zones that apply to it: their cells are not on its surface.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub no_go: Vec<crate::zone::Zone>,
    /// One-way and speed-limit zones that apply to it.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lanes: Vec<crate::zone::Zone>,
}

/// Optional per-field overrides of a preset (from the command line or a layout).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct VehicleOverrides {
    pub height: Option<f32>,
    pub width: Option<f32>,
    pub length: Option<f32>,
    pub max_slope_deg: Option<f32>,
    pub max_step: Option<f32>,
    pub speed: Option<f32>,
    pub up: Option<Up>,
}

impl VehicleClass {
    pub fn radius(&self) -> f32 {
        self.width * 0.5
    }

    pub fn apply(mut self, o: &VehicleOverrides) -> Self {
        if let Some(v) = o.height {
            self.height = v;
        }
        if let Some(v) = o.width {
            self.width = v;
        }
        if let Some(v) = o.length {
            self.length = v;
        }
        if let Some(v) = o.max_slope_deg {
            self.max_slope_deg = v;
        }
        if let Some(v) = o.max_step {
            self.max_step = v;
        }
        if let Some(v) = o.speed {
            self.speed = v;
        }
        if let Some(v) = o.up {
            self.up = v;
        }
        self
    }

    /// Checks every field; the error names the offending field as `field` (the caller
    /// wraps it with the file/line or the command-line flag).
    pub fn validate(&self) -> std::result::Result<(), (&'static str, String)> {
        let positive = |name: &'static str, v: f32, max: f32| {
            if !v.is_finite() || v <= 0.0 || v > max {
                Err((name, format!("must be a number in (0, {max}] m, got {v}")))
            } else {
                Ok(())
            }
        };
        positive("height", self.height, 100.0)?;
        positive("width", self.width, 100.0)?;
        positive("length", self.length, 100.0)?;
        if !self.max_slope_deg.is_finite() || !(0.0..=90.0).contains(&self.max_slope_deg) {
            return Err((
                "max_slope_deg",
                format!(
                    "must be between 0 and 90 degrees, got {}",
                    self.max_slope_deg
                ),
            ));
        }
        if !self.max_step.is_finite() || !(0.0..=10.0).contains(&self.max_step) {
            return Err((
                "max_step",
                format!("must be between 0 and 10 m, got {}", self.max_step),
            ));
        }
        if !self.speed.is_finite() || self.speed <= 0.0 || self.speed > 100.0 {
            return Err((
                "speed",
                format!("must be a number in (0, 100] m/s, got {}", self.speed),
            ));
        }
        Ok(())
    }

    /// Validates and turns the failure into an argument error (`--height` etc.).
    pub fn validated_arg(self) -> Result<Self> {
        self.validate().map_err(|(field, msg)| {
            let flag = match field {
                "max_slope_deg" => "--max-slope".to_string(),
                other => format!("--{}", other.replace('_', "-")),
            };
            InputError::arg(flag, msg)
        })?;
        Ok(self)
    }
}
