//! The experiment file: a layout, how long and how often to run it, and the factors whose
//! values make the scenarios. Every scenario's layout is built and checked when the file is
//! read, so a wrong field path or value is refused before anything runs.

use crate::error::{InputError, Result};
use crate::scene::Layout;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use toml::{Spanned, Value};

pub const MAX_EXPERIMENT_BYTES: u64 = 1 << 20;
pub const MAX_SCENARIOS: usize = 10_000;
pub const MAX_REPLICATIONS: i64 = 100_000;
/// Copies of one vehicle a fleet-size factor may ask for.
pub const MAX_COPIES: i64 = 100;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawExperiment {
    layout: Option<Spanned<String>>,
    layouts: Option<Spanned<Vec<String>>>,
    until: Spanned<f64>,
    warmup: Option<Spanned<f64>>,
    replications: Spanned<i64>,
    seed: Option<Spanned<i64>>,
    cell: Option<Spanned<f64>>,
    #[serde(default)]
    factor: Vec<RawFactor>,
    #[serde(default)]
    scenario: Vec<Spanned<toml::Table>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFactor {
    set: Spanned<String>,
    values: Spanned<Vec<Value>>,
}

/// Which scheduling policy a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PolicyKind {
    #[default]
    Nearest,
    Earliest,
    Fifo,
}

impl PolicyKind {
    pub fn parse(s: &str) -> Option<PolicyKind> {
        match s {
            "nearest" => Some(PolicyKind::Nearest),
            "earliest" => Some(PolicyKind::Earliest),
            "fifo" => Some(PolicyKind::Fifo),
            _ => None,
        }
    }

    pub fn make(self) -> Box<dyn crate::sim::Policy + Send> {
        match self {
            PolicyKind::Nearest => Box::new(crate::sim::NearestIdle),
            PolicyKind::Earliest => Box::new(crate::sim::EarliestCompletion),
            PolicyKind::Fifo => Box::new(crate::sim::Fifo),
        }
    }
}

/// What a factor sets.
#[derive(Debug, Clone, PartialEq)]
enum Target {
    /// A whole layout variant (a path relative to the experiment file).
    Layout,
    Policy,
    Traffic,
    DriveRound,
    /// Fleet size: the vehicle and as many copies as make the count.
    Count(String),
    /// A field of a `[[vehicle]]`, `[[station]]`, `[[connection]]` (named `from->to`),
    /// `[[zone]]` or `[[object]]`, by its name, then the field's path inside it.
    Field {
        table: &'static str,
        name: String,
        path: Vec<String>,
    },
}

const TABLES: [&str; 5] = ["vehicle", "station", "connection", "zone", "object"];

fn target(set: &str) -> std::result::Result<Target, String> {
    let parts: Vec<&str> = set.split('.').collect();
    match parts.as_slice() {
        ["layout"] => Ok(Target::Layout),
        ["policy"] => Ok(Target::Policy),
        ["traffic"] => Ok(Target::Traffic),
        ["drive_round"] => Ok(Target::DriveRound),
        ["vehicle", name, "count"] => Ok(Target::Count(name.to_string())),
        [kind, name, path @ ..] if !path.is_empty() && !name.is_empty() => {
            let Some(table) = TABLES.iter().find(|t| *t == kind) else {
                return Err(unknown(set));
            };
            if path.iter().any(|p| p.is_empty()) {
                return Err(unknown(set));
            }
            Ok(Target::Field {
                table,
                name: name.to_string(),
                path: path.iter().map(|p| p.to_string()).collect(),
            })
        }
        _ => Err(unknown(set)),
    }
}

fn unknown(set: &str) -> String {
    format!(
        "unknown field path '{set}': use layout, policy, traffic, drive_round, \
         vehicle.NAME.count, or vehicle|station|zone|object.NAME.FIELD, connection.FROM->TO.FIELD"
    )
}

