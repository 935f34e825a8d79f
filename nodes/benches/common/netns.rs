//! A bench's own network namespace (the suite and security benches include only this part
//! of `common`, and `launcher.rs`).

use anyhow::{bail, Context as _, Result};
use std::process::Command;

/// Runs this bench again, with the same arguments, inside a fresh network namespace
/// `{prefix}-{pid}` with only loopback up (DESIGN.md section 4: no DDS traffic leaves the
/// machine, parallel runs never meet), with `flag` set in its environment; removes the
/// namespace afterwards.
pub fn in_network_namespace(prefix: &str, flag: &str) -> Result<()> {
    let ns = format!("{prefix}-{}", std::process::id());
    let ip = |args: &[&str]| -> Result<()> {
        let s = Command::new("ip").args(args).status().context("running ip(8) (iproute2; needs root)")?;
        if !s.success() {
            bail!("ip {}: {s}", args.join(" "));
        }
        Ok(())
    };
    ip(&["netns", "add", &ns])?;
    let run = ip(&["-n", &ns, "link", "set", "lo", "up", "multicast", "on"]).and_then(|()| {
        let exe = std::env::current_exe().context("this bench's path")?;
        let s = Command::new("ip")
            .args(["netns", "exec", &ns])
            .arg(exe)
            .args(std::env::args_os().skip(1))
            .env(flag, "1")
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
