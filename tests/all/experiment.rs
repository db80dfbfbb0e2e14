//! `driveway experiment` as a user and a cluster run it: threads and shards change nothing,
//! shards merge into the unsharded result (also through the deploy/ recipes), and bad
//! arguments exit 2 naming what is wrong.

use crate::common::*;
use std::path::{Path, PathBuf};

/// Two forklifts on a 30 × 6 m floor moving tokens across it, and an experiment over the
/// fleet size and the policy.
fn setup(name: &str) -> (PathBuf, PathBuf) {
    let dir = scratch(name);
    write(
        &dir,
        "floor.obj",
        "o floor\nv 0 0 0\nv 30 0 0\nv 30 0 6\nv 0 0 6\nf 1 3 2\nf 1 4 3\n",
    );
    write(
        &dir,
        "hall.toml",
        "[[object]]\nname = \"floor\"\nmesh = \"floor.obj\"\nrole = \"floor\"\n\n\
         [[vehicle]]\nname = \"a\"\nclass = \"forklift\"\nhome = [3.0, 0.0, 1.5]\n\n\
         [[station]]\nname = \"w\"\nkind = \"source\"\nposition = [2.0, 0.0, 3.0]\n\
         interval = { dist = \"exponential\", mean = 40.0 }\n\n\
         [[station]]\nname = \"e\"\nkind = \"sink\"\nposition = [28.0, 0.0, 3.0]\n\n\
         [[connection]]\nfrom = \"w\"\nto = \"e\"\nvehicles = [\"a\"]\n",
    );
    let exp = write(
        &dir,
        "exp.toml",
        "layout = \"hall.toml\"\nuntil = 1800\nwarmup = 300\nreplications = 4\nseed = 3\n\
         [[factor]]\nset = \"vehicle.a.count\"\nvalues = [1, 2]\n\
         [[factor]]\nset = \"policy\"\nvalues = [\"nearest\", \"fifo\"]\n",
    );
    (dir, exp)
}

fn ok(args: &[&str]) -> String {
    let out = cli(args);
    assert_eq!(out.code, 0, "{args:?}: {}", out.stderr);
    out.stdout
}

