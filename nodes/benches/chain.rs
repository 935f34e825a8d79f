//! The lockstep coupling exchange of an N-tank chain over DDS: how the slots per second of
//! a lockstep run fall with the number of tank nodes (issue 8, item 2).
//!
//! In every lockstep slot a tank node of the suite sends its level on `/tank{i}/coupling`
//! and steps once it holds its neighbours' levels of that slot (`node::tank`): that
//! exchange is the critical path of a lockstep run, since slot `s + 1` of a tank needs slot
//! `s` of its neighbours. Here `N` tank
//! stand-ins of a chain (`plant::chain`: tank `k` reads tanks `k - 1` and `k + 1`) do
//! exactly that exchange and nothing else, with the suite's lockstep QoS of a coupling
//! topic, for `--slots` slots: composed (one process, one participant, a thread per
//! tank, as `--composed` runs a suite) and one process (and participant) per node. Left
//! out: the clock's ticks and acknowledgements, the pumps, the estimators and the
//! supervisor (the whole suite per N is `benches/suite.rs`; BENCHMARKS.md compares the
//! two).
//!
//! Printed per N: the time until every endpoint matched, slots/s (the slowest node's),
//! the factor over real time with 1 ms slots, and peak RSS (the one process, or the sum
//! over the node processes); then the log-log slope of the time per slot against N. A size
//! whose matching exceeds `--limit` seconds (or its whole run twice that) ends that column.
//!
//! ```sh
//! cargo bench -p wncs_nodes --bench chain [-- --slots 2000 --min-n 3 --max-n 96 --limit 300 --plot FILE]
//! cargo bench -p wncs_nodes --bench chain -- --help
//! ```
//! (as root: it makes its own network namespace).

mod common;
#[path = "common/study.rs"]
mod study;

use anyhow::{anyhow, bail, Context as _, Result};
use clap::Parser;
use common::{coupling_qos, sample, End};
use std::io::{BufRead, BufReader, Write};
use std::process::{Child, Command, Stdio};
use std::sync::{mpsc, Arc, Barrier};
use std::time::{Duration, Instant};
use study::{Options, Placements, StudyArgs};
use wncs::report::peak_rss_mb;
use wncs_nodes::launch::die_with_parent;
use wncs_nodes::middleware::Context;
use wncs_nodes::Mode;

/// Set inside the network namespace this bench makes for itself.
const IN_NETNS: &str = "WNCS_CHAIN_IN_NETNS";
/// A child's part: `(N, Some(k))` runs node `k` of an `N`-tank chain, `(N, None)` the
/// whole chain composed.
type Part = Option<(usize, Option<usize>)>;

/// The bench's command line: the study's flags, and a child's own.
#[derive(Parser)]
#[command(about = "The lockstep coupling exchange of an N-tank chain over DDS, composed and one process per node \
                   (as root: it makes its own network namespace)")]
struct Args {
    /// Slots per run at N = 3 (scaled by 3/N, at least 100).
    #[arg(long, default_value_t = 2000)]
    slots: u64,
    /// Seconds a size may take to match (its whole run twice that) before it ends its column.
    #[arg(long, value_name = "SECONDS", default_value_t = 300)]
    limit: u64,
    #[command(flatten)]
    study: StudyArgs,
    /// A child's chain length (with --node or --composed).
    #[arg(long, value_name = "N", hide = true)]
    tanks: Option<usize>,
    /// A child that runs tank K (0-based).
    #[arg(long, value_name = "K", hide = true)]
    node: Option<usize>,
    /// A child that runs the whole chain composed.
    #[arg(long, hide = true)]
    composed: bool,
}

/// The study's options, and a child's part: `--tanks N` with `--node K` or `--composed`.
fn options() -> Result<(Options, Part)> {
    let Args { slots, limit, study: shared, tanks, node, composed } = Args::parse();
    let o = Options::new(slots, limit, shared);
    let child = match (tanks, node, composed) {
        (Some(n), Some(k), false) if k < n => Some((n, Some(k))),
        (Some(n), None, true) if n >= 2 => Some((n, None)),
        (None, None, false) => None,
        _ => bail!("a child takes --tanks N with --node K < N, or --tanks N >= 2 with --composed"),
    };
    Ok((o, child))
}