/// Run settings a scenario may change besides the layout.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Settings {
    pub policy: PolicyKind,
    /// Overrides the layout's `traffic` when set.
    pub traffic: Option<bool>,
    pub drive_round: bool,
}

/// One scenario's layout, ready to plan and simulate.
#[derive(Debug, Clone)]
pub struct Variant {
    /// The layout the scenario simulates, copies of vehicles included.
    pub layout: Layout,
    /// Per copy made by a fleet-size factor: (copy's name, the original's name). Copies
    /// start beside the original's home (placed once its surface is known).
    pub copies: Vec<(String, String)>,
    pub settings: Settings,
}

impl Variant {
    /// The layout without the copies: what is planned (copies drive the original's surface).
    pub fn geometry(&self) -> Layout {
        let mut l = self.layout.clone();
        l.vehicles
            .retain(|v| !self.copies.iter().any(|(c, _)| *c == v.name));
        l
    }
}

#[derive(Debug, Clone)]
pub struct Factor {
    pub set: String,
    pub values: Vec<Value>,
}

#[derive(Debug, Clone)]
pub struct Scenario {
    /// (field path, value) in the file's order.
    pub factors: Vec<(String, Value)>,
    pub variant: Variant,
}

/// A read and checked experiment file.
#[derive(Debug, Clone)]
pub struct Experiment {
    pub file: PathBuf,
    pub until: f64,
    pub warmup: f64,
    pub replications: u32,
    pub seed: u64,
    /// Horizontal cell size of the driving surfaces (m).
    pub cell: f32,
    /// The factors of a full factorial; empty with a listed `[[scenario]]` set.
    pub factors: Vec<Factor>,
    pub scenarios: Vec<Scenario>,
    /// The layout files read, for the fingerprint.
    pub layouts: Vec<PathBuf>,
    /// Identifies the experiment: its file, its layouts' text and this program's version.
    pub fingerprint: String,
}

fn line_of(text: &str, offset: usize) -> usize {
    1 + text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
}

/// FNV-1a: stable across runs and machines, unlike the standard library's hasher.
pub(crate) fn fnv(h: &mut u64, bytes: &[u8]) {
    for &b in bytes {
        *h ^= b as u64;
        *h = h.wrapping_mul(0x100_0000_01b3);
    }
}

/// The FNV-1a basis with this program's version in it: shards of two versions never merge.
fn fingerprint_start() -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    fnv(&mut h, env!("CARGO_PKG_VERSION").as_bytes());
    h
}

impl Experiment {
    pub fn load(path: &Path) -> Result<Experiment> {
        let bytes = crate::io::read_input(path, "a TOML experiment", MAX_EXPERIMENT_BYTES)?;
        let text = String::from_utf8(bytes)
            .map_err(|_| InputError::file(path, None, "invalid UTF-8: not a TOML experiment"))?;
        Experiment::parse(&text, path)
    }

