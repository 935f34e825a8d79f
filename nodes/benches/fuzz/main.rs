//! A fuzz harness on stable Rust: mutated real files (the shipped plants, scenarios,
//! launch and fault files, the test bags) fed to every parser and to the bag reader and
//! recovery for a fixed time per target; a panic or a hang is a failure, and the input
//! that caused it is kept under `tests/data/fuzz/<target>/` (where
//! `tests/fuzz_corpus.rs` replays it as a regression case).
//!
//! ```sh
//! cargo bench -p wncs_nodes --bench fuzz -- --seconds 600            # every target
//! cargo bench -p wncs_nodes --bench fuzz -- --target bag --seconds 60
//! ```
//!
//! Prints one row per target: inputs tried, refused (a clear error), accepted, panics,
//! hangs. Exit 1 if any target panicked or hung.

#[path = "targets.rs"]
mod targets;

use clap::Parser;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};
use targets::{Input, Target};

#[derive(Parser)]
#[command(about = "Fuzz the file parsers and the bag reader with mutated real files")]
struct Args {
    /// One target (default: all, one after the other).
    #[arg(long, value_enum)]
    target: Option<Target>,
    /// Seconds per target.
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// Seed of the mutations.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// An input that runs longer than this is a hang (s).
    #[arg(long, default_value_t = 30.0)]
    hang_s: f64,
    /// `cargo bench` passes `--bench`.
    #[arg(long, hide = true)]
    bench: bool,
}

/// Values that break parsers and checks: non-finite and extreme numbers, integer limits,
/// the wrong YAML types.
const INTERESTING: [&str; 22] = [
    ".nan",
    ".inf",
    "-.inf",
    "1e308",
    "-1e308",
    "1e-300",
    "0",
    "-0.0",
    "-1",
    "18446744073709551615",
    "18446744073709551616",
    "9223372036854775807",
    "-9223372036854775808",
    "4294967296",
    "1.0e400",
    "\"\"",
    "null",
    "[]",
    "{}",
    "~",
    "[[1.0, 2.0], [3.0]]",
    "1000000",
];

/// One mutation of `bytes` (text-aware for YAML: numbers swapped for [`INTERESTING`]
/// values, lines deleted, duplicated or swapped; bytes flipped, overwritten, truncated or
/// spliced for any file; 8-byte length fields set to extremes for binary files).
fn mutate(bytes: &mut Vec<u8>, yaml: bool, rng: &mut ChaCha8Rng) {
    if bytes.is_empty() {
        bytes.extend(INTERESTING[rng.gen_range(0..INTERESTING.len())].as_bytes());
        return;
    }
    let choices = if yaml { 9 } else { 6 };
    match rng.gen_range(0..choices) {
        0 => {
            for _ in 0..rng.gen_range(1..=8) {
                let i = rng.gen_range(0..bytes.len());
                bytes[i] ^= 1 << rng.gen_range(0..8);
            }
        }
        1 => {
            let i = rng.gen_range(0..bytes.len());
            let n = rng.gen_range(1..=256).min(bytes.len() - i);
            rng.fill(&mut bytes[i..i + n]);
        }
        2 => bytes.truncate(rng.gen_range(0..bytes.len())),
        3 => {
            let (a, b) = (rng.gen_range(0..bytes.len()), rng.gen_range(0..bytes.len()));
            let (lo, hi) = (a.min(b), a.max(b).min(a.min(b) + 4096));
            let piece = bytes[lo..hi].to_vec();
            let at = rng.gen_range(0..=bytes.len());
            bytes.splice(at..at, piece);
        }
        4 | 5 if !yaml => {
            let i = rng.gen_range(0..bytes.len());
            let n = 8.min(bytes.len() - i);
            let v: u64 = [u64::MAX, 0, 1 << 40, u32::MAX as u64 + 1, rng.gen()][rng.gen_range(0..5)];
            bytes[i..i + n].copy_from_slice(&v.to_le_bytes()[..n]);
        }
        4..=6 => {
            let text = String::from_utf8_lossy(bytes).into_owned();
            let numbers: Vec<(usize, usize)> = number_spans(&text);
            if let Some(&(lo, hi)) = numbers.get(rng.gen_range(0..numbers.len().max(1))) {
                let v = INTERESTING[rng.gen_range(0..INTERESTING.len())];
                *bytes = format!("{}{v}{}", &text[..lo], &text[hi..]).into_bytes();
            }
        }
        _ => {
            let text = String::from_utf8_lossy(bytes).into_owned();
            let mut lines: Vec<&str> = text.lines().collect();
            let i = rng.gen_range(0..lines.len().max(1)).min(lines.len().saturating_sub(1));
            match rng.gen_range(0..3) {
                0 if !lines.is_empty() => {
                    lines.remove(i);
                }
                1 if !lines.is_empty() => lines.insert(i, lines[i]),
                _ if lines.len() > 1 => {
                    let j = rng.gen_range(0..lines.len());
                    lines.swap(i, j);
                }
                _ => {}
            }
            *bytes = (lines.join("\n") + "\n").into_bytes();
        }
    }
}