fn main() -> Result<()> {
    let (o, child) = options()?;
    if std::env::var_os(IN_NETNS).is_none() {
        return common::in_network_namespace("wncs-chain", IN_NETNS);
    }
    match child {
        Some((n, Some(k))) => node_process(n, k, o.slots, o.limit),
        Some((n, None)) => composed_process(n, o.slots, o.limit),
        None => study(&o),
    }
}

/// The coupling topic of tank `k` (0-based).
fn coupling(k: usize) -> String {
    format!("/chain/tank{}/coupling", k + 1)
}

/// Tank `k`'s neighbours in an `n`-tank chain.
fn neighbours(n: usize, k: usize) -> Vec<usize> {
    [k.checked_sub(1), (k + 1 < n).then_some(k + 1)].into_iter().flatten().collect()
}

/// Tank `k` of an `n`-tank chain on `context`: its node, and how many readers its
/// coupling topic has.
fn tank(context: &Context, n: usize, k: usize) -> Result<(End, usize)> {
    let inputs: Vec<String> = neighbours(n, k).into_iter().map(coupling).collect();
    let name = format!("chain_tank{}", k + 1);
    let end = End::new(context, &name, &coupling(k), &inputs, &coupling_qos(Mode::Lockstep))?;
    Ok((end, inputs.len()))
}

/// `slots` lockstep slots of one tank: send the level of slot `s`, then take each
/// neighbour's level of slot `s` (Reliable and in order: the next sample of each).
fn exchange(end: &End, slots: u64, frame: &str) -> Result<()> {
    smol::block_on(async {
        for s in 0..slots {
            end.publisher.publish(sample(s, frame)).map_err(|e| anyhow!("{frame}: publish: {e:?}"))?;
            for sub in &end.subscriptions {
                let (m, _) = sub.async_take().await.map_err(|e| anyhow!("{frame}: take: {e:?}"))?;
                if m.slot != s {
                    bail!("{frame}: slot {} arrived in slot {s}", m.slot);
                }
            }
        }
        Ok(())
    })
}

/// Waits for a line from the parent on stdin; an error if the parent has closed it.
fn parent_says() -> Result<()> {
    std::io::stdout().flush()?;
    if std::io::stdin().lock().read_line(&mut String::new())? == 0 {
        bail!("the bench's parent closed stdin");
    }
    Ok(())
}

/// Child: node `k` of an `n`-tank chain. Prints `matched` once its endpoints have matched,
/// waits for a line on stdin, runs, prints `done ELAPSED_S PEAK_RSS_MB`, and keeps its
/// participant until a second line (its last samples may not be acknowledged yet: a
/// participant that leaves at once can take them with it).
fn node_process(n: usize, k: usize, slots: u64, limit: Duration) -> Result<()> {
    let (end, readers) = tank(&Context::Dds(wncs_nodes::context::context()?), n, k)?;
    end.matched(readers, limit)?;
    println!("matched");
    parent_says()?;
    let t0 = Instant::now();
    exchange(&end, slots, &format!("tank{}", k + 1))?;
    println!("done {} {}", t0.elapsed().as_secs_f64(), peak_rss_mb("self"));
    parent_says()
}