    pub fn parse(text: &str, path: &Path) -> Result<Experiment> {
        let err = |span: std::ops::Range<usize>, msg: String| {
            InputError::file(path, Some(line_of(text, span.start)), msg)
        };
        let raw: RawExperiment = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| line_of(text, s.start));
            InputError::file(path, line, e.message().trim().to_string())
        })?;
        let until = *raw.until.get_ref();
        if !(until.is_finite() && until > 0.0 && until <= 1e8) {
            return Err(err(
                raw.until.span(),
                format!("until: must be a positive number of seconds up to 1e8, got {until}"),
            ));
        }
        let warmup = match &raw.warmup {
            None => 0.0,
            Some(w) => {
                let v = *w.get_ref();
                if !(v.is_finite() && v >= 0.0 && v < until) {
                    return Err(err(
                        w.span(),
                        format!(
                            "warmup: must be at least 0 s and shorter than until ({until} s), got {v}"
                        ),
                    ));
                }
                v
            }
        };
        let reps = *raw.replications.get_ref();
        if !(1..=MAX_REPLICATIONS).contains(&reps) {
            return Err(err(
                raw.replications.span(),
                format!("replications: must be from 1 to {MAX_REPLICATIONS}, got {reps}"),
            ));
        }
        let seed = match &raw.seed {
            None => 1,
            Some(s) if *s.get_ref() >= 0 => *s.get_ref() as u64,
            Some(s) => {
                return Err(err(
                    s.span(),
                    format!("seed: must be 0 or more, got {}", s.get_ref()),
                ));
            }
        };
        let cell = match &raw.cell {
            None => 0.1,
            Some(c) => {
                let v = *c.get_ref();
                if !(v.is_finite() && (0.01..=1.0).contains(&v)) {
                    return Err(err(
                        c.span(),
                        format!("cell: must be from 0.01 to 1 m, got {v}"),
                    ));
                }
                v as f32
            }
        };
        let dir = path.parent().unwrap_or(Path::new("")).to_path_buf();
        // The base layouts: one, or a factor of whole variants.
        let (layout_values, layout_span) = match (&raw.layout, &raw.layouts) {
            (Some(l), None) => (vec![l.get_ref().clone()], l.span()),
            (None, Some(ls)) if !ls.get_ref().is_empty() => (ls.get_ref().clone(), ls.span()),
            (None, Some(ls)) => return Err(err(ls.span(), "layouts: give at least one".into())),
            (Some(l), Some(_)) => {
                return Err(err(
                    l.span(),
                    "give either layout or layouts, not both".into(),
                ));
            }
            (None, None) => {
                return Err(InputError::file(
                    path,
                    None,
                    "no layout: add layout = \"factory.toml\" (or layouts = [...])",
                ));
            }
        };
        let mut layouts: BTreeMap<String, Layout> = BTreeMap::new();
        let mut layout_files = Vec::new();
        let mut read_layout = |name: &str, span: std::ops::Range<usize>| -> Result<()> {
            if !layouts.contains_key(name) {
                let file = dir.join(name);
                let l = Layout::load(&file)
                    .map_err(|e| err(span.clone(), format!("layout '{name}': {e}")))?;
                if l.stations.is_empty() || l.connections.is_empty() {
                    return Err(err(
                        span,
                        format!(
                            "layout '{name}': no [[station]] or [[connection]] entries to simulate"
                        ),
                    ));
                }
                layout_files.push(file);
                layouts.insert(name.to_string(), l);
            }
            Ok(())
        };
        for l in &layout_values {
            read_layout(l, layout_span.clone())?;
        }
        // Factors.
        let mut factors: Vec<(Factor, std::ops::Range<usize>)> = Vec::new();
        if raw.layouts.is_some() {
            factors.push((
                Factor {
                    set: "layout".into(),
                    values: layout_values
                        .iter()
                        .map(|v| Value::String(v.clone()))
                        .collect(),
                },
                layout_span.clone(),
            ));
        }
        for f in &raw.factor {
            let set = f.set.get_ref().trim().to_string();
            target(&set).map_err(|m| err(f.set.span(), format!("factor set: {m}")))?;
            if factors.iter().any(|(g, _)| g.set == set) {
                return Err(err(
                    f.set.span(),
                    format!("factor set: '{set}' is given twice"),
                ));
            }
            if f.values.get_ref().is_empty() {
                return Err(err(
                    f.values.span(),
                    format!("factor '{set}': values is empty"),
                ));
            }
            if set == "layout" {
                for v in f.values.get_ref() {
                    let Value::String(name) = v else {
                        return Err(err(
                            f.values.span(),
                            format!("factor 'layout': {v} is not a layout file name"),
                        ));
                    };
                    read_layout(name, f.values.span())?;
                }
            }
            factors.push((
                Factor {
                    set,
                    values: f.values.get_ref().clone(),
                },
                f.values.span(),
            ));
        }
        if !raw.scenario.is_empty() && !raw.factor.is_empty() {
            return Err(err(
                raw.scenario[0].span(),
                "give either [[factor]] entries (a full factorial) or [[scenario]] entries, not both".into(),
            ));
        }
        // Scenarios: the listed ones, or every combination of the factors' values.
        // Each scenario's (field path, value) list, and the span to blame for it.
        type Listed = (Vec<(String, Value)>, std::ops::Range<usize>);
        let mut listed: Vec<Listed> = Vec::new();
        if raw.scenario.is_empty() {
            let count = factors
                .iter()
                .try_fold(1usize, |n, (f, _)| n.checked_mul(f.values.len()))
                .filter(|&n| n <= MAX_SCENARIOS)
                .ok_or_else(|| {
                    InputError::file(
                        path,
                        None,
                        format!("the factors make more than {MAX_SCENARIOS} scenarios"),
                    )
                })?;
            for i in 0..count {
                // The last factor varies fastest.
                let mut rest = i;
                let mut set = vec![(String::new(), Value::Boolean(false)); factors.len()];
                for (k, (f, _)) in factors.iter().enumerate().rev() {
                    set[k] = (f.set.clone(), f.values[rest % f.values.len()].clone());
                    rest /= f.values.len();
                }
                let span = factors.first().map(|(_, s)| s.clone()).unwrap_or(0..0);
                listed.push((set, span));
            }
        } else {
            if raw.scenario.len() > MAX_SCENARIOS {
                return Err(err(
                    raw.scenario[MAX_SCENARIOS].span(),
                    format!("more than {MAX_SCENARIOS} scenarios"),
                ));
            }
            for s in &raw.scenario {
                let mut set = Vec::new();
                flatten(s.get_ref(), "", &mut set);
                for (k, v) in &set {
                    target(k).map_err(|m| err(s.span(), format!("[[scenario]]: {m}")))?;
                    if k == "layout" {
                        let Value::String(name) = v else {
                            return Err(err(
                                s.span(),
                                format!("[[scenario]] layout: {v} is not a layout file name"),
                            ));
                        };
                        read_layout(name, s.span())?;
                    }
                }
                listed.push((set, s.span()));
            }
        }
        let base_name = layout_values[0].clone();
        let mut scenarios = Vec::with_capacity(listed.len());
        for (set, span) in listed {
            let name = set
                .iter()
                .find(|(k, _)| k == "layout")
                .and_then(|(_, v)| v.as_str().map(str::to_string))
                .unwrap_or_else(|| base_name.clone());
            let base = &layouts[&name];
            let sets: Vec<(String, Value)> =
                set.iter().filter(|(k, _)| k != "layout").cloned().collect();
            let variant = variant(base, &sets).map_err(|(k, m)| {
                // The line of the factor that failed, where it is one.
                let at = factors
                    .iter()
                    .find(|(f, _)| f.set == k)
                    .map(|(_, s)| s.clone())
                    .unwrap_or(span.clone());
                err(at, m)
            })?;
            scenarios.push(Scenario {
                factors: set,
                variant,
            });
        }
        let mut h = fingerprint_start();
        fnv(&mut h, text.as_bytes());
        for f in &layout_files {
            fnv(&mut h, &std::fs::read(f).unwrap_or_default());
        }
        Ok(Experiment {
            file: path.to_path_buf(),
            until,
            warmup,
            replications: reps as u32,
            seed,
            cell,
            factors: factors.into_iter().map(|(f, _)| f).collect(),
            scenarios,
            layouts: layout_files,
            fingerprint: format!("{h:016x}"),
        })
    }

    /// Replications of `layout` as it is: one scenario, no factors (the editor's sweep of
    /// the open layout).
    pub fn of_layout(
        layout: &Layout,
        until: f64,
        warmup: f64,
        replications: u32,
        seed: u64,
    ) -> Result<Experiment> {
        let bad = |m: String| InputError::file(&layout.path, None, m);
        if !(until.is_finite() && until > 0.0 && (0.0..until).contains(&warmup)) {
            return Err(bad(format!(
                "a run of {until} s with a warm-up of {warmup} s"
            )));
        }
        if replications == 0 {
            return Err(bad("replications must be at least 1".into()));
        }
        let variant = variant(layout, &[]).map_err(|(_, m)| bad(m))?;
        let mut h = fingerprint_start();
        fnv(
            &mut h,
            toml::to_string(layout).unwrap_or_default().as_bytes(),
        );
        Ok(Experiment {
            file: layout.path.clone(),
            until,
            warmup,
            replications,
            seed,
            cell: 0.1,
            factors: Vec::new(),
            scenarios: vec![Scenario {
                factors: Vec::new(),
                variant,
            }],
            layouts: vec![layout.path.clone()],
            fingerprint: format!("{h:016x}"),
        })
    }

    pub fn runs(&self) -> usize {
        self.scenarios.len() * self.replications as usize
    }
}

