//! `driveway experiment`: scenarios × replications with confidence intervals, on all cores,
//! in shards for a cluster, and `experiment merge` to put the shards together.

use clap::{Args, Subcommand};
use driveway_core::error::{InputError, Result};
use driveway_core::experiment::{self as exp, Outcome, Shard};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct ExperimentArgs {
    #[command(subcommand)]
    pub command: Option<ExperimentCommand>,
    /// Experiment file (.toml): layout, until, warmup, replications, seed, [[factor]]s.
    #[arg(required = true)]
    pub file: Option<PathBuf>,
    /// Print the results as JSON.
    #[arg(long)]
    pub json: bool,
    /// Write the results as CSV, one row per scenario and KPI.
    #[arg(long, value_name = "FILE.csv")]
    pub csv: Option<PathBuf>,
    /// Threads to run on (default: all cores).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// Run only the K-th of N deterministic slices of the runs (needs --out).
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Folder to write this run's raw results to (shard-K-of-N.json) for `experiment merge`.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

#[derive(Subcommand, Debug)]
pub enum ExperimentCommand {
    /// Put the shards written by `--shard K/N --out DIR` together: the same result as the
    /// unsharded run.
    Merge(MergeArgs),
}

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// Folders (or shard files) holding shard-K-of-N.json files.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    #[arg(long)]
    pub json: bool,
    #[arg(long, value_name = "FILE.csv")]
    pub csv: Option<PathBuf>,
}

/// `K/N` with 1 <= K <= N.
fn parse_shard(s: &str) -> Result<(u32, u32)> {
    let bad = |m: String| InputError::arg("--shard", m);
    let (k, n) = s
        .split_once('/')
        .ok_or_else(|| bad(format!("'{s}' is not K/N (for example 2/8)")))?;
    let k: u32 = k
        .trim()
        .parse()
        .map_err(|_| bad(format!("'{k}' is not a whole number")))?;
    let n: u32 = n
        .trim()
        .parse()
        .map_err(|_| bad(format!("'{n}' is not a whole number")))?;
    if n == 0 || k == 0 || k > n {
        return Err(bad(format!(
            "{k}/{n}: K must be from 1 to N and N at least 1"
        )));
    }
    Ok((k, n))
}

pub fn run(a: &ExperimentArgs) -> Result<()> {
    if let Some(ExperimentCommand::Merge(m)) = &a.command {
        return merge(m);
    }
    let file = a.file.as_ref().expect("clap: required");
    let shard = a.shard.as_deref().map(parse_shard).transpose()?;
    if shard.is_some() && a.out.is_none() {
        return Err(InputError::arg(
            "--shard",
            "needs --out DIR to write its results to",
        ));
    }
    if shard.is_some() && a.csv.is_some() {
        return Err(InputError::arg(
            "--csv",
            "a shard holds part of the runs: write the CSV with `experiment merge`",
        ));
    }
    let jobs = match a.jobs {
        Some(0) => return Err(InputError::arg("--jobs", "must be at least 1")),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let t0 = Instant::now();
    let e = exp::Experiment::load(file)?;
    let prepared = exp::prepare(&e)?;
    let list = exp::run_list(&e, shard);
    let bar = super::progress(list.len() as u64, "experiment", a.json);
    let runs = exp::run(&e, &prepared, &list, jobs, &|| bar.inc(1));
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    if let Some(dir) = &a.out {
        let (k, n) = shard.unwrap_or((1, 1));
        let s = Shard {
            format: exp::SHARD_FORMAT.into(),
            shard: k,
            shards: n,
            experiment: exp::header(&e),
            scenario_factors: exp::scenario_factors(&e),
            runs: runs.clone(),
        };
        let path = write_shard(dir, &s)?;
        if shard.is_some() {
            if a.json {
                println!(
                    "{}",
                    serde_json::json!({"shard": k, "shards": n, "runs": s.runs.len(), "file": path.display().to_string()})
                );
            } else {
                println!(
                    "shard {k}/{n}: {} of {} runs in {secs:.1} s on {jobs} thread(s), written to {}",
                    s.runs.len(),
                    e.runs(),
                    path.display()
                );
            }
            return Ok(());
        }
    }
    let o = exp::outcome(exp::header(&e), exp::scenario_factors(&e), runs);
    let note = format!(
        "{} runs in {secs:.1} s on {jobs} thread(s), {} geometr{} planned",
        e.runs(),
        prepared.plans,
        if prepared.plans == 1 { "y" } else { "ies" }
    );
    report(&o, a.json, a.csv.as_deref(), &note)
}

fn write_shard(dir: &Path, s: &Shard) -> Result<PathBuf> {
    let fail = |m: String| InputError::arg("--out", m);
    std::fs::create_dir_all(dir)
        .map_err(|e| fail(format!("cannot make {}: {e}", dir.display())))?;
    let path = dir.join(format!("shard-{}-of-{}.json", s.shard, s.shards));
    let text = serde_json::to_string(s).expect("plain data");
    driveway_core::io::write_output(&path, text.as_bytes())
        .map_err(|e| fail(format!("cannot write {}: {e}", path.display())))?;
    Ok(path)
}

const MAX_SHARD_BYTES: u64 = 1 << 30;

fn merge(m: &MergeArgs) -> Result<()> {
    let mut files = Vec::new();
    for d in &m.dirs {
        if d.is_dir() {
            let entries = std::fs::read_dir(d)
                .map_err(|e| InputError::arg("DIR", format!("cannot read {}: {e}", d.display())))?;
            let mut found: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.starts_with("shard-") && n.ends_with(".json"))
                })
                .collect();
            if found.is_empty() {
                return Err(InputError::arg(
                    "DIR",
                    format!("{} holds no shard-K-of-N.json files", d.display()),
                ));
            }
            found.sort();
            files.extend(found);
        } else {
            files.push(d.clone());
        }
    }
    let mut shards = Vec::new();
    for f in files {
        let bytes = driveway_core::io::read_input(&f, "an experiment shard", MAX_SHARD_BYTES)?;
        let s: Shard = serde_json::from_slice(&bytes).map_err(|e| {
            InputError::file(&f, Some(e.line()), format!("not an experiment shard: {e}"))
        })?;
        shards.push((f, s));
    }
    let o = exp::merge(shards)?;
    let note = format!("{} runs merged", o.experiment.runs);
    report(&o, m.json, m.csv.as_deref(), &note)
}

