//! The Experiments panel: a sweep (an experiment file, or replications of the open layout)
//! run in the background with a progress bar, then the scenarios side by side: a bar chart
//! with 95 % confidence whiskers for one KPI, a table, and CSV export.

use super::files::spawn_dialog;
use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, Task, futures::check_ready};
use bevy_egui::egui;
use driveway_core::experiment::{self as exp, Experiment, Outcome};
use driveway_core::scene::Layout;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

pub(super) struct ExperimentsPlugin {
    /// `--experiment`: run this file at the start.
    pub(super) start: Option<PathBuf>,
}

impl Plugin for ExperimentsPlugin {
    fn build(&self, app: &mut App) {
        let mut e = Experiments {
            replications: 10,
            hours: 8.0,
            warmup_h: 0.5,
            ..default()
        };
        if let Some(f) = &self.start {
            e.start_file(f.clone());
        }
        app.insert_resource(e).add_systems(Update, poll_experiments);
    }
}

/// A sweep being run or its result.
#[derive(Resource, Default)]
pub(super) struct Experiments {
    /// The experiment file last run, if any (else the open layout was replicated).
    file: Option<PathBuf>,
    replications: u32,
    hours: f64,
    warmup_h: f64,
    open: Option<Task<Option<PathBuf>>>,
    save_csv: Option<Task<Option<PathBuf>>>,
    task: Option<Task<Result<Outcome, String>>>,
    done: Arc<AtomicUsize>,
    total: Arc<AtomicUsize>,
    started: Option<std::time::Instant>,
    outcome: Option<Outcome>,
    message: Option<String>,
    /// The KPI the chart shows.
    kpi: String,
    window: bool,
}

impl Experiments {
    /// Whether a sweep is still running (a scripted screenshot waits for it).
    pub(super) fn running(&self) -> bool {
        self.task.is_some()
    }

    fn spawn(
        &mut self,
        make: impl FnOnce() -> driveway_core::error::Result<Experiment> + Send + 'static,
    ) {
        let done = Arc::new(AtomicUsize::new(0));
        let total = Arc::new(AtomicUsize::new(0));
        (self.done, self.total) = (Arc::clone(&done), Arc::clone(&total));
        self.started = Some(std::time::Instant::now());
        self.message = None;
        self.task = Some(AsyncComputeTaskPool::get().spawn(async move {
            let e = make().map_err(|e| e.to_string())?;
            total.store(e.runs(), Ordering::Relaxed);
            let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
            exp::run_all(&e, jobs, &|| {
                done.fetch_add(1, Ordering::Relaxed);
            })
            .map_err(|e| e.to_string())
        }));
    }

    pub(super) fn start_file(&mut self, path: PathBuf) {
        self.file = Some(path.clone());
        self.spawn(move || Experiment::load(&path));
    }

    fn start_layout(&mut self, layout: Layout) {
        self.file = None;
        let (until, warmup, reps) = (
            self.hours * 3600.0,
            self.warmup_h * 3600.0,
            self.replications,
        );
        self.spawn(move || Experiment::of_layout(&layout, until, warmup, reps, 1));
    }
}

fn poll_experiments(
    mut e: ResMut<Experiments>,
    mut redraw: MessageWriter<bevy::window::RequestRedraw>,
) {
    if let Some(t) = e.open.as_mut()
        && let Some(res) = check_ready(t)
    {
        e.open = None;
        if let Some(path) = res {
            e.start_file(path);
        }
    }
    if let Some(t) = e.save_csv.as_mut()
        && let Some(res) = check_ready(t)
    {
        e.save_csv = None;
        if let (Some(path), Some(o)) = (res, e.outcome.as_ref()) {
            e.message = Some(
                match driveway_core::io::write_output(&path, exp::csv(o).as_bytes()) {
                    Ok(()) => format!("wrote {}", path.display()),
                    Err(err) => format!("cannot write {}: {err}", path.display()),
                },
            );
        }
    }
    if let Some(t) = e.task.as_mut() {
        // Keep frames coming for the progress bar.
        redraw.write(bevy::window::RequestRedraw);
        if let Some(res) = check_ready(t) {
            e.task = None;
            match res {
                Ok(o) => {
                    let secs = e.started.map_or(0.0, |s| s.elapsed().as_secs_f64());
                    e.message = Some(format!("{} runs in {secs:.1} s", o.experiment.runs));
                    if !o.scenarios.iter().any(|s| s.kpis.contains_key(&e.kpi)) {
                        e.kpi = first_kpi(&o);
                    }
                    e.outcome = Some(o);
                    e.window = true;
                }
                Err(m) => e.message = Some(format!("experiment failed: {m}")),
            }
        }
    }
}