/// A `[[scenario]]` table as field paths: dotted keys (`vehicle.fl.speed = 2`) and quoted
/// ones (`"vehicle.fl.speed" = 2`) alike, down to a table's field.
fn flatten(t: &toml::Table, prefix: &str, out: &mut Vec<(String, Value)>) {
    for (k, v) in t {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        let depth = key.split('.').count();
        let top = key.split('.').next().unwrap_or("");
        let deeper = TABLES.contains(&top) && depth < 3;
        match v {
            Value::Table(inner) if deeper => flatten(inner, &key, out),
            _ => out.push((key, v.clone())),
        }
    }
}

/// The layout with `sets` applied; on failure the field path that failed and why.
pub fn variant(
    base: &Layout,
    sets: &[(String, Value)],
) -> std::result::Result<Variant, (String, String)> {
    let mut settings = Settings {
        drive_round: true,
        ..Settings::default()
    };
    let mut doc = toml::Table::try_from(base)
        .map_err(|e| (String::new(), format!("the layout cannot be edited: {e}")))?;
    let mut counts: Vec<(String, i64)> = Vec::new();
    for (set, value) in sets {
        let fail = |m: String| (set.clone(), format!("{set} = {value}: {m}"));
        match target(set).map_err(|m| (set.clone(), m))? {
            Target::Layout => {}
            Target::Policy => {
                settings.policy = value.as_str().and_then(PolicyKind::parse).ok_or_else(|| {
                    fail("policy is one of \"nearest\", \"earliest\", \"fifo\"".into())
                })?;
            }
            Target::Traffic => {
                settings.traffic = Some(
                    value
                        .as_bool()
                        .ok_or_else(|| fail("traffic is true or false".into()))?,
                );
            }
            Target::DriveRound => {
                settings.drive_round = value
                    .as_bool()
                    .ok_or_else(|| fail("drive_round is true or false".into()))?;
            }
            Target::Count(name) => {
                let n = value
                    .as_integer()
                    .filter(|n| (1..=MAX_COPIES).contains(n))
                    .ok_or_else(|| {
                        fail(format!(
                            "a fleet size is a whole number from 1 to {MAX_COPIES}"
                        ))
                    })?;
                if !base.vehicles.iter().any(|v| v.name == name) {
                    return Err(fail(no_such("vehicle", &name, base)));
                }
                counts.push((name, n));
            }
            Target::Field { table, name, path } => {
                let entry = entry_mut(&mut doc, table, &name)
                    .ok_or_else(|| fail(no_such(table, &name, base)))?;
                let (last, parents) = path.split_last().expect("a field path");
                let mut at = entry;
                for p in parents {
                    at = at
                        .entry(p.clone())
                        .or_insert_with(|| Value::Table(toml::Table::new()))
                        .as_table_mut()
                        .ok_or_else(|| fail(format!("'{p}' is not a table")))?;
                }
                at.insert(last.clone(), value.clone());
            }
        }
    }
    // Fleet sizes: copies named NAME_2, NAME_3, ..., serving what the original serves.
    let mut copies = Vec::new();
    for (name, n) in &counts {
        let set = format!("vehicle.{name}.count");
        let original = entry_mut(&mut doc, "vehicle", name)
            .expect("checked above")
            .clone();
        for k in 2..=*n {
            let copy = format!("{name}_{k}");
            if base.vehicles.iter().any(|v| v.name == copy) {
                let m = format!("{set}: the copy's name '{copy}' is taken by another vehicle");
                return Err((set, m));
            }
            let mut t = original.clone();
            t.insert("name".into(), Value::String(copy.clone()));
            if let Some(Value::Array(vs)) = doc.get_mut("vehicle") {
                vs.push(Value::Table(t));
            }
            if let Some(Value::Array(cs)) = doc.get_mut("connection") {
                for c in cs.iter_mut().filter_map(Value::as_table_mut) {
                    if let Some(Value::Array(list)) = c.get_mut("vehicles")
                        && list.iter().any(|v| v.as_str() == Some(name))
                    {
                        list.push(Value::String(copy.clone()));
                    }
                }
            }
            copies.push((copy, name.clone()));
        }
    }
    // Read back as a layout file is read, with all its checks.
    let text = toml::to_string(&doc)
        .map_err(|e| (String::new(), format!("the layout cannot be written: {e}")))?;
    let layout = Layout::parse(&text, &base.path).map_err(|e| {
        let m = match e {
            InputError::File { message, .. } => message,
            other => other.to_string(),
        };
        let culprit = sets.last().map(|(k, _)| k.clone()).unwrap_or_default();
        let what = sets
            .iter()
            .map(|(k, v)| format!("{k} = {v}"))
            .collect::<Vec<_>>()
            .join(", ");
        (culprit, format!("with {what}: {m}"))
    })?;
    let culprit = || sets.last().map(|(k, _)| k.clone()).unwrap_or_default();
    let vehicles =
        crate::transport::sim_vehicles(&layout).map_err(|e| (culprit(), e.to_string()))?;
    crate::sim::Model::new(
        layout.stations.clone(),
        layout.connections.clone(),
        vehicles,
    )
    .map_err(|e| (culprit(), e.to_string()))?;
    Ok(Variant {
        layout,
        copies,
        settings,
    })
}