/// The byte spans of the numbers in `text`.
fn number_spans(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts = b[i].is_ascii_digit() || (b[i] == b'-' && b.get(i + 1).is_some_and(u8::is_ascii_digit));
        if starts && (i == 0 || !b[i - 1].is_ascii_alphanumeric()) {
            let lo = i;
            i += 1;
            while i < b.len() && (b[i].is_ascii_alphanumeric() || b"+-.".contains(&b[i])) {
                i += 1;
            }
            out.push((lo, i));
        } else {
            i += 1;
        }
    }
    out
}

/// One to four mutations of one file of a random seed.
fn next_input(seeds: &[Input], rng: &mut ChaCha8Rng) -> Input {
    let mut input = seeds[rng.gen_range(0..seeds.len())].clone();
    for _ in 0..rng.gen_range(1..=4) {
        let k = rng.gen_range(0..input.len());
        let yaml = input[k].0.ends_with(".yaml");
        mutate(&mut input[k].1, yaml, rng);
    }
    input
}

#[derive(Default)]
struct Tally {
    tried: u64,
    refused: u64,
    accepted: u64,
    panics: u64,
    hangs: u64,
}

/// Keeps `input` as a regression case: `tests/data/fuzz/<target>/<hash>/`.
fn keep(target: Target, input: &Input, why: &str) -> PathBuf {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    input.hash(&mut h);
    let dir = targets::root().join("tests/data/fuzz").join(target.name()).join(format!("{:016x}", h.finish()));
    std::fs::create_dir_all(&dir).unwrap();
    for (name, bytes) in input {
        std::fs::write(dir.join(name), bytes).unwrap();
    }
    std::fs::write(dir.join("FOUND"), format!("{why}\n")).unwrap();
    dir
}

/// Fuzzes `target` for `seconds`.
fn fuzz(target: Target, args: &Args) -> Tally {
    let seeds = targets::seeds(target);
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed ^ (target as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
    let work = tempfile::tempdir().expect("a temporary directory");
    let mut tally = Tally::default();
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < args.seconds {
        let input = next_input(&seeds, &mut rng);
        let dir = work.path().join(tally.tried.to_string());
        std::fs::create_dir_all(&dir).unwrap();
        targets::write(&input, &dir);
        tally.tried += 1;
        let (tx, rx) = mpsc::channel();
        let run_dir = dir.clone();
        std::thread::spawn(move || {
            let r = std::panic::catch_unwind(|| targets::run(target, &run_dir));
            let _ = tx.send(r.map_err(|p| {
                p.downcast_ref::<String>()
                    .cloned()
                    .or(p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default()
            }));
        });
        match rx.recv_timeout(Duration::from_secs_f64(args.hang_s)) {
            Ok(Ok(Ok(()))) => tally.accepted += 1,
            Ok(Ok(Err(_))) => tally.refused += 1,
            Ok(Err(message)) => {
                tally.panics += 1;
                let kept = keep(target, &input, &format!("panic: {message}"));
                eprintln!("{}: panic ({message}): kept {}", target.name(), kept.display());
            }
            Err(_) => {
                tally.hangs += 1;
                let kept = keep(target, &input, &format!("no answer within {} s", args.hang_s));
                eprintln!("{}: hang: kept {}; the target's run ends here", target.name(), kept.display());
                break;
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    tally
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    // A panic is counted and its input kept; its default report would only add noise.
    std::panic::set_hook(Box::new(|_| {}));
    let chosen: Vec<Target> = args.target.map_or(targets::ALL.to_vec(), |t| vec![t]);
    println!("| target | seconds | inputs | refused | accepted | panics | hangs |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    let mut failed = false;
    for target in chosen {
        let t0 = Instant::now();
        let t = fuzz(target, &args);
        failed |= t.panics + t.hangs > 0;
        println!(
            "| {} | {:.0} | {} | {} | {} | {} | {} |",
            target.name(),
            t0.elapsed().as_secs_f64(),
            t.tried,
            t.refused,
            t.accepted,
            t.panics,
            t.hangs
        );
    }
    if failed {
        std::process::ExitCode::from(1)
    } else {
        std::process::ExitCode::SUCCESS
    }
}