/// A throughput KPI to start with: what a planner asks first.
fn first_kpi(o: &Outcome) -> String {
    let names: Vec<&String> = o.scenarios.iter().flat_map(|s| s.kpis.keys()).collect();
    names
        .iter()
        .find(|k| k.starts_with("system.delivered"))
        .or_else(|| names.first())
        .map(|k| k.to_string())
        .unwrap_or_default()
}

/// The side panel's section.
pub(super) fn experiments_ui(ui: &mut egui::Ui, e: &mut Experiments, layout: &Layout) {
    ui.horizontal(|ui| {
        ui.label("replications");
        ui.add(egui::DragValue::new(&mut e.replications).range(2..=1000));
        ui.add(
            egui::DragValue::new(&mut e.hours)
                .range(0.1..=168.0)
                .speed(0.1)
                .suffix(" h"),
        );
        ui.label("warm-up");
        ui.add(
            egui::DragValue::new(&mut e.warmup_h)
                .range(0.0..=24.0)
                .speed(0.1)
                .suffix(" h"),
        );
    });
    let busy = e.task.is_some();
    ui.horizontal(|ui| {
        if ui
            .add_enabled(
                !busy && !layout.connections.is_empty(),
                egui::Button::new("Replicate this layout"),
            )
            .on_hover_text("the open layout as it is, with confidence intervals")
            .clicked()
        {
            e.start_layout(layout.clone());
        }
        if ui
            .add_enabled(!busy, egui::Button::new("Run experiment file…"))
            .on_hover_text("a TOML experiment: layout, until, replications, [[factor]]s")
            .clicked()
        {
            e.open = Some(spawn_dialog(false, &["toml"]));
        }
    });
    if busy {
        let (d, t) = (
            e.done.load(Ordering::Relaxed),
            e.total.load(Ordering::Relaxed),
        );
        let frac = if t > 0 { d as f32 / t as f32 } else { 0.0 };
        let secs = e.started.map_or(0.0, |s| s.elapsed().as_secs_f64());
        let eta = if d > 0 && t > d {
            format!(", about {:.0} s left", secs * (t - d) as f64 / d as f64)
        } else {
            String::new()
        };
        let text = if t == 0 {
            "planning…".to_string()
        } else {
            format!("{d} of {t} runs{eta}")
        };
        ui.add(egui::ProgressBar::new(frac).text(text));
    }
    if let Some(f) = &e.file {
        ui.label(format!("file: {}", f.display()));
    }
    if let Some(m) = &e.message {
        ui.label(m);
    }
    if e.outcome.is_some() && ui.button("Show results").clicked() {
        e.window = true;
    }
}

const BAR: egui::Color32 = egui::Color32::from_rgb(70, 130, 200);

/// The results window: chart and table of the scenarios side by side.
pub(super) fn results_window(ctx: &egui::Context, e: &mut Experiments) {
    let Some(o) = e.outcome.as_ref() else { return };
    let mut open = e.window;
    let mut kpi = e.kpi.clone();
    let mut export = false;
    egui::Window::new("Experiment results")
        .open(&mut open)
        .default_size([760.0, 560.0])
        .default_pos([360.0, 40.0])
        .show(ctx, |ui| {
            let h = &o.experiment;
            ui.label(format!(
                "{}: {} scenario(s) × {} replication(s) of {:.1} h{}",
                h.file,
                h.scenarios,
                h.replications,
                h.until_s / 3600.0,
                if h.warmup_s > 0.0 {
                    format!(", after a {:.1} h warm-up", h.warmup_s / 3600.0)
                } else {
                    String::new()
                }
            ));
            let names: std::collections::BTreeSet<&String> =
                o.scenarios.iter().flat_map(|s| s.kpis.keys()).collect();
            ui.horizontal(|ui| {
                ui.label("KPI");
                egui::ComboBox::from_id_salt("experiment-kpi")
                    .selected_text(&kpi)
                    .width(380.0)
                    .show_ui(ui, |ui| {
                        for n in &names {
                            ui.selectable_value(&mut kpi, n.to_string(), n.as_str());
                        }
                    });
                export = ui.button("Export CSV…").clicked();
            });
            chart(ui, o, &kpi);
            ui.separator();
            table(ui, o, &kpi);
        });
    e.window = open;
    e.kpi = kpi;
    if export && e.save_csv.is_none() {
        e.save_csv = Some(spawn_dialog(true, &["csv"]));
    }
}

