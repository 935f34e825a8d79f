//! A private network namespace per test (lo only), so DDS runs never see each other or
//! leave the machine, and the runs of the node suite inside it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

static NEXT: AtomicUsize = AtomicUsize::new(0);

/// A network namespace with only a loopback interface, deleted on drop.
pub struct Netns {
    pub name: String,
}

impl Netns {
    pub fn new() -> Netns {
        let name = format!("wncs-t{}-{}", std::process::id(), NEXT.fetch_add(1, Ordering::SeqCst));
        ip(&["netns", "add", &name]);
        let ns = Netns { name }; // deleted on drop from here on, even if the next step fails
        ns.loopback_up();
        ns
    }

    /// `lo` up, with the MULTICAST flag (see wncs_nodes::context).
    fn loopback_up(&self) {
        ip(&["-n", &self.name, "link", "set", "lo", "up", "multicast", "on"]);
    }

    /// The namespace made anew, empty: the DDS participants of processes killed in it
    /// would stay in the discovery of the next run until their lease ends, and a suite
    /// refuses to start beside writers that are not of its run.
    fn renew(&self) {
        ip(&["netns", "del", &self.name]);
        ip(&["netns", "add", &self.name]);
        self.loopback_up();
    }

    /// `program` to run inside the namespace, as the kilted distribution.
    pub fn command(&self, program: &Path) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.name]).arg(program).env("ROS_DISTRO", "kilted");
        c
    }

    /// Runs `program args` inside the namespace.
    #[allow(dead_code)] // the impairment test spawns its nodes through `command`
    pub fn run(&self, program: &Path, args: &[&str]) -> Output {
        self.command(program).args(args).output().expect("ip netns exec runs")
    }

    /// Runs a launch of the node suite like [`Self::run`], but one that has not ended after
    /// `limit` is killed (with every process of the namespace) and run once more in the
    /// namespace made anew: RustDDS 0.15.1 can deadlock at start-up (docs/nodes-notes.md). A
    /// second hang fails.
    #[allow(dead_code)] // not every test binary launches a lockstep suite
    pub fn run_launch(&self, program: &Path, args: &[&str], limit: std::time::Duration) -> Output {
        for attempt in 1..=2 {
            match self.run_within(program, args, limit) {
                Some(out) => return out,
                None => {
                    eprintln!("launch {args:?} still running after {limit:?} (attempt {attempt}): killed");
                    self.renew();
                }
            }
        }
        panic!("launch {args:?} hung twice (see Netns::run_launch)");
    }

    /// `program args` inside the namespace; `None` (and every process of the namespace
    /// killed) if it has not ended within `limit`.
    pub fn run_within(&self, program: &Path, args: &[&str], limit: std::time::Duration) -> Option<Output> {
        let child = self
            .command(program)
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("ip netns exec runs");
        let pid = child.id();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || tx.send(child.wait_with_output().expect("the launch's output")));
        match rx.recv_timeout(limit) {
            Ok(out) => Some(out),
            Err(_) => {
                // Every process of the namespace: a deadlocked node ignores the SIGTERM its
                // launcher's death sends it.
                let pids = Command::new("ip").args(["netns", "pids", &self.name]).output().expect("ip netns pids");
                for p in String::from_utf8_lossy(&pids.stdout).split_whitespace().chain([pid.to_string().as_str()]) {
                    let _ = Command::new("kill").args(["-KILL", p]).status();
                }
                let _ = rx.recv();
                None
            }
        }
    }
}

/// Runs `ip args`, which must succeed.
fn ip(args: &[&str]) {
    let s = Command::new("ip").args(args).status().expect("ip(8) runs (iproute2, as root)");
    assert!(s.success(), "ip {args:?} failed");
}

impl Drop for Netns {
    fn drop(&mut self) {
        let _ = Command::new("ip").args(["netns", "del", &self.name]).status();
    }
}

/// A file of `nodes/tests/data`.
pub fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

/// The rows of a trace.csv as numbers (shortest round-trip decimals parse back exactly).
#[allow(dead_code)] // not every test binary reads a trace
pub fn read_trace(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines.map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect()).collect();
    (header, rows)
}

/// A bag of forged /tank1/level samples, 0.3 m above the level, for every slot of `slots`,
/// logged 1 ms apart.
#[allow(dead_code)] // for the isolation and security tests
pub fn forged_bag(dir: &Path, slots: u64) -> PathBuf {
    let bag = dir.join("forged");
    let mut w = wncs_bag::Writer::create(&bag, wncs_bag::WriterOptions::default()).unwrap();
    let spec = wncs_bag::TopicSpec {
        name: "/tank1/level".into(),
        type_name: "wncs_msgs/msg/Measurement".into(),
        schema: wncs_msgs::ros2msg_schema("wncs_msgs/msg/Measurement").unwrap(),
        type_hash: wncs_msgs::type_hash("wncs_msgs/msg/Measurement").unwrap().into(),
        offered_qos_profiles: String::new(),
    };
    let channel = w.add_topic(&spec).unwrap();
    for slot in 0..slots {
        let m = wncs_msgs::msg::Measurement {
            header: wncs_msgs::slot_header(slot, 0.001, "tank1"),
            slot,
            subsystem: 0,
            values: vec![0.3 + 0.15],
            valid: vec![true],
        };
        let data = wncs_nodes::cdr::encode("/tank1/level", &m).unwrap();
        let t = 1_000_000 * (slot + 1);
        w.write(channel, t, t, &data).unwrap();
    }
    w.finish().unwrap();
    bag
}
