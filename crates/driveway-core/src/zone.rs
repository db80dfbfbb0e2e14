//! Traffic zones of a layout (`[[zone]]`): regions of the floor with a rule for some or all
//! vehicles. A forbidden zone takes its cells off those vehicles' driving surfaces; one-way
//! and speed-limit zones ("lanes") give each surface cell inside them a [`LaneRule`] that the
//! path search follows.

use glam::{DVec2, DVec3, Vec2};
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

    /// Its extent over the ground, (min x, min z) to (max x, max z); `None` when it has no
    /// shape.
    pub fn ground_box(&self) -> Option<(DVec2, DVec2)> {
        if let (Some(lo), Some(hi)) = (self.min, self.max) {
            return Some((DVec2::new(lo[0], lo[2]), DVec2::new(hi[0], hi[2])));
        }
        let poly = self.polygon.as_ref().filter(|p| !p.is_empty())?;
        let (lo, hi) = poly
            .iter()
            .fold((DVec2::INFINITY, DVec2::NEG_INFINITY), |(lo, hi), &c| {
                (lo.min(DVec2::from(c)), hi.max(DVec2::from(c)))
            });
        Some((lo, hi))
    }

    /// The same zone moved by (dx, dz) over the floor: box corners or polygon corners alike.
    pub fn shifted(&self, dx: f64, dz: f64) -> Zone {
        let mut z = self.clone();
        for c in [&mut z.min, &mut z.max].into_iter().flatten() {
            c[0] += dx;
            c[2] += dz;
        }
        for c in z.polygon.iter_mut().flatten() {
            c[0] += dx;
            c[1] += dz;
        }
        z
    }

    /// Whether it carries a rule for motion (one-way or a speed limit).
    pub fn is_lane(&self) -> bool {
        !self.forbidden && (self.direction.is_some() || self.speed_limit.is_some())
    }

    /// The parts of segment a-b inside the zone, as parameter intervals of [0, 1].
    pub fn clip(&self, a: DVec3, b: DVec3) -> Vec<[f64; 2]> {
        let d = b - a;
        // Slab of one axis: where lo <= a + t d <= hi.
        let slab = |lo: f64, hi: f64, a: f64, d: f64, t: &mut [f64; 2]| {
            if d.abs() < 1e-15 {
                if a < lo || a > hi {
                    *t = [1.0, 0.0];
                }
            } else {
                let (u, v) = ((lo - a) / d, (hi - a) / d);
                t[0] = t[0].max(u.min(v));
                t[1] = t[1].min(u.max(v));
            }
        };
        let mut t = [0.0f64, 1.0];
        if let (Some(lo), Some(hi)) = (self.min, self.max) {
            for i in 0..3 {
                slab(lo[i], hi[i], a[i], d[i], &mut t);
            }
            return if t[0] < t[1] { vec![t] } else { Vec::new() };
        }
        let (Some(poly), Some([y0, y1])) = (&self.polygon, self.y) else {
            return Vec::new();
        };
        slab(y0, y1, a.y, d.y, &mut t);
        if t[0] >= t[1] {
            return Vec::new();
        }
        // Cut at every polygon edge crossing, keep the pieces whose middle is inside.
        let mut cuts = vec![t[0], t[1]];
        let (p, q) = (DVec2::new(a.x, a.z), DVec2::new(d.x, d.z));
        for (i, c) in poly.iter().enumerate() {
            let (e0, e1) = (DVec2::from(*c), DVec2::from(poly[(i + 1) % poly.len()]));
            let e = e1 - e0;
            let den = q.perp_dot(e);
            if den.abs() < 1e-15 {
                continue;
            }
            let s = (e0 - p).perp_dot(e) / den;
            let u = (e0 - p).perp_dot(q) / den;
            if s > t[0] && s < t[1] && (0.0..=1.0).contains(&u) {
                cuts.push(s);
            }
        }
        cuts.sort_by(f64::total_cmp);
        let mut out: Vec<[f64; 2]> = Vec::new();
        for w in cuts.windows(2) {
            if w[1] - w[0] < 1e-12 || !self.contains(a + d * ((w[0] + w[1]) * 0.5)) {
                continue;
            }
            match out.last_mut() {
                Some(last) if (last[1] - w[0]).abs() < 1e-12 => last[1] = w[1],
                _ => out.push([w[0], w[1]]),
            }
        }
        out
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

/// Most lanes one vehicle may have: a cell's set of lanes is a 64-bit mask.
pub const MAX_LANES: usize = 64;

/// A layout vehicle's class with the zones among `zones` that apply to it.
pub fn class_in(v: &crate::scene::LayoutVehicle, zones: &[Zone]) -> crate::vehicle::VehicleClass {
    let mut c = v.vehicle_class();
    let applies = |z: &&Zone| z.applies_to(&v.name, v.class.name());
    c.no_go = zones
        .iter()
        .filter(|z| z.forbidden)
        .filter(applies)
        .cloned()
        .collect();
    c.lanes = zones
        .iter()
        .filter(|z| z.is_lane())
        .filter(applies)
        .take(MAX_LANES)
        .cloned()
        .collect();
    c
}

/// The rule of motion on a surface cell: what the lanes containing it ask.
#[derive(Debug, Clone, PartialEq)]
pub struct LaneRule {
    /// Time per metre against the vehicle's own speed (1 outside speed limits).
    pub slowness: f32,
    /// Unit (x, z) directions no motion may have a component against.
    pub one_way: Vec<Vec2>,
    /// The lanes' names, for messages.
    pub zones: Vec<String>,
}

impl LaneRule {
    pub fn free() -> LaneRule {
        LaneRule {
            slowness: 1.0,
            one_way: Vec::new(),
            zones: Vec::new(),
        }
    }

    /// Whether a motion along the (x, z) displacement `d` obeys the one-way directions.
    pub fn allows(&self, d: Vec2) -> bool {
        let tol = 1e-4 * d.length();
        self.one_way.iter().all(|w| w.dot(d) >= -tol)
    }

    /// The rule of the lanes in `mask` (bit i: `lanes[i]`) for a vehicle of `speed` m/s.
    pub fn of(lanes: &[Zone], mask: u64, speed: f32) -> LaneRule {
        let mut r = LaneRule::free();
        for (i, z) in lanes.iter().enumerate() {
            if mask & (1 << i) == 0 {
                continue;
            }
            r.zones.push(z.name.clone());
            if let Some(v) = z.speed_limit
                && (v as f32) < speed
            {
                r.slowness = r.slowness.max(speed / v as f32);
            }
            if let Some([x, z]) = z.direction {
                r.one_way.push(Vec2::new(x as f32, z as f32).normalize());
            }
        }
        r
    }
}

/// The lane rule of every span of a driving surface.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LaneMap {
    /// Per span, its rule's index in `rules`; empty when the vehicle has no lanes.
    pub rule_of: Vec<u16>,
    /// `rules[0]` is the free rule.
    pub rules: Vec<LaneRule>,
}

impl LaneMap {
    pub fn rule(&self, span: usize) -> u16 {
        self.rule_of.get(span).copied().unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.rules.len() <= 1
    }

    /// Whether any rule is one-way: the search graph is directed.
    pub fn directed(&self) -> bool {
        self.rules.iter().any(|r| !r.one_way.is_empty())
    }
}
