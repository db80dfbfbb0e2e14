//! `driveway simulate`: the layout's material flow on real paths, and its statistics.

use clap::{Args, ValueEnum};
use driveway_core::error::{InputError, Result};
use driveway_core::pipeline::ms;
use driveway_core::voxel::Resolution;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

/// `--policy`: which waiting job goes to which idle vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PolicyArg {
    /// The oldest job to the idle vehicle that reaches it soonest.
    Nearest,
    /// The job and vehicle pair that finishes first.
    Earliest,
    /// The oldest job to the first idle vehicle allowed to serve it.
    Fifo,
}

/// `--traffic`: whether vehicles see each other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OnOff {
    On,
    Off,
}

#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// Layout (.toml) with stations, connections and vehicles.
    pub layout: PathBuf,
    /// Simulated time to run (seconds).
    #[arg(long)]
    pub until: f64,
    /// Seed of the random streams (same seed, same layout: same results).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Scheduling policy.
    #[arg(long, value_enum, default_value_t = PolicyArg::Nearest)]
    pub policy: PolicyArg,
    /// Horizontal cell size of the driving surfaces (m).
    #[arg(long, default_value_t = 0.1)]
    pub cell: f32,
    /// Print the statistics as JSON.
    #[arg(long)]
    pub json: bool,
    /// Write the full event log as CSV.
    #[arg(long, value_name = "FILE.csv")]
    pub events: Option<PathBuf>,
    /// Vehicles see each other: no overlaps, waits at one-lane stretches (default: the
    /// layout's `traffic`, else on).
    #[arg(long, value_enum)]
    pub traffic: Option<OnOff>,
    /// With traffic, a drive blocked by a vehicle standing in its way may go another way
    /// round it (on), or only waits (off).
    #[arg(long, value_enum, default_value = "on")]
    pub drive_round: OnOff,
    /// Write every vehicle's motion as CSV: time_s,vehicle,x,y,z,heading_deg (with traffic).
    #[arg(long, value_name = "FILE.csv")]
    pub trajectories: Option<PathBuf>,
}