#[test]
fn threads_and_shards_change_nothing_and_shards_merge_into_the_whole_run() {
    let (dir, exp) = setup("experiment");
    let e = exp.to_str().unwrap();
    let whole = ok(&["experiment", e, "--json", "--jobs", "1"]);
    assert_eq!(ok(&["experiment", e, "--json", "--jobs", "2"]), whole);
    let v: serde_json::Value = serde_json::from_str(&whole).unwrap();
    let sc = v["scenarios"].as_array().unwrap();
    assert_eq!(sc.len(), 4);
    assert_eq!(sc[3]["factors"]["vehicle.a.count"], 2);
    assert_eq!(sc[3]["factors"]["policy"], "fifo");
    assert_eq!(sc[0]["runs"], 4);
    let t = &sc[0]["kpis"]["connection.w->e.throughput_per_h"];
    assert_eq!(t["n"], 4);
    assert!(t["mean"].as_f64().unwrap() > 20.0, "{t}");
    assert!(t["ci95"].as_f64().unwrap() > 0.0, "{t}");
    assert!(
        sc[2]["kpis"]["vehicle.a_2.utilisation"]["mean"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    // Shards in separate processes, merged.
    let out = dir.join("shards");
    let o = out.to_str().unwrap();
    for k in ["1/3", "2/3", "3/3"] {
        let s = ok(&["experiment", e, "--shard", k, "--out", o, "--jobs", "1"]);
        assert!(s.contains(&format!("shard {k}")), "{s}");
    }
    assert_eq!(ok(&["experiment", "merge", o, "--json"]), whole);
    // CSV: one row per scenario and KPI, from the run and from the merge alike.
    let (c1, c2) = (dir.join("run.csv"), dir.join("merged.csv"));
    let text = ok(&["experiment", e, "--csv", c1.to_str().unwrap()]);
    assert!(
        text.contains("S4: vehicle.a.count = 2, policy = fifo"),
        "{text}"
    );
    assert!(text.contains(" ± "), "{text}");
    ok(&["experiment", "merge", o, "--csv", c2.to_str().unwrap()]);
    let csv = std::fs::read_to_string(&c1).unwrap();
    assert_eq!(csv, std::fs::read_to_string(&c2).unwrap());
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("scenario,vehicle.a.count,policy,kpi,mean,sd,ci95,n")
    );
    assert!(
        csv.lines()
            .any(|l| l.starts_with("4,2,fifo,connection.w->e.throughput_per_h,")),
        "{csv}"
    );
    // Refusals.
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let bad_shard = dir.join("bad.json");
    std::fs::write(&bad_shard, "{\"format\": 3}").unwrap();
    for (args, expect) in [
        (
            vec!["experiment", e, "--shard", "3/2", "--out", o],
            "--shard",
        ),
        (
            vec!["experiment", e, "--shard", "0/2", "--out", o],
            "--shard",
        ),
        (vec!["experiment", e, "--shard", "x", "--out", o], "K/N"),
        (vec!["experiment", e, "--shard", "1/2"], "--out"),
        (vec!["experiment", e, "--jobs", "0"], "--jobs"),
        (
            vec!["experiment", "merge", empty.to_str().unwrap()],
            "no shard",
        ),
        (
            vec!["experiment", "merge", bad_shard.to_str().unwrap()],
            "bad.json:1",
        ),
        (vec!["experiment", "nowhere.toml"], "nowhere.toml"),
    ] {
        let out = cli(&args);
        assert_eq!(out.code, 2, "{args:?}: {}", out.stdout);
        assert!(out.stderr.contains(expect), "{args:?}: {}", out.stderr);
    }
    // A missing shard and a shard of another experiment.
    std::fs::remove_file(out.join("shard-2-of-3.json")).unwrap();
    let m = cli(&["experiment", "merge", o]);
    assert_eq!(m.code, 2);
    assert!(
        m.stderr.contains("shard(s) 2 of 3 are missing"),
        "{}",
        m.stderr
    );
    let other = write(
        &dir,
        "other.toml",
        std::fs::read_to_string(&exp)
            .unwrap()
            .replace("seed = 3", "seed = 4"),
    );
    ok(&[
        "experiment",
        other.to_str().unwrap(),
        "--shard",
        "2/3",
        "--out",
        o,
    ]);
    let m = cli(&["experiment", "merge", o]);
    assert_eq!(m.code, 2);
    assert!(m.stderr.contains("another experiment"), "{}", m.stderr);
    let _ = std::fs::remove_dir_all(&dir);
}

fn bin_dir() -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_driveway"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn sh(script: &str, env: &[(&str, String)]) -> std::process::Output {
    let path = format!(
        "{}:{}",
        bin_dir().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let mut c = std::process::Command::new("bash");
    c.arg("-c").arg(script).env("PATH", path);
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("bash")
}

fn have(tool: &str) -> bool {
    sh(&format!("command -v {tool}"), &[]).status.success()
}

/// The deploy/ recipes run shards that merge into the whole run: the GNU parallel script
/// as it is, the Slurm array script with the variables Slurm sets, and the Kubernetes
/// manifest's container command with the index Kubernetes sets.
#[test]
fn the_deploy_recipes_shard_and_merge_into_the_whole_run() {
    let (dir, exp) = setup("experiment-deploy");
    let e = exp.to_str().unwrap();
    let whole = ok(&["experiment", e, "--json"]);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy");
    let merge = |out: &Path| ok(&["experiment", "merge", out.to_str().unwrap(), "--json"]);
    // Slurm: tasks 1..3 of an array.
    let out = dir.join("slurm");
    for k in 1..=3 {
        let r = sh(
            &format!("{} {e} {}", root.join("slurm.sh").display(), out.display()),
            &[
                ("SLURM_ARRAY_TASK_ID", k.to_string()),
                ("SLURM_ARRAY_TASK_MIN", "1".into()),
                ("SLURM_ARRAY_TASK_COUNT", "3".into()),
                ("SLURM_CPUS_PER_TASK", "1".into()),
            ],
        );
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    }
    assert_eq!(merge(&out), whole);
    // Kubernetes: the manifest's command for every completion index.
    let yaml = std::fs::read_to_string(root.join("k8s-job.yaml")).unwrap();
    assert!(yaml.contains("completionMode: Indexed"));
    let shards: String = yaml
        .lines()
        .skip_while(|l| !l.contains("name: SHARDS"))
        .nth(1)
        .and_then(|l| l.split('"').nth(1))
        .unwrap()
        .to_string();
    assert!(yaml.contains(&format!("completions: {shards}")), "{yaml}");
    // The folded `args` scalar (`>-`): its lines joined by spaces.
    let args: Vec<&str> = yaml
        .lines()
        .skip_while(|l| !l.trim_start().starts_with("- >-"))
        .skip(1)
        .take_while(|l| l.starts_with("              "))
        .map(str::trim)
        .collect();
    let command = args
        .join(" ")
        .replace("/work/experiment.toml", e)
        .replace("/results", dir.join("k8s").to_str().unwrap());
    let n: usize = shards.parse().unwrap();
    for index in 0..n {
        let r = sh(
            &command,
            &[
                ("JOB_COMPLETION_INDEX", index.to_string()),
                ("SHARDS", shards.clone()),
            ],
        );
        assert!(
            r.status.success(),
            "{command}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
    }
    assert_eq!(merge(&dir.join("k8s")), whole);
    if have("kubernetes-validate") {
        let r = sh(
            &format!(
                "kubernetes-validate --strict {}",
                root.join("k8s-job.yaml").display()
            ),
            &[],
        );
        assert!(
            r.status.success(),
            "{}{}",
            String::from_utf8_lossy(&r.stdout),
            String::from_utf8_lossy(&r.stderr)
        );
    } else {
        eprintln!("kubernetes-validate not installed: the manifest's schema was not checked");
    }
    // GNU parallel, where it is installed.
    if have("parallel") {
        let r = sh(
            &format!(
                "{} {e} {} 4 --json",
                root.join("parallel.sh").display(),
                dir.join("par").display()
            ),
            &[],
        );
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        assert_eq!(String::from_utf8_lossy(&r.stdout), whole);
    } else {
        eprintln!("GNU parallel not installed: deploy/parallel.sh was not run");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
