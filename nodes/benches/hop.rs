//! One hop on loopback, over DDS and over Zenoh: the floor under a lockstep slot and
//! under the realtime sensor-to-estimate path (issues 8 and 26).
//!
//! A lockstep slot waits for one exchange of coupling levels between the tank nodes
//! (`/tank{i}/coupling`, Reliable, deep history: [`qos`]), so the suite cannot run more
//! slots per second than one hop's latency allows. Two nodes of one process play ping-pong
//! with `wncs_msgs/Measurement` samples of a coupling level, on one context (as
//! `--composed` runs the suite) and on two (as nodes of separate processes talk, without
//! the process boundary): the one-way hop is half the round trip. Printed: p50, p99 and
//! max of the hop for the lockstep and the realtime QoS of a coupling topic, and the slots
//! per second one hop per slot allows. Every configuration runs over DDS, then over Zenoh
//! (the sessions peers of a router this process starts, unless one runs on the host).
//!
//! ```sh
//! cargo bench -p wncs_nodes --bench hop [-- ROUNDS]     # as root: it makes its own network namespace
//! cargo bench -p wncs_nodes --bench hop -- --help
//! ```

mod common;

use anyhow::{anyhow, bail, Result};
use clap::Parser;
use common::{coupling_qos, sample, End};
use ros2_client::QosProfile;
use std::time::{Duration, Instant};
use wncs_nodes::middleware::{context, Middleware};
use wncs_nodes::Mode;

/// Set inside the network namespace this bench makes for itself.
const IN_NETNS: &str = "WNCS_HOP_IN_NETNS";
/// How long one round trip may take before the ping counts as lost and is sent again.
const LOST_AFTER: Duration = Duration::from_millis(100);

/// The bench's command line.
#[derive(Parser)]
#[command(about = "One hop on loopback, over DDS and over Zenoh: two nodes of one process play ping-pong (as \
                   root: it makes its own network namespace)")]
struct Args {
    /// Round trips per configuration (one more warms the path up).
    #[arg(default_value_t = 5000)]
    rounds: usize,
    /// `cargo bench` passes `--bench`.
    #[arg(long, hide = true)]
    bench: bool,
}

fn main() -> Result<()> {
    let Args { rounds, .. } = Args::parse();
    if std::env::var_os(IN_NETNS).is_none() {
        return common::in_network_namespace("wncs-hop", IN_NETNS);
    }
    println!("one hop on loopback (two nodes of one process, ping-pong), {rounds} rounds");
    println!("| middleware | nodes on | QoS | one-way p50 | p99 | max | resent | slots/s at one hop per slot (p50) |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    // Zenoh's sessions find each other through the host's router (DESIGN.md section 4).
    let _router = wncs_nodes::middleware::zenoh::ensure_router()?;
    let configurations =
        [(true, Mode::Lockstep), (true, Mode::Realtime), (false, Mode::Lockstep), (false, Mode::Realtime)];
    for middleware in [Middleware::Dds, Middleware::Zenoh] {
        for (shared, mode) in configurations {
            hop_row(middleware, shared, mode, rounds)?;
        }
    }
    Ok(())
}

/// One row of the table: `rounds` round trips over `middleware` between two nodes on one
/// context (`shared`) or two, with the coupling QoS of `mode`.
fn hop_row(middleware: Middleware, shared: bool, mode: Mode, rounds: usize) -> Result<()> {
    let (mut hops, resent) = ping_pong(middleware, shared, &coupling_qos(mode), rounds)?;
    hops.sort_by(f64::total_cmp);
    let at = |p: f64| hops[((hops.len() - 1) as f64 * p).round() as usize];
    let name = match mode {
        Mode::Lockstep => "lockstep (Reliable, KeepLast 4096)",
        Mode::Realtime => "realtime (BestEffort, KeepLast 1)",
    };
    let placement = if shared { "one context" } else { "two contexts" };
    println!(
        "| {} | {placement} | {name} | {:.0} us | {:.0} us | {:.0} us | {resent} | {:.0} |",
        middleware.name(),
        at(0.5),
        at(0.99),
        at(1.0),
        1e6 / at(0.5)
    );
    Ok(())
}

/// `rounds` round trips over `middleware` with QoS `q` between two nodes on one context
/// (`shared`) or on two: the one-way hops (us, half of each round trip) and how many pings
/// were sent again after [`LOST_AFTER`] (BestEffort may drop one).
fn ping_pong(middleware: Middleware, shared: bool, q: &QosProfile, rounds: usize) -> Result<(Vec<f64>, usize)> {
    let first = context(middleware, None, "/")?;
    let second = if shared { first.clone() } else { context(middleware, None, "/")? };
    let ping = End::new(&first, "hop_ping", "/hop/ping", &["/hop/pong".into()], q)?;
    let pong = End::new(&second, "hop_pong", "/hop/pong", &["/hop/ping".into()], q)?;
    ping.matched(1, Duration::from_secs(30))?;
    pong.matched(1, Duration::from_secs(30))?;
    let total = rounds as u64 + 1;
    let echo = std::thread::spawn(move || -> Result<()> {
        smol::block_on(async {
            loop {
                let (m, _) = pong.subscriptions[0].async_take().await.map_err(|e| anyhow!("pong: {e:?}"))?;
                pong.publisher.publish(m.clone()).map_err(|e| anyhow!("pong: {e:?}"))?;
                if m.slot >= total {
                    return Ok(());
                }
            }
        })
    });
    let mut hops = Vec::with_capacity(rounds);
    let mut resent = 0;
    smol::block_on(async {
        // Round 0 warms the path up and is not counted; the last one tells the echo to end.
        for seq in 0..=total {
            let sent = Instant::now();
            ping.publisher.publish(sample(seq, "hop")).map_err(|e| anyhow!("ping: {e:?}"))?;
            let mut tries = 1;
            loop {
                let take = async { Some(ping.subscriptions[0].async_take().await) };
                let timer = async {
                    smol::Timer::after(LOST_AFTER).await;
                    None
                };
                match smol::future::or(take, timer).await {
                    Some(Ok((m, _))) if m.slot == seq => break,
                    Some(Ok(_)) => continue, // the echo of a ping sent again
                    Some(Err(e)) => bail!("ping: {e:?}"),
                    None if tries == 50 => bail!("no echo of ping {seq} after {tries} tries"),
                    None => {
                        tries += 1;
                        resent += 1;
                        ping.publisher.publish(sample(seq, "hop")).map_err(|e| anyhow!("ping: {e:?}"))?;
                    }
                }
            }
            if (1..total).contains(&seq) {
                hops.push(sent.elapsed().as_secs_f64() * 1e6 / 2.0);
            }
        }
        Ok::<(), anyhow::Error>(())
    })?;
    echo.join().map_err(|_| anyhow!("the echo thread panicked"))??;
    Ok((hops, resent))
}