fn report(o: &Outcome, json: bool, csv: Option<&Path>, note: &str) -> Result<()> {
    if let Some(path) = csv {
        driveway_core::io::write_output(path, exp::csv(o).as_bytes()).map_err(|e| {
            InputError::arg("--csv", format!("cannot write {}: {e}", path.display()))
        })?;
    }
    if json {
        println!("{}", serde_json::to_string_pretty(o).expect("plain data"));
    } else {
        print!("{}", table(o, note));
    }
    Ok(())
}

/// The scenarios side by side: one row per KPI, `mean ± ci95` per scenario.
pub fn table(o: &Outcome, note: &str) -> String {
    use std::fmt::Write as _;
    let h = &o.experiment;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "experiment {}: {} scenario(s) × {} replication(s) of {} s{}; {note}",
        h.file,
        h.scenarios,
        h.replications,
        h.until_s,
        if h.warmup_s > 0.0 {
            format!(", statistics after a {} s warm-up", h.warmup_s)
        } else {
            String::new()
        }
    );
    for i in 0..o.scenarios.len() {
        let f: Vec<String> = o
            .factors_of(i)
            .into_iter()
            .map(|(k, v)| match v {
                serde_json::Value::String(t) => format!("{k} = {t}"),
                other => format!("{k} = {other}"),
            })
            .collect();
        let _ = writeln!(
            s,
            "  S{}: {}",
            i + 1,
            if f.is_empty() {
                "the layout as it is".to_string()
            } else {
                f.join(", ")
            }
        );
    }
    let names: std::collections::BTreeSet<&String> =
        o.scenarios.iter().flat_map(|s| s.kpis.keys()).collect();
    let mut rows: Vec<Vec<String>> = Vec::new();
    let mut zero = 0;
    for name in names {
        let cells: Vec<Option<&exp::Summary>> =
            o.scenarios.iter().map(|s| s.kpis.get(name)).collect();
        if cells
            .iter()
            .all(|c| c.is_none_or(|k| k.mean == 0.0 && k.sd.unwrap_or(0.0) == 0.0))
        {
            zero += 1;
            continue;
        }
        let mut row = vec![name.clone()];
        row.extend(cells.iter().map(|c| match c {
            None => "-".to_string(),
            Some(k) => match k.ci95 {
                Some(h) => format!("{} ± {}", num(k.mean), num(h)),
                None => num(k.mean),
            },
        }));
        rows.push(row);
    }
    let mut head = vec!["KPI (mean ± 95 % CI)".to_string()];
    head.extend((1..=o.scenarios.len()).map(|i| format!("S{i}")));
    let widths: Vec<usize> = (0..head.len())
        .map(|c| {
            rows.iter()
                .map(|r| r[c].chars().count())
                .chain([head[c].chars().count()])
                .max()
                .unwrap_or(0)
        })
        .collect();
    let line = |r: &[String]| -> String {
        r.iter()
            .zip(&widths)
            .enumerate()
            .map(|(c, (x, w))| {
                let pad = w - x.chars().count();
                if c == 0 {
                    format!("{x}{}", " ".repeat(pad))
                } else {
                    format!("{}{x}", " ".repeat(pad))
                }
            })
            .collect::<Vec<_>>()
            .join("  ")
    };
    let _ = writeln!(s, "{}", line(&head));
    for r in &rows {
        let _ = writeln!(s, "{}", line(r));
    }
    if zero > 0 {
        let _ = writeln!(s, "({zero} KPI(s) that are 0 in every run left out)");
    }
    s
}

/// Three significant figures or so, no exponent for the values a factory has.
fn num(x: f64) -> String {
    let a = x.abs();
    if a >= 100.0 {
        format!("{x:.0}")
    } else if a >= 10.0 {
        format!("{x:.1}")
    } else if a >= 1.0 {
        format!("{x:.2}")
    } else {
        format!("{x:.3}")
    }
}