fn scenario_label(o: &Outcome, i: usize) -> String {
    let f: Vec<String> = o
        .factors_of(i)
        .into_iter()
        .map(|(k, v)| {
            let short = k.rsplit('.').take(2).collect::<Vec<_>>();
            let key = short.into_iter().rev().collect::<Vec<_>>().join(".");
            match v {
                serde_json::Value::String(s) => format!("{key}={s}"),
                other => format!("{key}={other}"),
            }
        })
        .collect();
    if f.is_empty() {
        format!("S{}", i + 1)
    } else {
        format!("S{}: {}", i + 1, f.join(" "))
    }
}

/// One bar per scenario at its mean, a whisker over its 95 % interval.
fn chart(ui: &mut egui::Ui, o: &Outcome, kpi: &str) {
    use egui_plot::{Bar, BarChart, Line, Plot, PlotPoints};
    let n = o.scenarios.len();
    let labels: Vec<String> = (0..n).map(|i| scenario_label(o, i)).collect();
    Plot::new("experiment-chart")
        .height(300.0)
        .allow_zoom(false)
        .allow_drag(false)
        .allow_scroll(false)
        .include_y(0.0)
        // Room for a few bars even when there is one: a bar is a bar, not the whole plot.
        .include_x(-0.7)
        .include_x((n.max(3) as f64) - 0.3)
        .show_x(false)
        .x_axis_formatter(move |m, _| {
            let i = m.value.round();
            if (m.value - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < n {
                format!("S{}", i as usize + 1)
            } else {
                String::new()
            }
        })
        .show(ui, |plot| {
            let bars: Vec<Bar> = o
                .scenarios
                .iter()
                .enumerate()
                .filter_map(|(i, s)| {
                    let k = s.kpis.get(kpi)?;
                    Some(
                        Bar::new(i as f64, k.mean)
                            .width(0.6)
                            .name(&labels[i])
                            .fill(BAR),
                    )
                })
                .collect();
            plot.bar_chart(BarChart::new(kpi, bars));
            for (i, s) in o.scenarios.iter().enumerate() {
                let Some(k) = s.kpis.get(kpi) else { continue };
                let Some(h) = k.ci95 else { continue };
                let x = i as f64;
                let (lo, hi) = (k.mean - h, k.mean + h);
                let whisker = vec![
                    [x - 0.12, lo],
                    [x + 0.12, lo],
                    [x, lo],
                    [x, hi],
                    [x - 0.12, hi],
                    [x + 0.12, hi],
                ];
                plot.line(
                    Line::new(format!("95 % CI S{}", i + 1), PlotPoints::from(whisker))
                        .color(egui::Color32::from_rgb(230, 230, 230))
                        .width(2.0),
                );
            }
        });
}

fn table(ui: &mut egui::Ui, o: &Outcome, kpi: &str) {
    egui::ScrollArea::vertical()
        .max_height(200.0)
        .show(ui, |ui| {
            egui::Grid::new("experiment-table")
                .striped(true)
                .num_columns(5)
                .show(ui, |ui| {
                    for h in ["scenario", "mean", "± 95 % CI", "sd", "n"] {
                        ui.strong(h);
                    }
                    ui.end_row();
                    for (i, s) in o.scenarios.iter().enumerate() {
                        ui.label(scenario_label(o, i));
                        match s.kpis.get(kpi) {
                            Some(k) => {
                                ui.label(format!("{:.4}", k.mean));
                                ui.label(k.ci95.map_or("-".into(), |h| format!("{h:.4}")));
                                ui.label(k.sd.map_or("-".into(), |h| format!("{h:.4}")));
                                ui.label(k.n.to_string());
                            }
                            None => {
                                for _ in 0..4 {
                                    ui.label("-");
                                }
                            }
                        }
                        ui.end_row();
                    }
                });
        });
}
