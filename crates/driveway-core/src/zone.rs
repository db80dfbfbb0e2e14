//! Traffic zones of a layout (`[[zone]]`): regions of the floor with a rule for some or all
//! vehicles. A forbidden zone takes its cells off those vehicles' driving surfaces.
//! (One-way directions and speed limits are read and checked here; the path search does not
//! follow them yet.)

use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

/// A `[[zone]]` of the layout: a world box, or a polygon in (x, z) between two heights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Zone {
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<[f64; 3]>,
    /// Instead of `min`/`max`: corners in (x, z), with `y = [low, high]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub polygon: Option<Vec<[f64; 2]>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y: Option<[f64; 2]>,
    /// One-way: travel only along this (x, z) direction.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction: Option<[f64; 2]>,
    /// m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_limit: Option<f64>,
    /// No entry.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub forbidden: bool,
    /// Vehicle names or class names the zone applies to; all vehicles when empty.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub vehicles: Vec<String>,
}

impl Zone {
    /// Whether the world point lies in the zone (its boundary included).
    pub fn contains(&self, p: DVec3) -> bool {
        if let (Some(lo), Some(hi)) = (self.min, self.max) {
            return (0..3).all(|i| lo[i] <= p[i] && p[i] <= hi[i]);
        }
        let (Some(poly), Some([y0, y1])) = (&self.polygon, self.y) else {
            return false;
        };
        if p.y < y0 || p.y > y1 {
            return false;
        }
        // Even-odd rule on the (x, z) corners.
        let q = DVec2::new(p.x, p.z);
        let mut inside = false;
        for (i, a) in poly.iter().enumerate() {
            let b = poly[(i + 1) % poly.len()];
            let (a, b) = (DVec2::from(*a), DVec2::from(b));
            if (a.y > q.y) != (b.y > q.y) && q.x < a.x + (q.y - a.y) / (b.y - a.y) * (b.x - a.x) {
                inside = !inside;
            }
        }
        inside
    }

    /// Whether the zone's rules apply to the vehicle `name` of class `class`.
    pub fn applies_to(&self, name: &str, class: &str) -> bool {
        self.vehicles.is_empty() || self.vehicles.iter().any(|v| v == name || v == class)
    }

    /// What is wrong, as (field, what); `known` tells whether a vehicle or class name exists.
    pub fn check(&self, known: impl Fn(&str) -> bool) -> Result<(), (&'static str, String)> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        match (self.min, self.max, &self.polygon, self.y) {
            (Some(lo), Some(hi), None, None) => {
                if !finite(&lo) || !finite(&hi) {
                    return Err(("min", "min and max must be finite".into()));
                }
                if let Some(i) = (0..3).find(|&i| lo[i] >= hi[i]) {
                    let axis = ["x", "y", "z"][i];
                    return Err((
                        "max",
                        format!("the box is empty: {axis} from {} to {}", lo[i], hi[i]),
                    ));
                }
            }
            (None, None, Some(poly), Some([y0, y1])) => {
                if poly.len() < 3 {
                    return Err(("polygon", format!("{} corners, needs 3", poly.len())));
                }
                if !poly.iter().all(|c| finite(c)) || !finite(&[y0, y1]) {
                    return Err(("polygon", "corners and y must be finite".into()));
                }
                if y0 >= y1 {
                    return Err(("y", format!("empty: from {y0} to {y1}")));
                }
                let area: f64 = poly
                    .iter()
                    .zip(poly.iter().cycle().skip(1))
                    .map(|(a, b)| a[0] * b[1] - b[0] * a[1])
                    .sum();
                if area.abs() < 1e-9 {
                    return Err(("polygon", "encloses no area".into()));
                }
            }
            _ => {
                return Err(("min", "give either min and max, or polygon and y".into()));
            }
        }
        if let Some(d) = self.direction
            && !(finite(&d) && (d[0] * d[0] + d[1] * d[1]) > 1e-12)
        {
            return Err(("direction", format!("{d:?} is no direction")));
        }
        if let Some(v) = self.speed_limit
            && !(v.is_finite() && v > 0.0)
        {
            return Err(("speed_limit", format!("{v} is not a speed > 0 m/s")));
        }
        if let Some(v) = self.vehicles.iter().find(|v| !known(v)) {
            return Err(("vehicles", format!("no vehicle or class is called '{v}'")));
        }
        Ok(())
    }
}

/// A layout vehicle's class with the forbidden zones among `zones` that apply to it.
pub fn class_in(v: &crate::scene::LayoutVehicle, zones: &[Zone]) -> crate::vehicle::VehicleClass {
    let mut c = v.vehicle_class();
    c.no_go = zones
        .iter()
        .filter(|z| z.forbidden && z.applies_to(&v.name, v.class.name()))
        .cloned()
        .collect();
    c
}