fn no_such(table: &str, name: &str, l: &Layout) -> String {
    let names: Vec<String> = match table {
        "vehicle" => l.vehicles.iter().map(|v| v.name.clone()).collect(),
        "station" => l.stations.iter().map(|v| v.name.clone()).collect(),
        "connection" => l
            .connections
            .iter()
            .map(|c| format!("{}->{}", c.from, c.to))
            .collect(),
        "zone" => l.zones.iter().map(|z| z.name.clone()).collect(),
        _ => l.objects.iter().map(|o| o.name.clone()).collect(),
    };
    format!(
        "no {table} '{name}' in {} (there: {})",
        l.path.display(),
        if names.is_empty() {
            "none".to_string()
        } else {
            names.join(", ")
        }
    )
}

/// The `[[table]]` entry named `name` (a connection by `from->to`).
fn entry_mut<'a>(doc: &'a mut toml::Table, table: &str, name: &str) -> Option<&'a mut toml::Table> {
    let list = doc.get_mut(table)?.as_array_mut()?;
    list.iter_mut().filter_map(Value::as_table_mut).find(|t| {
        if table == "connection" {
            let from = t.get("from").and_then(Value::as_str).unwrap_or("");
            let to = t.get("to").and_then(Value::as_str).unwrap_or("");
            format!("{from}->{to}") == name
        } else {
            t.get("name").and_then(Value::as_str) == Some(name)
        }
    })
}