/// Child: all `n` tanks in this process on one participant (as `--composed` runs the
/// suite), a thread each; prints `done MATCHED_S ELAPSED_S PEAK_RSS_MB` (elapsed: the
/// slowest tank's, from a common start).
fn composed_process(n: usize, slots: u64, limit: Duration) -> Result<()> {
    let t0 = Instant::now();
    let context = Context::Dds(wncs_nodes::context::context()?);
    let ends = (0..n).map(|k| tank(&context, n, k)).collect::<Result<Vec<_>>>()?;
    for (end, readers) in &ends {
        end.matched(*readers, limit.saturating_sub(t0.elapsed()))?;
    }
    let matched = t0.elapsed().as_secs_f64();
    let start = Arc::new(Barrier::new(n));
    let threads: Vec<_> = ends
        .into_iter()
        .enumerate()
        .map(|(k, (end, _))| {
            let start = Arc::clone(&start);
            std::thread::spawn(move || -> Result<(f64, End)> {
                start.wait();
                let t = Instant::now();
                exchange(&end, slots, &format!("tank{}", k + 1))?;
                Ok((t.elapsed().as_secs_f64(), end))
            })
        })
        .collect();
    // Every tank's writer stays until all tanks are done (one that left could take its
    // last, unacknowledged samples with it).
    let mut elapsed: f64 = 0.0;
    let mut kept_alive = Vec::with_capacity(n);
    for t in threads {
        let (e, end) = t.join().map_err(|_| anyhow!("a tank thread panicked"))??;
        elapsed = elapsed.max(e);
        kept_alive.push(end);
    }
    println!("done {matched} {elapsed} {}", peak_rss_mb("self"));
    Ok(())
}

/// One measured configuration.
#[derive(Clone, Copy)]
struct Run {
    matched_s: f64,
    slots_per_s: f64,
    peak_rss_mb: f64,
}

/// The child processes of a measurement, killed (and waited for) when dropped: on every
/// path out of [`supervised`], including a failed start halfway through.
struct Children(Vec<Child>);

impl Drop for Children {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Children of this bench with `args`, stdin and stdout piped, each stopped if this process
/// dies; their stdout lines go to one channel as `(child, line)`.
fn spawn(args: &[Vec<String>], tx: &mpsc::Sender<(usize, String)>) -> Result<Children> {
    let exe = std::env::current_exe().context("this bench's path")?;
    let mut children = Children(Vec::new());
    for (i, a) in args.iter().enumerate() {
        let mut cmd = Command::new(&exe);
        cmd.args(a).stdin(Stdio::piped()).stdout(Stdio::piped());
        die_with_parent(&mut cmd);
        let mut child = cmd.spawn().with_context(|| format!("starting {exe:?} {a:?}"))?;
        let out = child.stdout.take().context("a child's stdout")?;
        let tx = tx.clone();
        std::thread::spawn(move || {
            for l in BufReader::new(out).lines().map_while(Result::ok) {
                let _ = tx.send((i, l));
            }
        });
        children.0.push(child);
    }
    Ok(children)
}

/// The `want` lines starting with `prefix` (one per child) by `deadline`, by child.
fn lines(rx: &mpsc::Receiver<(usize, String)>, prefix: &str, want: usize, deadline: Instant) -> Result<Vec<String>> {
    let mut got: Vec<Option<String>> = vec![None; want];
    while got.iter().any(Option::is_none) {
        let left = deadline.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok((i, l)) if l.starts_with(prefix) => got[i] = Some(l),
            Ok(_) => {}
            Err(e) => {
                let missing = got.iter().filter(|g| g.is_none()).count();
                match e {
                    mpsc::RecvTimeoutError::Timeout => {
                        bail!("{missing} of {want} children did not say `{prefix}` in time")
                    }
                    mpsc::RecvTimeoutError::Disconnected => {
                        bail!("{missing} of {want} children ended without `{prefix}`")
                    }
                }
            }
        }
    }
    Ok(got.into_iter().flatten().collect())
}

/// The `count` numbers of a `done ...` line.
fn numbers(line: &str, count: usize) -> Result<Vec<f64>> {
    let v: Vec<f64> = line
        .split_whitespace()
        .skip(1)
        .map(|v| v.parse().with_context(|| format!("child line `{line}`")))
        .collect::<Result<_>>()?;
    if v.len() != count {
        bail!("child line `{line}`: {count} numbers expected");
    }
    Ok(v)
}

