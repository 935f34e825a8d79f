//! Network-level impairment across hosts (issue 6, deliverable 5): the plant side (clock,
//! tanks, pumps, coordinator1) in one network namespace, the estimator side (mcu,
//! supervisor) in another, joined by a veth pair, one process per node in realtime with
//! `ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET` so the participants discover each other across
//! the link. The link then loses 10 % of the UDP packets and delays the rest by 5 ms, in
//! both directions: iptables `statistic` DROP for the loss, NFQUEUE with a userspace
//! delayer (below, raw netfilter netlink) for the delay, because the kernel here has no
//! `sch_netem` (research/interop.md). The suite must keep estimating: every node exits 0,
//! the supervisor's watchdog counts the losses, the sensor-to-estimate latency shows the
//! delay, and the fault estimates stay finite and near the injected faults.
//!
//! Over Zenoh the same run goes through a router on each side, the two connected over TCP
//! across the link, whose TCP packets are lost and delayed instead.
//!
//! Every address lives inside the two namespaces the test creates; dropping [`Link`]
//! removes the rules, the namespaces and with them the veth pair, also when the test fails.

mod common;

use common::{data, read_trace, Netns};
use std::collections::VecDeque;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use wncs_nodes::runtime::NotReady;

/// Loss probability of each direction of the link.
const LOSS: f64 = 0.10;
/// Delay of each direction of the link.
const DELAY: Duration = Duration::from_millis(5);
/// The NFQUEUE number (per network namespace, so parallel runs do not meet).
const QUEUE: u16 = 7;
/// Periods of the run: 24 s of plant time on 1 ms slots (24 slots per period).
const PERIODS: u64 = 1000;
/// Estimator units per period of the sampling schedule.
const UNITS_PER_PERIOD: u64 = 4;

const PLANT_SIDE: [&str; 7] = ["clock", "tank1", "tank2", "tank3", "pump1", "pump2", "coordinator1"];
const ESTIMATOR_SIDE: [&str; 2] = ["mcu", "supervisor"];

