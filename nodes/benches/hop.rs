//! One DDS hop on loopback: the floor under a lockstep slot and under the realtime
//! sensor-to-estimate path (issue 8).
//!
//! A lockstep slot waits for one exchange of coupling levels between the tank nodes
//! (`/tank{i}/coupling`, Reliable, deep history: [`qos`]), so the suite cannot run more
//! slots per second than one hop's latency allows. Two participants of one process (as
//! `--composed` runs them; RustDDS does not deliver within one participant) play
//! ping-pong with `wncs_msgs/Measurement` samples of a coupling level: the one-way hop
//! is half the round trip. Printed: p50, p99 and max of the hop for the lockstep and the
//! realtime QoS of a coupling topic, and the slots per second one hop per slot allows.
//!
//! ```sh
//! cargo bench -p wncs_nodes --bench hop [-- ROUNDS]     # as root: it makes its own network namespace
//! ```

use anyhow::{anyhow, bail, Context as _, Result};
use ros2_client::{MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile, Subscription};
use std::process::Command;
use std::time::{Duration, Instant};
use wncs_msgs::msg::Measurement;
use wncs_msgs::RosMessage;
use wncs_nodes::qos::{self, TopicClass};
use wncs_nodes::Mode;

/// Set inside the network namespace this bench makes for itself.
const IN_NETNS: &str = "WNCS_HOP_IN_NETNS";
/// The three-tank's period (s), for the QoS functions.
const T_PERIOD: f64 = 0.024;
/// How long one round trip may take before the ping counts as lost and is sent again.
const LOST_AFTER: Duration = Duration::from_millis(100);

fn main() -> Result<()> {
    let rounds: usize = match std::env::args().skip(1).find(|a| !a.starts_with('-')) {
        Some(a) => a.parse().with_context(|| format!("ROUNDS: `{a}` is not a count"))?,
        None => 5000,
    };
    if std::env::var_os(IN_NETNS).is_none() {
        return in_network_namespace();
    }
    println!("one DDS hop on loopback (two participants of one process, ping-pong), {rounds} rounds");
    println!("| QoS | one-way p50 | p99 | max | resent | slots/s at one hop per slot (p50) |");
    println!("| --- | --- | --- | --- | --- | --- |");
    for mode in [Mode::Lockstep, Mode::Realtime] {
        let q = qos::qos(TopicClass::Periodic { t_cyc: 0.001 }, mode, T_PERIOD);
        let (mut hops, resent) = ping_pong(&q, rounds)?;
        hops.sort_by(f64::total_cmp);
        let at = |p: f64| hops[((hops.len() - 1) as f64 * p).round() as usize];
        let name = match mode {
            Mode::Lockstep => "lockstep (Reliable, KeepLast 4096)",
            Mode::Realtime => "realtime (BestEffort, KeepLast 1)",
        };
        println!(
            "| {name} | {:.0} us | {:.0} us | {:.0} us | {resent} | {:.0} |",
            at(0.5),
            at(0.99),
            at(1.0),
            1e6 / at(0.5)
        );
    }
    Ok(())
}

/// Runs this bench again inside a fresh network namespace with only loopback up
/// (DESIGN.md section 4: no DDS traffic leaves the machine, parallel runs never meet).
fn in_network_namespace() -> Result<()> {
    let ns = format!("wncs-hop-{}", std::process::id());
    let ip = |args: &[&str]| -> Result<()> {
        let s = Command::new("ip").args(args).status().context("running ip(8) (iproute2; needs root)")?;
        if !s.success() {
            bail!("ip {}: {s}", args.join(" "));
        }
        Ok(())
    };
    ip(&["netns", "add", &ns])?;
    let run = ip(&["-n", &ns, "link", "set", "lo", "up"]).and_then(|()| {
        let exe = std::env::current_exe().context("this bench's path")?;
        let s = Command::new("ip")
            .args(["netns", "exec", &ns])
            .arg(exe)
            .args(std::env::args().skip(1))
            .env(IN_NETNS, "1")
            .status()
            .context("ip netns exec")?;
        if !s.success() {
            bail!("the bench inside {ns}: {s}");
        }
        Ok(())
    });
    let removed = ip(&["netns", "del", &ns]);
    run.and(removed)
}

/// A node on a participant of its own, with a publisher on `out` and a subscription on
/// `input`, both with QoS `q` (the subscription without deadline and lease, [`qos::reader`]).
struct End {
    node: Node,
    publisher: Publisher<Measurement>,
    subscription: Subscription<Measurement>,
}

impl End {
    fn new(name: &str, out: &str, input: &str, q: &QosProfile) -> Result<End> {
        let context = wncs_nodes::context::context()?;
        let mut node = context
            .new_node(NodeName::new("/", name).map_err(|e| anyhow!("{name}: {e:?}"))?, NodeOptions::new())
            .with_context(|| format!("creating node {name}"))?;
        // The spinner keeps the node's view of matched peers current.
        let spinner = node.spinner().with_context(|| format!("{name}: spinner"))?;
        smol::spawn(async move {
            let _ = spinner.spin().await;
        })
        .detach();
        let type_name = MessageTypeName::new(Measurement::PACKAGE, Measurement::NAME);
        let topic = |t: &str| {
            let n = Name::parse(t).map_err(|e| anyhow!("{t}: {e:?}"))?;
            node.create_topic(&n, type_name.clone(), q).with_context(|| format!("topic {t}"))
        };
        let (out_topic, in_topic) = (topic(out)?, topic(input)?);
        let publisher = node.create_publisher(&out_topic, None).context("publisher")?;
        let subscription = node.create_subscription(&in_topic, Some(qos::reader(q.clone()))).context("subscription")?;
        Ok(End { node, publisher, subscription })
    }

    /// Waits (up to 30 s) until both endpoints have matched their peer.
    fn matched(&self) -> Result<()> {
        let started = Instant::now();
        while self.publisher.get_subscription_count(&self.node) == 0
            || self.subscription.get_publisher_count(&self.node) == 0
        {
            if started.elapsed() > Duration::from_secs(30) {
                bail!("no match within 30 s");
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok(())
    }
}

fn sample(seq: u64) -> Measurement {
    Measurement {
        header: wncs_msgs::slot_header(seq, 1e-3, "hop"),
        slot: seq,
        subsystem: 0,
        values: vec![0.4],
        valid: vec![true],
    }
}

/// `rounds` round trips with QoS `q`: the one-way hops (us, half of each round trip) and
/// how many pings were sent again after [`LOST_AFTER`] (BestEffort may drop one).
fn ping_pong(q: &QosProfile, rounds: usize) -> Result<(Vec<f64>, usize)> {
    let ping = End::new("hop_ping", "/hop/ping", "/hop/pong", q)?;
    let pong = End::new("hop_pong", "/hop/pong", "/hop/ping", q)?;
    ping.matched()?;
    pong.matched()?;
    let total = rounds as u64 + 1;
    let echo = std::thread::spawn(move || -> Result<()> {
        smol::block_on(async {
            loop {
                let (m, _) = pong.subscription.async_take().await.map_err(|e| anyhow!("pong: {e:?}"))?;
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
            ping.publisher.publish(sample(seq)).map_err(|e| anyhow!("ping: {e:?}"))?;
            let mut tries = 1;
            loop {
                let take = async { Some(ping.subscription.async_take().await) };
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
                        ping.publisher.publish(sample(seq)).map_err(|e| anyhow!("ping: {e:?}"))?;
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
