//! A private network namespace per test (lo only), so DDS runs never see each other or
//! leave the machine, and the runs of the node suite inside it. Each test binary uses the
//! part it needs.
#![allow(dead_code)]

use std::path::Path;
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
    pub fn run(&self, program: &Path, args: &[&str]) -> Output {
        self.command(program).args(args).output().expect("ip netns exec runs")
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        let _ = Command::new("ip").args(["netns", "del", &self.name]).status();
    }
}