fn run(program: &str, args: &[&str]) -> String {
    let out = Command::new(program).args(args).output().unwrap_or_else(|e| panic!("{program} runs: {e}"));
    assert!(out.status.success(), "{program} {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Two private network namespaces joined by a veth pair with private addresses; dropping
/// it deletes the namespaces, and with them the pair and the rules.
struct Link {
    a: Netns,
    b: Netns,
    veth_a: String,
}

impl Link {
    fn new() -> Link {
        let (a, b) = (Netns::new(), Netns::new());
        static LINKS: AtomicU32 = AtomicU32::new(0);
        let id = std::process::id() % 1_000_000;
        let n = LINKS.fetch_add(1, Ordering::Relaxed) % 10;
        let (veth_a, veth_b) = (format!("wi{id}{n}a"), format!("wi{id}{n}b"));
        let (na, nb) = (a.name.as_str(), b.name.as_str());
        run("ip", &["link", "add", &veth_a, "netns", na, "type", "veth", "peer", "name", &veth_b, "netns", nb]);
        run("ip", &["-n", na, "addr", "add", "10.123.0.1/24", "dev", &veth_a]);
        run("ip", &["-n", nb, "addr", "add", "10.123.0.2/24", "dev", &veth_b]);
        run("ip", &["-n", na, "link", "set", &veth_a, "up"]);
        run("ip", &["-n", nb, "link", "set", &veth_b, "up"]);
        Link { a, b, veth_a }
    }

    fn iptables(&self, args: &[&str]) -> String {
        let mut all = vec!["netns", "exec", &self.a.name, "iptables"];
        all.extend(args);
        run("ip", &all)
    }

    /// Both directions, on the plant side's end of the link, packets of `protocol` (`udp`:
    /// every DDS packet; `tcp`: every Zenoh one): first the random drop, then the queue to
    /// the delayer.
    fn impair(&self, protocol: &str) {
        let p = format!("{LOSS}");
        let q = QUEUE.to_string();
        for (chain, dir) in [("OUTPUT", "-o"), ("INPUT", "-i")] {
            let base = ["-A", chain, dir, &self.veth_a, "-p", protocol];
            let mut drop = base.to_vec();
            drop.extend(["-m", "statistic", "--mode", "random", "--probability", &p, "-j", "DROP"]);
            self.iptables(&drop);
            let mut queue = base.to_vec();
            queue.extend(["-j", "NFQUEUE", "--queue-num", &q]);
            self.iptables(&queue);
        }
    }

    /// Waits (up to 60 s) until the estimator side's router has its TCP connection to the
    /// plant side's (`ss` in the estimator side's namespace).
    fn wait_for_the_routers(&self) {
        let end = Instant::now() + Duration::from_secs(60);
        let linked = || {
            let ss = ["netns", "exec", &self.b.name, "ss", "-Htn", "state", "established", "dst", "10.123.0.1:7447"];
            !run("ip", &ss).trim().is_empty()
        };
        while !linked() {
            assert!(Instant::now() < end, "the routers did not connect across the link within 60 s");
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Both chains' [`Link::counters`] once a second has passed without a packet on the
    /// link (up to 30 s).
    fn quiet_counters(&self) -> ((u64, u64), (u64, u64)) {
        let read = || (self.counters("OUTPUT"), self.counters("INPUT"));
        let mut last = read();
        for _ in 0..30 {
            std::thread::sleep(Duration::from_secs(1));
            let now = read();
            if now == last {
                break;
            }
            last = now;
        }
        last
    }

    /// Packets (dropped, queued) of `chain` by the rules' counters.
    fn counters(&self, chain: &str) -> (u64, u64) {
        let text = self.iptables(&["-L", chain, "-v", "-n", "-x"]);
        let mut c = (0, 0);
        for line in text.lines().skip(2) {
            let f: Vec<&str> = line.split_whitespace().collect();
            match f.get(2) {
                Some(&"DROP") => c.0 += f[0].parse::<u64>().unwrap(),
                Some(&"NFQUEUE") => c.1 += f[0].parse::<u64>().unwrap(),
                _ => {}
            }
        }
        c
    }
}

/// `program args` inside namespace `ns`, discovery scoped to the subnet, stderr to `log`.
fn spawn(ns: &Netns, program: &Path, args: &[&str], log: &Path) -> Child {
    spawn_command(ns, program, args, log).spawn().expect("ip netns exec runs")
}

/// The command [`spawn`] runs.
fn spawn_command(ns: &Netns, program: &Path, args: &[&str], log: &Path) -> Command {
    let mut command = ns.command(program);
    command
        .args(args)
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
        .env_remove("ROS_DOMAIN_ID")
        .stdin(Stdio::null())
        .stdout(File::create(log.with_extension("out")).unwrap())
        .stderr(File::create(log).unwrap());
    command
}

/// Kills the node processes still running when dropped (a failed assertion).
struct Nodes(Vec<(String, Child)>);

impl Drop for Nodes {
    fn drop(&mut self) {
        for (_, c) in &mut self.0 {
            if c.try_wait().ok().flatten().is_none() {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
}

/// A userspace NFQUEUE delayer over raw netfilter netlink (`nfnetlink_queue`): holds every
/// queued packet for `DELAY`, then accepts it. Runs on a thread that has entered the
/// namespace, so its netlink socket binds that namespace's queue.
mod delayer {
    use super::*;
    use std::io::Error;

    const NETLINK_NETFILTER: i32 = 12;
    const NFNL_SUBSYS_QUEUE: u16 = 3;
    const NFQNL_MSG_PACKET: u16 = 0;
    const NFQNL_MSG_VERDICT: u16 = 1;
    const NFQNL_MSG_CONFIG: u16 = 2;
    const NFQA_CFG_CMD: u16 = 1;
    const NFQA_CFG_PARAMS: u16 = 2;
    const NFQNL_CFG_CMD_BIND: u8 = 1;
    const NFQNL_COPY_META: u8 = 1;
    const NFQA_PACKET_HDR: u16 = 1;
    const NFQA_VERDICT_HDR: u16 = 2;
    const NF_ACCEPT: u32 = 1;
    const NLM_F_REQUEST: u16 = 1;
    const NLM_F_ACK: u16 = 4;
    const NLMSG_ERROR: u16 = 2;

    /// What the delayer did.
    #[derive(Debug, Default)]
    pub struct Report {
        /// Packets held for the delay and accepted.
        pub packets: usize,
        /// Hold time of each of them (us), sorted.
        pub held_us: Vec<f64>,
        /// Packets accepted early because the delayer was stopping.
        pub released_at_stop: usize,
        /// Receive-buffer overruns (packets the kernel could not queue to us).
        pub overruns: usize,
    }

    pub struct Delayer {
        stop: Arc<AtomicBool>,
        thread: Option<JoinHandle<Report>>,
    }

    impl Delayer {
        /// Starts the delayer in namespace `ns`; returns once the queue is bound.
        pub fn start(ns: &str) -> Delayer {
            let stop = Arc::new(AtomicBool::new(false));
            let (tx, rx) = std::sync::mpsc::channel::<Result<(), String>>();
            let path = PathBuf::from("/var/run/netns").join(ns);
            let flag = stop.clone();
            let thread = std::thread::spawn(move || {
                let fd = match open_in(&path) {
                    Ok(fd) => fd,
                    Err(e) => {
                        let _ = tx.send(Err(e));
                        return Report::default();
                    }
                };
                let _ = tx.send(Ok(()));
                let r = serve(fd, &flag);
                // SAFETY: our own descriptor, closed once (unbinds the queue).
                unsafe { libc::close(fd) };
                r
            });
            rx.recv().expect("delayer thread starts").unwrap_or_else(|e| panic!("NFQUEUE delayer: {e}"));
            Delayer { stop, thread: Some(thread) }
        }

        /// Accepts every held packet, unbinds and reports.
        pub fn finish(mut self) -> Report {
            self.stop.store(true, Ordering::SeqCst);
            self.thread.take().unwrap().join().expect("delayer thread")
        }
    }

    impl Drop for Delayer {
        fn drop(&mut self) {
            self.stop.store(true, Ordering::SeqCst);
            if let Some(t) = self.thread.take() {
                let _ = t.join();
            }
        }
    }

    fn os(what: &str) -> String {
        format!("{what}: {}", Error::last_os_error())
    }

    /// Enters the namespace at `path` (this thread only), opens the netlink socket and
    /// binds queue `QUEUE` with metadata-only copies.
    fn open_in(path: &Path) -> Result<i32, String> {
        let ns = File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
        use std::os::fd::AsRawFd;
        // SAFETY: plain syscalls on descriptors we own; setns moves only this thread.
        unsafe {
            if libc::setns(ns.as_raw_fd(), libc::CLONE_NEWNET) != 0 {
                return Err(os("setns"));
            }
            let fd = libc::socket(libc::AF_NETLINK, libc::SOCK_RAW | libc::SOCK_CLOEXEC, NETLINK_NETFILTER);
            if fd < 0 {
                return Err(os("socket(AF_NETLINK, NETLINK_NETFILTER)"));
            }
            let size: libc::c_int = 8 << 20;
            libc::setsockopt(
                fd,
                libc::SOL_SOCKET,
                libc::SO_RCVBUFFORCE,
                &size as *const _ as *const libc::c_void,
                std::mem::size_of::<libc::c_int>() as u32,
            );
            let mut addr: libc::sockaddr_nl = std::mem::zeroed();
            addr.nl_family = libc::AF_NETLINK as u16;
            if libc::bind(
                fd,
                &addr as *const _ as *const libc::sockaddr,
                std::mem::size_of::<libc::sockaddr_nl>() as u32,
            ) != 0
            {
                return Err(os("bind(netlink)"));
            }
            // Bind the queue (the command's protocol family is ignored by kernels >= 3.8).
            let cmd = [NFQNL_CFG_CMD_BIND, 0, 0, libc::AF_INET as u8];
            request(fd, 1, &message(NFQNL_MSG_CONFIG, NLM_F_REQUEST | NLM_F_ACK, 1, &[(NFQA_CFG_CMD, &cmd)]))?;
            // struct nfqnl_msg_config_params (packed): copy_range (be32), copy_mode.
            let params = [0, 0, 0, 0, NFQNL_COPY_META];
            request(fd, 2, &message(NFQNL_MSG_CONFIG, NLM_F_REQUEST | NLM_F_ACK, 2, &[(NFQA_CFG_PARAMS, &params)]))?;
            Ok(fd)
        }
    }

    /// A netfilter-queue message of `kind` for `QUEUE` with attributes `attrs`.
    fn message(kind: u16, flags: u16, seq: u32, attrs: &[(u16, &[u8])]) -> Vec<u8> {
        let mut m = vec![0u8; 16];
        m.extend([libc::AF_UNSPEC as u8, 0]); // nfgenmsg: family, version
        m.extend(QUEUE.to_be_bytes()); // res_id
        for (ty, payload) in attrs {
            m.extend(((4 + payload.len()) as u16).to_ne_bytes());
            m.extend(ty.to_ne_bytes());
            m.extend(*payload);
            m.resize(m.len().next_multiple_of(4), 0);
        }
        let len = m.len() as u32;
        m[0..4].copy_from_slice(&len.to_ne_bytes());
        m[4..6].copy_from_slice(&((NFNL_SUBSYS_QUEUE << 8) | kind).to_ne_bytes());
        m[6..8].copy_from_slice(&flags.to_ne_bytes());
        m[8..12].copy_from_slice(&seq.to_ne_bytes());
        m
    }

    fn send(fd: i32, m: &[u8]) -> Result<(), String> {
        // SAFETY: sendto(2) of a buffer we own to the kernel's netlink address.
        unsafe {
            let mut addr: libc::sockaddr_nl = std::mem::zeroed();
            addr.nl_family = libc::AF_NETLINK as u16;
            let n = libc::sendto(
                fd,
                m.as_ptr() as *const libc::c_void,
                m.len(),
                0,
                &addr as *const _ as *const libc::sockaddr,
                std::mem::size_of::<libc::sockaddr_nl>() as u32,
            );
            if n < 0 {
                return Err(os("sendto(netlink)"));
            }
        }
        Ok(())
    }

    /// Sends `m` and waits for the kernel's acknowledgement of `seq`.
    fn request(fd: i32, seq: u32, m: &[u8]) -> Result<(), String> {
        send(fd, m)?;
        let mut buf = vec![0u8; 8192];
        loop {
            // SAFETY: recv(2) into a buffer we own.
            let n = unsafe { libc::recv(fd, buf.as_mut_ptr() as *mut libc::c_void, buf.len(), 0) };
            if n < 0 {
                return Err(os("recv(netlink ack)"));
            }
            for (ty, msg_seq, body) in messages(&buf[..n as usize]) {
                if ty == NLMSG_ERROR && msg_seq == seq {
                    let err = i32::from_ne_bytes(body[0..4].try_into().unwrap());
                    return if err == 0 {
                        Ok(())
                    } else {
                        Err(format!("nfnetlink_queue config: {}", Error::from_raw_os_error(-err)))
                    };
                }
            }
        }
    }

    /// The netlink messages of one datagram: (type, seq, payload after the header).
    fn messages(mut buf: &[u8]) -> Vec<(u16, u32, &[u8])> {
        let mut out = Vec::new();
        while buf.len() >= 16 {
            let len = u32::from_ne_bytes(buf[0..4].try_into().unwrap()) as usize;
            if len < 16 || len > buf.len() {
                break;
            }
            let ty = u16::from_ne_bytes(buf[4..6].try_into().unwrap());
            let seq = u32::from_ne_bytes(buf[8..12].try_into().unwrap());
            out.push((ty, seq, &buf[16..len]));
            buf = &buf[len.next_multiple_of(4).min(buf.len())..];
        }
        out
    }

    /// The packet id of a queued-packet message (its NFQA_PACKET_HDR attribute).
    fn packet_id(body: &[u8]) -> Option<u32> {
        let mut attrs = body.get(4..)?; // after nfgenmsg
        while attrs.len() >= 4 {
            let len = u16::from_ne_bytes(attrs[0..2].try_into().unwrap()) as usize;
            let ty = u16::from_ne_bytes(attrs[2..4].try_into().unwrap()) & 0x3fff;
            if len < 4 || len > attrs.len() {
                return None;
            }
            if ty == NFQA_PACKET_HDR && len >= 8 {
                return Some(u32::from_be_bytes(attrs[4..8].try_into().unwrap()));
            }
            attrs = &attrs[len.next_multiple_of(4).min(attrs.len())..];
        }
        None
    }

    fn accept(fd: i32, id: u32) -> Result<(), String> {
        let mut v = NF_ACCEPT.to_be_bytes().to_vec();
        v.extend(id.to_be_bytes());
        send(fd, &message(NFQNL_MSG_VERDICT, NLM_F_REQUEST, 0, &[(NFQA_VERDICT_HDR, &v)]))
    }

    fn serve(fd: i32, stop: &AtomicBool) -> Report {
        let mut report = Report::default();
        let mut held: VecDeque<(u32, Instant)> = VecDeque::new();
        let mut buf = vec![0u8; 1 << 16];
        let packet = (NFNL_SUBSYS_QUEUE << 8) | NFQNL_MSG_PACKET;
        loop {
            let stopping = stop.load(Ordering::SeqCst);
            let now = Instant::now();
            while let Some(&(id, at)) = held.front() {
                if !stopping && now < at + DELAY {
                    break;
                }
                accept(fd, id).expect("NFQUEUE verdict");
                if now < at + DELAY {
                    report.released_at_stop += 1;
                } else {
                    report.held_us.push(now.duration_since(at).as_secs_f64() * 1e6);
                }
                held.pop_front();
            }
            if stopping {
                break;
            }
            let wait =
                held.front().map_or(Duration::from_millis(20), |&(_, at)| (at + DELAY).saturating_duration_since(now));
            let ts =
                libc::timespec { tv_sec: wait.as_secs() as libc::time_t, tv_nsec: wait.subsec_nanos() as libc::c_long };
            let mut pfd = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
            // SAFETY: ppoll(2) on one descriptor we own.
            if unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) } <= 0 {
                continue;
            }
            loop {
                // SAFETY: non-blocking recv(2) into a buffer we own.
                let n = unsafe { libc::recv(fd, buf.as_mut_ptr() as *mut libc::c_void, buf.len(), libc::MSG_DONTWAIT) };
                if n < 0 {
                    if Error::last_os_error().raw_os_error() == Some(libc::ENOBUFS) {
                        report.overruns += 1;
                        continue;
                    }
                    break;
                }
                let at = Instant::now();
                for (ty, _, body) in messages(&buf[..n as usize]) {
                    if ty == packet {
                        if let Some(id) = packet_id(body) {
                            held.push_back((id, at));
                        }
                    }
                }
            }
        }
        report.packets = report.held_us.len();
        report.held_us.sort_by(f64::total_cmp);
        report
    }
}

fn logs(dir: &Path) -> String {
    let mut s = String::new();
    for n in PLANT_SIDE.iter().chain(&ESTIMATOR_SIDE).chain(&["router_a", "router_b"]) {
        let text = std::fs::read_to_string(dir.join(format!("{n}.log"))).unwrap_or_default();
        let tail: Vec<&str> = text.lines().rev().take(15).collect();
        s += &format!("--- {n}\n{}\n", tail.into_iter().rev().collect::<Vec<_>>().join("\n"));
    }
    s
}

/// Two namespaces, 10 % loss and 5 ms delay each way between them, realtime, over DDS:
/// the suite keeps estimating and reports what the network did to it.
#[test]
fn two_namespaces_with_loss_and_delay_keep_estimating() {
    keeps_estimating_across_an_impaired_link("dds");
}

/// The same over Zenoh (issue 26, deliverable 4): each side's nodes clients of their own
/// router, the plant side's router listening on the link and the estimator side's
/// connected to it over TCP, whose packets the link loses and delays.
#[test]
fn two_namespaces_with_loss_and_delay_keep_estimating_over_zenoh_routers() {
    keeps_estimating_across_an_impaired_link("zenoh");
}

/// The impairment run over `middleware` (`dds` or `zenoh`), one at a time: two realtime
/// suites at once would share the machine's two cores.
fn keeps_estimating_across_an_impaired_link(middleware: &str) {
    static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let started = Instant::now();
    let dir = std::env::temp_dir().join(format!("wncs-impairment-{middleware}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("out");
    let launch = data("impairment_launch.yaml");
    let exe = Path::new(env!("CARGO_BIN_EXE_wncs-node"));

    let link = Link::new();
    // The delayer binds its queue before any packet is queued to it (NFQUEUE without a
    // listener drops), then the rules go in, then the nodes start: discovery runs over
    // the impaired link too.
    let delayer = delayer::Delayer::start(&link.a.name);
    link.impair(if middleware == "zenoh" { "tcp" } else { "udp" });
    // Zenoh: a router per side, on every interface of its namespace (discovery range
    // SUBNET), linked before the nodes start, as a deployment's routers run before its nodes.
    let mut routers = Nodes(Vec::new());
    if middleware == "zenoh" {
        routers.0.push(("router_a".into(), spawn(&link.a, exe, &["router"], &dir.join("router_a.log"))));
        let to_a = ["router", "--connect", "tcp/10.123.0.1:7447"];
        routers.0.push(("router_b".into(), spawn(&link.b, exe, &to_a, &dir.join("router_b.log"))));
        link.wait_for_the_routers();
    }

    let periods = PERIODS.to_string();
    // A suite whose clock found nodes not ready (it exits with NotReady's code: RustDDS's
    // start-up deadlock, runtime::NotReady) has run nothing yet: it is started once more,
    // as the launcher does; the link's counters then include the first start's discovery.
    let mut attempt = 1;
    let mut run_started = started;
    let failed = loop {
        let mut nodes = Nodes(Vec::new());
        for (ns, names) in [(&link.a, &PLANT_SIDE[..]), (&link.b, &ESTIMATOR_SIDE[..])] {
            for &name in names {
                let l = launch.to_str().unwrap();
                let mut args = vec!["node", "--launch", l, "--node", name, "--mode", "realtime", "--periods", &periods];
                args.extend(["--middleware", middleware]);
                if name == "supervisor" {
                    args.extend(["--out", out.to_str().unwrap()]);
                }
                let mut command = spawn_command(ns, exe, &args, &dir.join(format!("{name}.log")));
                // Clients of their side's router: as peers, the estimator side's two nodes did
                // not see each other's endpoints on the first start in 3 of 3 runs (their second
                // start did; docs/zenoh.md).
                if middleware == "zenoh" {
                    command.env("ZENOH_CONFIG_OVERRIDE", r#"mode="client";listen/endpoints=[]"#);
                }
                let child = command.spawn().expect("ip netns exec runs");
                nodes.0.push((name.to_string(), child));
            }
        }
        // 24 s of plant time plus start-up (discovery across the impaired link included).
        let limit = Duration::from_secs(80);
        let mut failed = Vec::new();
        let mut not_ready = false;
        for (name, child) in &mut nodes.0 {
            let status = loop {
                if let Some(s) = child.try_wait().unwrap() {
                    break Some(s);
                }
                if run_started.elapsed() > limit {
                    break None;
                }
                std::thread::sleep(Duration::from_millis(50));
            };
            match status {
                Some(s) if s.success() => {}
                Some(s) => {
                    not_ready |= name == "clock" && s.code() == Some(i32::from(NotReady::EXIT_CODE));
                    failed.push(format!("{name} ({s})"));
                }
                None => failed.push(format!("{name} (still running after {limit:?})")),
            }
            if not_ready {
                break; // the others wait for a clock that is gone: stopped on drop
            }
        }
        if !not_ready || attempt == 2 {
            break failed;
        }
        eprintln!("the suite was not ready (attempt {attempt}): {}\n{}", failed.join(", "), logs(&dir));
        attempt += 1;
        run_started = Instant::now();
    };
    let wall = started.elapsed();
    // No traffic on the link from here on: the routers stopped (they would keep their
    // session alive), and the kernel done closing their connections.
    drop(routers);
    let ((out_drop, out_queue), (in_drop, in_queue)) = link.quiet_counters();
    let report = delayer.finish();
    assert!(failed.is_empty(), "node(s) failed: {}\n{}", failed.join(", "), logs(&dir));

    // The link was impaired as asked, both ways.
    for (what, dropped, queued) in
        [("plant -> estimator", out_drop, out_queue), ("estimator -> plant", in_drop, in_queue)]
    {
        let p = dropped as f64 / (dropped + queued) as f64;
        eprintln!("{what}: {dropped} packets dropped, {queued} delayed ({:.1} % loss)", 100.0 * p);
        assert!(queued > 1000 && (0.07..0.13).contains(&p), "{what}: {dropped} dropped, {queued} queued");
    }
    assert!(!report.held_us.is_empty(), "the delayer held no packet");
    let q = |p: f64| report.held_us[((report.held_us.len() - 1) as f64 * p).round() as usize];
    eprintln!(
        "delayer: {} packets held, p50 {:.0} us, p99 {:.0} us, max {:.0} us; {} released at the stop, {} receive overruns",
        report.packets,
        q(0.5),
        q(0.99),
        q(1.0),
        report.released_at_stop,
        report.overruns
    );
    // Every queued packet went through the delayer, unless the kernel could not hand it over
    // (receive-buffer overruns drop packets).
    let through = (report.packets + report.released_at_stop) as u64;
    let queued = out_queue + in_queue;
    if report.overruns == 0 && middleware == "dds" {
        assert_eq!(through, queued, "every queued packet went through the delayer");
    } else if report.overruns == 0 {
        // Over TCP the delayer held 0.2-0.3 % more packets than the rules counted in 3 of 3
        // runs (why is not known), never fewer: up to 1 % more is taken.
        assert!(through >= queued && through <= queued + queued / 100, "{through} held of {queued} queued");
    } else {
        assert!(through <= out_queue + in_queue && through > 0, "{through} of {} queued", out_queue + in_queue);
    }
    assert!(q(0.0) >= DELAY.as_secs_f64() * 1e6 && q(0.5) < 8000.0, "hold times");

    // The supervisor's watchdog saw the losses and summary.json says so; the estimates kept
    // coming.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let dds = &summary["dds"];
    let dds_json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("dds.json")).unwrap()).unwrap();
    assert_eq!(dds, &dds_json, "summary.json's dds is dds.json");
    eprintln!("summary.json dds: {dds}");
    assert_eq!(dds["mode"], "realtime");
    assert_eq!(dds["transport"], middleware);
    let units = PERIODS * UNITS_PER_PERIOD;
    let estimates = dds["estimates"].as_u64().unwrap();
    let missed = dds["estimates_missed"].as_u64().unwrap();
    let levels_missed = dds["levels_missed"].as_u64().unwrap();
    assert_eq!(estimates + missed, units, "every unit accounted for: {dds}");
    // A quarter, far below what quiet and loaded machines reach (docs/nodes-notes.md).
    assert!(estimates >= units / 4, "the suite kept estimating: {dds}");
    assert!(levels_missed > 0, "10 % loss on the levels' way to the supervisor: {dds}");
    // Sensor (plant side) -> coordinator -> mcu (across the link) -> supervisor.
    let p50 = dds["latency_us"][0].as_f64().unwrap();
    assert!(p50 >= DELAY.as_secs_f64() * 1e6, "sensor-to-estimate latency p50 {p50} us includes the link's delay");
    let coordinator = std::fs::read_to_string(dir.join("coordinator1.log")).unwrap_or_default();
    for line in coordinator.lines().filter(|l| l.contains("missed")) {
        eprintln!("{line}");
    }

    // The fault estimates: every one finite, near the injected faults at the end of their
    // windows, with their errors while active in summary.json.
    let (header, rows) = read_trace(&out.join("trace.csv"));
    let col = |name: &str| header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"));
    for f in summary["faults"].as_array().unwrap() {
        let channel = f["channel"].as_str().unwrap();
        let injected = f["injected"].as_f64().unwrap();
        let hc = col(&format!("fhat_{channel}"));
        assert!(rows.iter().all(|r| r[hc].is_finite()), "{channel}: every estimate finite");
        let get = |key: &str| f[key].as_f64().unwrap_or_else(|| panic!("{channel}: no {key}: {f}"));
        let (amplitude, mean_error, max_error) =
            (get("estimated_amplitude"), get("mean_abs_error"), get("max_abs_error"));
        eprintln!(
            "{channel}: injected {injected}, estimated {amplitude:.5}, settling {:?} s; |error| while active mean {mean_error:.5}, max {max_error:.5}",
            f["settling_time_s"].as_f64()
        );
        assert!((amplitude - injected).abs() < 0.1 * injected.abs(), "{channel}: estimated {amplitude}: {f}");
        assert!(mean_error < 0.2 * injected.abs() && max_error >= mean_error, "{channel}: {f}");
    }
    eprintln!("run time {:.1} s (nodes {:.1} s)", started.elapsed().as_secs_f64(), wall.as_secs_f64());
    drop(link);
    let _ = std::fs::remove_dir_all(&dir);
}
