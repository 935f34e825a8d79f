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
        let ok = |args: &[&str]| {
            let s = Command::new("ip").args(args).status().expect("ip(8) runs (iproute2, as root)");
            assert!(s.success(), "ip {args:?} failed");
        };
        ok(&["netns", "add", &name]);
        ok(&["-n", &name, "link", "set", "lo", "up"]);
        Netns { name }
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
pub fn read_trace(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines.map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect()).collect();
    (header, rows)
}