/// Runs children `args` through `f`, which has until `limit` from now; the children are
/// killed afterwards whatever happened (they have said all they will by then).
fn supervised<T>(
    args: &[Vec<String>],
    limit: Duration,
    f: impl FnOnce(&mut [Child], &mpsc::Receiver<(usize, String)>, Instant) -> Result<T>,
) -> Result<T> {
    let (tx, rx) = mpsc::channel();
    let mut children = spawn(args, &tx)?;
    drop(tx); // the channel ends when every child's stdout has
    f(&mut children.0, &rx, Instant::now() + limit)
}

/// The slots of a run at chain length `n`: `--slots` at N = 3, scaled by 3/N (about the
/// same number of samples at every size), but no fewer than `min(--slots, 100)`.
fn slots_at(o: &Options, n: usize) -> u64 {
    (o.slots.saturating_mul(3) / n as u64).max(o.slots.min(100))
}

fn run_composed(n: usize, o: &Options) -> Result<Run> {
    let slots = slots_at(o, n);
    let args = vec![vec![
        "--composed".into(),
        "--tanks".into(),
        n.to_string(),
        "--slots".into(),
        slots.to_string(),
        "--limit".into(),
        o.limit.as_secs().to_string(),
    ]];
    supervised(&args, o.limit.saturating_mul(2), |_, rx, deadline| {
        let done = numbers(&lines(rx, "done", 1, deadline)?[0], 3)?;
        Ok(Run { matched_s: done[0], slots_per_s: slots as f64 / done[1], peak_rss_mb: done[2] })
    })
}

fn run_processes(n: usize, o: &Options) -> Result<Run> {
    let slots = slots_at(o, n);
    let args: Vec<Vec<String>> = (0..n)
        .map(|k| {
            [
                "--tanks",
                &n.to_string(),
                "--node",
                &k.to_string(),
                "--slots",
                &slots.to_string(),
                "--limit",
                &o.limit.as_secs().to_string(),
            ]
            .map(String::from)
            .to_vec()
        })
        .collect();
    let t0 = Instant::now();
    supervised(&args, o.limit.saturating_mul(2), |children, rx, deadline| {
        lines(rx, "matched", n, t0 + o.limit)?;
        let matched_s = t0.elapsed().as_secs_f64();
        for c in children.iter_mut() {
            c.stdin.as_mut().context("a child's stdin")?.write_all(b"go\n")?;
        }
        let done = lines(rx, "done", n, deadline)?.iter().map(|l| numbers(l, 2)).collect::<Result<Vec<_>>>()?;
        for c in children.iter_mut() {
            c.stdin.as_mut().context("a child's stdin")?.write_all(b"end\n")?;
        }
        let slowest = done.iter().map(|d| d[0]).fold(0.0, f64::max);
        let rss = done.iter().map(|d| d[1]).sum();
        Ok(Run { matched_s, slots_per_s: slots as f64 / slowest, peak_rss_mb: rss })
    })
}

/// The study: every size up to `--max-n`, composed and one process per node.
fn study(o: &Options) -> Result<()> {
    println!(
        "lockstep coupling exchange of an N-tank chain over DDS, {} slots per run at N = 3 (x 3/N, at least 100), limit {:?}",
        o.slots, o.limit
    );
    println!("| N | composed: matched | slots/s | x real time | peak RSS | processes: matched | slots/s | x real time | peak RSS (sum) |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let mut placements = Placements::new(["composed", "one process per node"]);
    for n in o.sizes() {
        let cells: Vec<String> = [run_composed as fn(usize, &Options) -> Result<Run>, run_processes]
            .into_iter()
            .enumerate()
            .map(|(m, run)| {
                placements.cells(m, n, || {
                    let r = run(n, o)?;
                    let cells = format!(
                        "{:.1} s | {:.0} | {:.2} | {:.0} MB",
                        r.matched_s,
                        r.slots_per_s,
                        r.slots_per_s * 1e-3,
                        r.peak_rss_mb
                    );
                    Ok((r.slots_per_s, cells))
                })
            })
            .collect();
        println!("| {n} | {} |", cells.join(" | "));
    }
    placements.finish("Lockstep coupling exchange over DDS: time per slot", o.plot.as_deref())?;
    Ok(())
}
