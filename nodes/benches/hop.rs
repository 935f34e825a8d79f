//! One DDS hop on loopback: the floor under a lockstep slot and under the realtime
//! sensor-to-estimate path (issue 8).
//!
//! A lockstep slot waits for one exchange of coupling levels between the tank nodes
//! (`/tank{i}/coupling`, Reliable, deep history: [`qos`]), so the suite cannot run more
//! slots per second than one hop's latency allows. Two nodes of one process play ping-pong
//! with `wncs_msgs/Measurement` samples of a coupling level, on one participant (as
//! `--composed` runs the suite) and on two (as nodes of separate processes talk, without
//! the process boundary): the one-way hop is half the round trip. Printed: p50, p99 and
//! max of the hop for the lockstep and the realtime QoS of a coupling topic, and the slots
//! per second one hop per slot allows.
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
use wncs_nodes::context::context;
use wncs_nodes::Mode;

/// Set inside the network namespace this bench makes for itself.
const IN_NETNS: &str = "WNCS_HOP_IN_NETNS";
/// How long one round trip may take before the ping counts as lost and is sent again.
const LOST_AFTER: Duration = Duration::from_millis(100);

/// The bench's command line.
#[derive(Parser)]
#[command(about = "One DDS hop on loopback: two nodes of one process play ping-pong (as root: it makes its own \
                   network namespace)")]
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
    println!("one DDS hop on loopback (two nodes of one process, ping-pong), {rounds} rounds");
    println!("| nodes on | QoS | one-way p50 | p99 | max | resent | slots/s at one hop per slot (p50) |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for (shared, mode) in
        [(true, Mode::Lockstep), (true, Mode::Realtime), (false, Mode::Lockstep), (false, Mode::Realtime)]
    {
        let (mut hops, resent) = ping_pong(shared, &coupling_qos(mode), rounds)?;
        hops.sort_by(f64::total_cmp);
        let at = |p: f64| hops[((hops.len() - 1) as f64 * p).round() as usize];
        let name = match mode {
            Mode::Lockstep => "lockstep (Reliable, KeepLast 4096)",
            Mode::Realtime => "realtime (BestEffort, KeepLast 1)",
        };
        let placement = if shared { "one participant" } else { "two participants" };
        println!(
            "| {placement} | {name} | {:.0} us | {:.0} us | {:.0} us | {resent} | {:.0} |",
            at(0.5),
            at(0.99),
            at(1.0),
            1e6 / at(0.5)
        );
    }
    Ok(())
}

/// `rounds` round trips with QoS `q` between two nodes on one participant (`shared`) or
/// on two: the one-way hops (us, half of each round trip) and how many pings were sent
/// again after [`LOST_AFTER`] (BestEffort may drop one).
fn ping_pong(shared: bool, q: &QosProfile, rounds: usize) -> Result<(Vec<f64>, usize)> {
    let first = context()?;
    let second = if shared { first.clone() } else { context()? };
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