pub fn run(a: &SimulateArgs) -> Result<()> {
    if !a.until.is_finite() || a.until <= 0.0 || a.until > 1e8 {
        return Err(InputError::arg(
            "--until",
            format!("must be a positive number of seconds, got {}", a.until),
        ));
    }
    let mut policy: Box<dyn driveway_core::sim::Policy> = match a.policy {
        PolicyArg::Nearest => Box::new(driveway_core::sim::NearestIdle),
        PolicyArg::Earliest => Box::new(driveway_core::sim::EarliestCompletion),
        PolicyArg::Fifo => Box::new(driveway_core::sim::Fifo),
    };
    let layout = driveway_core::scene::Layout::load(&a.layout)?;
    if layout.stations.is_empty() || layout.connections.is_empty() {
        return Err(InputError::file(
            &a.layout,
            None,
            "no [[station]] or [[connection]] entries to simulate",
        ));
    }
    let (mut travel, vehicles) =
        driveway_core::transport::PathTravel::new(&layout, Resolution::Cell(a.cell))?;
    let mut model = driveway_core::sim::Model::new(
        layout.stations.clone(),
        layout.connections.clone(),
        vehicles,
    )
    .map_err(|e| InputError::file(&a.layout, None, e.to_string()))?;
    model.traffic = match a.traffic {
        Some(t) => t == OnOff::On,
        None => layout.traffic.unwrap_or(true),
    };
    if a.trajectories.is_some() && !model.traffic {
        return Err(InputError::arg(
            "--trajectories",
            "needs traffic on (vehicles that do not see each other have no joint motion)",
        ));
    }
    model.record_trajectories = a.trajectories.is_some();
    model.drive_round = a.drive_round == OnOff::On;
    let t = Instant::now();
    let mut sim =
        driveway_core::sim::Simulation::new(std::sync::Arc::new(model), a.seed, a.events.is_some());
    // In steps, for the progress bar; events run in the same order either way.
    const STEPS: u64 = 200;
    let bar = super::progress(STEPS, "simulating", a.json);
    for k in 1..=STEPS {
        let t = if k == STEPS {
            a.until
        } else {
            a.until * k as f64 / STEPS as f64
        };
        sim.advance(&mut travel, policy.as_mut(), t);
        bar.set_position(k);
    }
    bar.finish_and_clear();
    let report = sim.report();
    let sim_ms = ms(t);
    if let Some(path) = &a.trajectories {
        let mut csv = String::from("time_s,vehicle,x,y,z,heading_deg\n");
        for r in sim.trajectories() {
            let _ = writeln!(
                csv,
                "{:.3},{},{:.3},{:.3},{:.3},{:.1}",
                r.time_s, r.vehicle, r.x, r.y, r.z, r.heading_deg
            );
        }
        driveway_core::io::write_output(path, csv.as_bytes()).map_err(|e| {
            InputError::arg(
                "--trajectories",
                format!("cannot write {}: {e}", path.display()),
            )
        })?;
    }
    if let Some(path) = &a.events {
        let mut csv = String::from("time,event,station,vehicle,token\n");
        for e in &report.log {
            let _ = writeln!(
                csv,
                "{:.3},{},{},{},{}",
                e.time,
                e.event,
                e.station,
                e.vehicle,
                e.token.map(|t| t.to_string()).unwrap_or_default()
            );
        }
        driveway_core::io::write_output(path, csv.as_bytes()).map_err(|e| {
            InputError::arg("--events", format!("cannot write {}: {e}", path.display()))
        })?;
    }
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).expect("report serializes")
        );
        return Ok(());
    }
    println!(
        "{:.0} s simulated in {sim_ms:.0} ms: {} events, {} tokens created, {} delivered, {} in the system, {} failed",
        report.until_s,
        report.events,
        report.tokens_created,
        report.tokens_delivered,
        report.tokens_in_system,
        report.tokens_failed
    );
    let down = |s: f64, n: u64| {
        if n > 0 {
            format!(
                "  down {s:.0} s ({n} breakdown{})",
                if n == 1 { "" } else { "s" }
            )
        } else {
            String::new()
        }
    };
    for v in &report.vehicles {
        println!(
            "  {:<12} utilisation {:>5.1}%  loaded {:>7.0} s  empty {:>7.0} s  load/unload {:>6.0} s  waiting {:>5.0} s  idle {:>7.0} s  traffic wait {:>4.0} s  {} jobs{}",
            v.name,
            v.utilisation * 100.0,
            v.loaded_s,
            v.empty_s,
            v.loading_unloading_s,
            v.waiting_s,
            v.idle_s,
            v.traffic_wait_s,
            v.jobs,
            down(v.down_s, v.breakdowns)
        );
    }
    for c in &report.connections {
        println!(
            "  {} -> {}: {} jobs ({:.1}/h), transport mean {:.0} s, p95 {:.0} s, waiting {:.0} s{}",
            c.from,
            c.to,
            c.jobs,
            c.throughput_per_h,
            c.transport_mean_s,
            c.transport_p95_s,
            c.waiting_mean_s,
            if c.failed > 0 {
                format!(", {} FAILED", c.failed)
            } else {
                String::new()
            }
        );
    }
    if report.traffic {
        println!(
            "  traffic on: {} drives waited for another vehicle, {} drove round vehicles standing in their way",
            report.traffic_conflicts, report.traffic_detours
        );
    } else {
        println!("  traffic off: vehicles drive as if alone");
    }
    for s in &report.stations {
        println!(
            "  station {:<16} queue mean {:.2} max {}  blocked {:.0} s{}",
            s.name,
            s.queue_mean,
            s.queue_max,
            s.blocked_s,
            down(s.down_s, s.breakdowns)
        );
    }
    for f in &report.failures {
        println!(
            "  failed at {:.0} s: {} by {}: {}",
            f.time, f.connection, f.vehicle, f.reason
        );
    }
    Ok(())
}
