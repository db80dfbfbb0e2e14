//! `driveway factory`: writes the demo factory (OBJ meshes and factory.toml).

use clap::Args;
use driveway_core::error::{InputError, Result};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct FactoryArgs {
    /// Output folder (created if missing).
    #[arg(long, default_value = "assets/factory")]
    pub out: PathBuf,
    /// Tessellation of machines, shelves, conveyors and the truck: 1 is normal;
    /// 9 reaches the paper's benchmark size (648,224 triangles).
    #[arg(long, default_value_t = 1)]
    pub detail: u32,
    /// Park the truck 6 m away from the loading dock.
    #[arg(long)]
    pub truck_away: bool,
    /// Instead of the demo: one OBJ (OUT/STYLE.obj) of a two-floor hall in a style this
    /// project was not tuned on, for benchmarks and for other planners.
    #[arg(long, value_parser = ["cartons", "tanks", "slivers", "huge", "degenerate", "rotated", "intersecting"])]
    pub style: Option<String>,
    /// With --style: about this many triangles.
    #[arg(long, default_value_t = 200_000)]
    pub triangles: usize,
}

pub fn run(a: &FactoryArgs) -> Result<()> {
    if let Some(style) = &a.style {
        return corpus(a, style);
    }
    if a.detail == 0 || a.detail > 40 {
        return Err(InputError::arg(
            "--detail",
            format!("must be between 1 and 40, got {}", a.detail),
        ));
    }
    let params = driveway_core::factory::FactoryParams {
        detail: a.detail,
        truck_docked: !a.truck_away,
    };
    // Only the finer details take long enough to show progress.
    let bar = super::progress(1, "writing meshes", a.detail < 3);
    driveway_core::factory::write_assets_reporting(&a.out, &params, &mut |k, n| {
        bar.set_length(n as u64);
        bar.set_position(k as u64);
    })
    .map_err(|e| InputError::arg("--out", format!("cannot write {}: {e}", a.out.display())))?;
    bar.finish_and_clear();
    println!(
        "wrote {} ({} triangles)",
        a.out.join("factory.toml").display(),
        driveway_core::factory::triangle_count(&params)
    );
    Ok(())
}

/// `--style`: the corpus scene as one OBJ.
fn corpus(a: &FactoryArgs, style: &str) -> Result<()> {
    use driveway_core::factory::corpus::{Style, corpus};
    if !(1_000..=5_000_000).contains(&a.triangles) {
        return Err(InputError::arg(
            "--triangles",
            format!("must be from 1,000 to 5,000,000, got {}", a.triangles),
        ));
    }
    let style = Style::parse(style).expect("clap checked the name");
    let b = corpus(style, a.triangles);
    let path = a.out.join(format!("{}.obj", style.name()));
    std::fs::create_dir_all(&a.out)
        .and_then(|()| driveway_core::io::write_output(&path, b.to_obj().as_bytes()))
        .map_err(|e| InputError::arg("--out", format!("cannot write {}: {e}", path.display())))?;
    let n: usize = b.objects.iter().map(|o| o.triangles.len()).sum();
    println!("wrote {} ({n} triangles)", path.display());
    Ok(())
}
