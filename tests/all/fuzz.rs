//! A fuzz loop that runs on stable Rust: seeded mutations of a valid OBJ and layout, each run
//! through the real binary under a memory cap and a time limit. Every run must answer (exit
//! 0) or refuse (exit 2): no panic, no crash, no hang, no allocation past the cap. The short
//! version runs with every `cargo test`; the long one is
//! `DRIVEWAY_FUZZ_CASES=20000 cargo test -p driveway fuzz_long -- --ignored --nocapture`.

use crate::common::*;
use std::path::Path;
use std::process::Command;

const MESH: &str = "o floor\nv 0 0 0\nv 10 0 0\nv 10 0 10\nv 0 0 10\nf 1 3 2\nf 1 4 3\n\
o box\nv 4 0 4\nv 5 0 4\nv 5 1 4\nv 4 1 4\nv 4 0 5\nv 5 0 5\nv 5 1 5\nv 4 1 5\n\
f 5 6 7\nf 5 7 8\nf 9 12 11\nf 9 11 10\nf 8 7 11\nf 8 11 12\n";

const LAYOUT: &str = "[[object]]\nname = \"floor\"\nmesh = \"mesh.obj\"\nrole = \"floor\"\n\
position = [0.0, 0.0, 0.0]\n\n[[vehicle]]\nname = \"agv_1\"\nclass = \"agv\"\nhome = [2.0, 0.0, 2.0]\n\n\
[[station]]\nname = \"in\"\nkind = \"source\"\nposition = [2.0, 0.0, 8.0]\n\
interval = { dist = \"exponential\", mean = 60.0 }\n\n[[station]]\nname = \"out\"\nkind = \"sink\"\n\
position = [8.0, 0.0, 2.0]\n\n[[connection]]\nfrom = \"in\"\nto = \"out\"\nvehicles = [\"agv_1\"]\n";

/// Words that break parsers and planners: huge, tiny, signed, non-finite, out of range, other
/// kinds of file.
const TOKENS: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "1e30",
    "-1e30",
    "1e6",
    "0",
    "-1",
    "-0",
    "1e-30",
    "999999",
    "f 1 2 99",
    "f 0 0 0",
    "f -1 -2 -3",
    "v",
    "v 1 2",
    "o",
    "g x",
    "\"\"",
    "/dev/zero",
    "\0",
    "[[object]]",
    "[[vehicle]]",
    "=",
    "\n",
    "#",
    "dist = \"fixed\", value = 0.0",
    "mean = -5",
    "capacity = 0",
];

/// SplitMix64: a seeded stream, so every failing case is reproducible from its number.
struct Stream(u64);

impl Stream {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// One to three random edits of `text`: replace a word, insert a token, drop or repeat a line.
fn mutate(text: &str, s: &mut Stream) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for _ in 0..1 + s.below(3) {
        let i = s.below(lines.len());
        match s.below(5) {
            0 => {
                let mut words: Vec<String> = lines[i].split(' ').map(str::to_string).collect();
                let w = s.below(words.len());
                words[w] = TOKENS[s.below(TOKENS.len())].to_string();
                lines[i] = words.join(" ");
            }
            1 => lines.insert(i, TOKENS[s.below(TOKENS.len())].to_string()),
            2 if lines.len() > 1 => {
                lines.remove(i);
            }
            3 => {
                // A CAD export repeating a face or a shelf thousands of times.
                let copies = 1 + s.below(2000);
                let l = lines[i].clone();
                for _ in 0..copies {
                    lines.insert(i, l.clone());
                }
            }
            _ => {
                let l = &mut lines[i];
                if !l.is_empty() {
                    let at = s.below(l.len());
                    if l.is_char_boundary(at) {
                        l.insert_str(at, TOKENS[s.below(TOKENS.len())]);
                    }
                }
            }
        }
    }
    let mut out = lines.join("\n");
    if s.below(4) > 0 {
        out.push('\n');
    }
    out
}

/// Runs the binary with a 4 GB address-space cap and a 60 s limit; returns its exit code.
fn run_capped(dir: &Path, args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 4000000; exec timeout -s KILL 60 \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_driveway"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run driveway");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn fuzz(cases: u64, seed: u64) {
    let dir = scratch(&format!("fuzz-{seed}"));
    for case in 0..cases {
        let mut s = Stream(seed ^ case.wrapping_mul(0xA24B_AED4_963E_E407));
        let (mesh, layout) = match s.below(3) {
            0 => (mutate(MESH, &mut s), LAYOUT.to_string()),
            1 => (MESH.to_string(), mutate(LAYOUT, &mut s)),
            _ => (mutate(MESH, &mut s), mutate(LAYOUT, &mut s)),
        };
        std::fs::write(dir.join("mesh.obj"), &mesh).unwrap();
        std::fs::write(dir.join("layout.toml"), &layout).unwrap();
        let commands: [&[&str]; 3] = [
            &[
                "surface",
                "mesh.obj",
                "--seed",
                "2,0,2",
                "--vehicle",
                "worker",
                "--json",
            ],
            &["path", "layout.toml", "--from", "2,0,2", "--to", "8,0,8"],
            &["simulate", "layout.toml", "--until", "600"],
        ];
        let args = commands[s.below(commands.len())];
        let (code, stderr) = run_capped(&dir, args);
        let reproduce = || {
            let keep = dir.join(format!("case-{case}"));
            let _ = std::fs::create_dir_all(&keep);
            let _ = std::fs::write(keep.join("mesh.obj"), &mesh);
            let _ = std::fs::write(keep.join("layout.toml"), &layout);
            format!(
                "case {case} (seed {seed}) kept in {}: {args:?}\n{stderr}",
                keep.display()
            )
        };
        assert!(
            matches!(code, Some(0) | Some(2)),
            "exit {code:?} (a signal: crash, memory cap or time limit): {}",
            reproduce()
        );
        assert!(!stderr.contains("panicked"), "{}", reproduce());
        if (case + 1) % 500 == 0 {
            eprintln!("fuzz: {} cases, all answered or refused", case + 1);
        }
    }
}

#[test]
fn fuzz_short() {
    fuzz(200, 1);
}

#[test]
#[ignore = "long: set DRIVEWAY_FUZZ_CASES and run with --ignored"]
fn fuzz_long() {
    let cases = std::env::var("DRIVEWAY_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000);
    let seed = std::env::var("DRIVEWAY_FUZZ_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(7);
    fuzz(cases, seed);
}
