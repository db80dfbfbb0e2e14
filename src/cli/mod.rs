//! The headless command line: one file per subcommand. Every subcommand returns an
//! [`driveway_core::error::InputError`] for bad input, which `run` prints and turns into exit code 2.

mod args;
mod demo;
mod edit;
pub mod experiment;
mod factory;
mod path;
mod replan;
mod simulate;
mod surface;

pub use edit::open_for_editing;

use clap::{Parser, Subcommand};
use std::ffi::OsString;

#[derive(Parser, Debug)]
#[command(
    name = "driveway",
    version,
    about = "Driving surfaces, framed rectangles and vehicle routes from a factory's 3D geometry",
    long_about = "Driveway works out where forklifts, AGVs, workers, packets and ceiling cranes \
                  can move in a factory layout, from the layout's own triangles.\n\
                  Without a subcommand it opens the layout editor on the built-in demo factory."
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Grow one or more vehicle classes' driving surfaces from a seed and cut them into
    /// framed rectangles.
    #[command(allow_negative_numbers = true)]
    Surface(surface::SurfaceArgs),
    /// Shortest paths for a vehicle class between 3D points.
    #[command(allow_negative_numbers = true)]
    Path(path::PathArgs),
    /// Run the layout's material flow ([[station]], [[connection]], [[vehicle]]) with travel
    /// times from real paths, and print its statistics.
    #[command(allow_negative_numbers = true)]
    Simulate(simulate::SimulateArgs),
    /// Replay a drag of one object in steps, each replanned locally (voxels, surfaces,
    /// rectangles, graphs, routes), and compare the result with planning from scratch.
    #[command(allow_negative_numbers = true)]
    Replan(replan::ReplanArgs),
    /// Run scenarios × replications of a layout's simulation and print each KPI's mean and
    /// 95 % confidence interval per scenario; `experiment merge` joins shards.
    Experiment(experiment::ExperimentArgs),
    /// Open the layout editor (with no arguments at all: on the demo factory).
    Edit(edit::EditArgs),
    /// Plan the built-in demo factory and print a summary.
    Demo,
    /// Write the demo factory (OBJ meshes + factory.toml) to a folder.
    Factory(factory::FactoryArgs),
}

/// Runs the CLI; returns the process exit code (0 answered, 2 bad input).
pub fn run<I, T>(args: I) -> i32
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { 2 } else { 0 };
        }
    };
    let result = match cli.command {
        Some(Command::Surface(a)) => surface::run(&a),
        Some(Command::Factory(a)) => factory::run(&a),
        Some(Command::Path(a)) => path::run(&a),
        Some(Command::Edit(a)) => edit::run(&a),
        Some(Command::Simulate(a)) => simulate::run(&a),
        Some(Command::Replan(a)) => replan::run(&a),
        Some(Command::Experiment(a)) => experiment::run(&a),
        Some(Command::Demo) => demo::run(),
        None => edit::run(&edit::EditArgs {
            layout: None,
            screenshot: None,
            sim_time: None,
            whole_run: None,
            frames: 10,
            cut: None,
            camera: None,
            route: Vec::new(),
            then_move: None,
            up: "y".into(),
            unit: "m".into(),
            experiment: None,
        }),
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e}");
            2
        }
    }
}

/// A progress bar on standard error for `len` steps of long work: drawn only on a terminal
/// (indicatif hides it when stderr is piped or redirected), never with `--json`.
pub(crate) fn progress(len: u64, what: &'static str, json: bool) -> indicatif::ProgressBar {
    if json {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{msg} [{bar:30}] {percent:>3}%  {elapsed} elapsed, {eta} left",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(what);
    bar
}
