//! `fault_injector`: proxies every configured topic (`<topic>_raw` in, `<topic>` out) and
//! applies the active injections ([`wncs::sim::injection`]) to each message by its slot.
//!
//! Injections come from the launch file's fault file and live from
//! `/fault_injection/command` (FaultInjection SET replaces by name, CLEAR removes by name
//! or, with an empty name, all) or from the node's services (`wncs_msgs/srv`):
//! `/fault_injector/list_faults` (ListFaults), `/fault_injector/set_fault` (SetFault: the
//! same as a SET, but a rejected fault is answered with the bad field) and
//! `/fault_injector/clear_fault` (ClearFault: the same as a CLEAR, answered with how many
//! were cleared). The command topic and the services go through one code path,
//! [`Faults`]. Every activation and deactivation, at the first message of the proxied
//! topic inside (past) the window, is published on `/fault_injection/events` with the
//! injection's fields and the slot: the ground truth the supervisor scores against.
//!
//! The injector forwards as messages arrive and so never holds the clock back: it reports
//! the whole run done once it is ready. In lockstep a live command acts from the first
//! message of its window not yet forwarded; send it with `start_slot` ahead of the run
//! and the run stays deterministic (the event says from which slot it acted). The services
//! are answered from the same loop without waiting, in both clock modes.

use crate::middleware::{Node, Wire};
use crate::runtime::{node_service, Endpoint, In, NodeCtx, Out};
use crate::suite::topic;
use anyhow::anyhow;
use anyhow::Result;
use ros2_client::dds::Server as DdsServer;
use std::time::{Duration, Instant};
use wncs::sim::injection::{Injection, InjectionSpec, Packet, Proxy};
use wncs_msgs::msg::{Command, FaultInjection, Measurement};
use wncs_msgs::srv::{ClearFault, ClearFaultResponse, ListFaults, ListFaultsResponse, SetFault, SetFaultResponse};
use wncs_msgs::RosService;

/// A proxied message type.
trait Proxied: wncs_msgs::RosMessage + crate::runtime::Slotted {
    fn packet(&self, unit: usize) -> Packet;
    fn with(&self, p: &Packet) -> Self;
}

impl Proxied for Measurement {
    fn packet(&self, unit: usize) -> Packet {
        let valid = (0..self.values.len()).map(|i| self.valid.get(i).copied().unwrap_or(true)).collect();
        Packet { slot: self.slot, unit, values: self.values.clone(), valid }
    }
    fn with(&self, p: &Packet) -> Self {
        Measurement { values: p.values.clone(), valid: p.valid.clone(), ..self.clone() }
    }
}

/// A command counts from the slot it is in force (an actuator fault's window is the time
/// the pump runs with it). It has no validity flags: a lost command carries no finite
/// value, which a pump ignores (it holds the last one).
impl Proxied for Command {
    fn packet(&self, unit: usize) -> Packet {
        Packet { slot: self.apply_from_slot, unit, values: self.values.clone(), valid: vec![true; self.values.len()] }
    }
    fn with(&self, p: &Packet) -> Self {
        let values = p.values.iter().zip(&p.valid).map(|(v, ok)| if *ok { *v } else { f64::NAN }).collect();
        Command { values, ..self.clone() }
    }
}

/// One proxied topic.
struct Link<M: Proxied> {
    topic: String,
    input: In<M>,
    output: Out<M>,
    proxy: Proxy,
    /// The message held for a reorder and since when (wall time).
    held: Option<(M, Instant)>,
    /// How long a reorder holds a message at most: the topic's cycle.
    hold_limit: Duration,
}

/// Activation bookkeeping of one injection.
struct Live {
    injection: Injection,
    activated: bool,
    deactivated: bool,
    cleared: bool,
}

impl Live {
    fn new(injection: Injection) -> Self {
        Live { injection, activated: false, deactivated: false, cleared: false }
    }
}

/// The injector's faults and what a SET, a CLEAR and a listing do to them: the one code
/// path of `/fault_injection/command` and the services.
struct Faults {
    /// Every injection set so far, cleared ones too until their deactivation is published.
    live: Vec<Live>,
    /// The proxied topics (a fault on another one is rejected).
    proxied: Vec<String>,
    /// TDMA units a period: the length of a drop pattern.
    theta: usize,
}

impl Faults {
    /// The faults of the fault file, for the `proxied` topics of a schedule of `theta` units.
    fn new(injections: &[Injection], proxied: &[String], theta: usize) -> Self {
        Faults { live: injections.iter().cloned().map(Live::new).collect(), proxied: proxied.to_vec(), theta }
    }

    /// SET `c` (its `action` is not looked at): replaces the fault of the same name, which
    /// stops acting now (its deactivation event goes out with the next message of its
    /// topic). Returns what was set, or the bad field and why (`"kind: unknown kind `x`"`);
    /// a rejected fault changes nothing.
    fn set(&mut self, c: &FaultInjection) -> Result<String, String> {
        if c.name.is_empty() {
            return Err("name: must not be empty (a CLEAR of the empty name clears every fault)".into());
        }
        let i = spec_of(c).build().map_err(|(field, m)| format!("{field}: {m}"))?;
        if !c.pattern.is_empty() && c.pattern.len() != self.theta {
            return Err(format!("pattern: needs {} entries, one per TDMA unit, not {}", self.theta, c.pattern.len()));
        }
        if !self.proxied.contains(&i.topic) {
            return Err(format!("topic: {} is not a proxied topic (proxied: {:?})", i.topic, self.proxied));
        }
        let done = format!(
            "SET {} on {} ({} {}) slots {}..{}",
            i.name,
            i.topic,
            i.kind.name(),
            i.magnitude,
            i.start_slot,
            c.end_slot
        );
        self.clear(&i.name);
        self.live.push(Live::new(i));
        Ok(done)
    }

    /// CLEAR the fault `name` or, with an empty name, every fault: each ends at the next
    /// message of its topic (the deactivation event names that slot). Returns how many
    /// faults were cleared.
    fn clear(&mut self, name: &str) -> usize {
        let mut cleared = 0;
        for l in self.live.iter_mut().filter(|l| !l.cleared && (name.is_empty() || l.injection.name == name)) {
            l.cleared = true;
            cleared += 1;
        }
        cleared
    }

    /// The faults not cleared, as SET commands stamped at slot 0 (`t_slot` seconds a slot),
    /// and per fault whether it acts now (activated, not yet deactivated).
    fn list(&self, t_slot: f64) -> ListFaultsResponse {
        let listed = self.live.iter().filter(|l| !l.cleared);
        ListFaultsResponse {
            faults: listed.clone().map(|l| event(t_slot, FaultInjection::SET, &l.injection, 0)).collect(),
            active: listed.map(|l| l.activated && !l.deactivated).collect(),
        }
    }
}

/// What a CLEAR of `name` that cleared `n` faults reports.
fn cleared_message(name: &str, n: usize) -> String {
    match (name.is_empty(), n) {
        (true, _) => format!("CLEAR all: {n} cleared"),
        (false, 0) => format!("CLEAR {name}: no fault of that name"),
        (false, _) => format!("CLEAR {name}: {n} cleared"),
    }
}

/// The DDS server of `S`, its messages wrapped for ros2-client.
type DdsServerOf<S> = DdsServer<Wire<<S as RosService>::Request>, Wire<<S as RosService>::Response>>;

/// A service's server on the node's middleware.
enum Server<S: RosService> {
    /// On DDS, with the DDS-RPC mapping of rmw_fastrtps ([`node_service`]).
    Dds(Box<DdsServerOf<S>>),
    /// On Zenoh, as rmw_zenoh serves it.
    #[cfg(feature = "zenoh")]
    Zenoh(crate::middleware::zenoh::Server<S>),
}

/// A service of the injector, answered from its loop.
struct Service<S: RosService> {
    server: Server<S>,
    /// The service's name, for the log.
    name: String,
    /// Its reply topic on DDS (`rr/<node>/<base>Reply`).
    reply: String,
}

impl<S: RosService> Service<S> {
    /// Serves `S` as `~/<base>` of the node (`/fault_injector/<base>`).
    fn new(ctx: &mut NodeCtx<'_>, base: &str) -> Result<Self> {
        let server = match &mut ctx.node {
            Node::Dds(node) => Server::Dds(Box::new(node_service(node, &ctx.name, base, S::PACKAGE, S::NAME)?)),
            #[cfg(feature = "zenoh")]
            Node::Zenoh(node) => {
                Server::Zenoh(node.create_server(&format!("/{}/{base}", ctx.name), &crate::runtime::SERVICE_QOS)?)
            }
        };
        Ok(Service { server, name: format!("/{}/{base}", ctx.name), reply: format!("rr/{}/{base}Reply", ctx.name) })
    }

    /// Waits (up to 2 s, blocking the loop) until the DDS client of `id` has a response
    /// reader this node's participant knows: a response sent before is lost, as the
    /// parameter services' `until_reader_of` says. Only a client's first request ever waits.
    fn until_client_reads(&self, ctx: &NodeCtx<'_>, id: &ros2_client::RmwRequestId) {
        let Some(participant) = ctx.context.dds().map(|c| c.domain_participant()) else { return };
        let client = ros2_client::dds::rustdds::GUID::from(id.writer_gid);
        let found = || crate::runtime::reader_found(&participant, &self.reply, client);
        if found() {
            return;
        }
        let end = std::time::Instant::now() + std::time::Duration::from_secs(2);
        while !found() && std::time::Instant::now() < end {
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }

    /// Answers every request that has arrived with `answer`; returns whether there was
    /// one. A request that cannot be read or answered is logged, never fatal.
    fn serve(&self, ctx: &NodeCtx<'_>, mut answer: impl FnMut(S::Request) -> S::Response) -> bool {
        let mut any = false;
        loop {
            let answered = match &self.server {
                Server::Dds(server) => match server.receive_request() {
                    Ok(Some((id, Wire(request)))) => {
                        let response = Wire(answer(request));
                        self.until_client_reads(ctx, &id);
                        Some(server.send_response(id, response).map_err(|e| anyhow!("{e:?}")))
                    }
                    Ok(None) => None,
                    Err(e) => Some(Err(anyhow!("reading a request: {e:?}"))),
                },
                #[cfg(feature = "zenoh")]
                Server::Zenoh(server) => server.take().map(|taken| {
                    let (request, call) = taken?;
                    server.reply(call, &answer(request))
                }),
            };
            match answered {
                None => return any,
                Some(Ok(())) => any = true,
                Some(Err(e)) => {
                    any = true;
                    ctx.error(&format!("{}: answering a request: {e:#}", self.name));
                }
            }
        }
    }
}

/// The injector's three services.
struct Services {
    list: Service<ListFaults>,
    set: Service<SetFault>,
    clear: Service<ClearFault>,
}

impl Services {
    fn new(ctx: &mut NodeCtx<'_>) -> Result<Self> {
        Ok(Services {
            list: Service::new(ctx, "list_faults")?,
            set: Service::new(ctx, "set_fault")?,
            clear: Service::new(ctx, "clear_fault")?,
        })
    }

    /// Answers what has arrived; returns whether anything had.
    fn serve(&self, ctx: &NodeCtx<'_>, faults: &mut Faults) -> bool {
        let t_slot = ctx.suite.t_slot();
        let listed = self.list.serve(ctx, |_| faults.list(t_slot));
        let set = self.set.serve(ctx, |r| {
            let outcome = faults.set(&r.fault);
            match &outcome {
                Ok(done) => ctx.info(&format!("{}: {done}", self.set.name)),
                Err(e) => ctx.warn(&format!("{}: {e}: rejected", self.set.name)),
            }
            let accepted = outcome.is_ok();
            SetFaultResponse { accepted, message: outcome.unwrap_or_else(|e| e) }
        });
        let cleared = self.clear.serve(ctx, |r| {
            let n = faults.clear(&r.name);
            let message = cleared_message(&r.name, n);
            ctx.info(&format!("{}: {message}", self.clear.name));
            ClearFaultResponse { cleared: u32::try_from(n).unwrap_or(u32::MAX), message }
        });
        listed || set || cleared
    }
}

/// The FaultInjection of `i` with `action` and `slot`, stamped with the slot's time
/// (`t_slot` seconds a slot).
fn event(t_slot: f64, action: u8, i: &Injection, slot: u64) -> FaultInjection {
    FaultInjection {
        header: wncs_msgs::slot_header(slot, t_slot, "fault_injector"),
        action,
        name: i.name.clone(),
        topic: i.topic.clone(),
        channel: i.channel.clone(),
        kind: i.kind.name().into(),
        magnitude: i.magnitude,
        pattern: match &i.kind {
            wncs::sim::injection::Kind::DropPattern(p) => p.clone(),
            _ => Vec::new(),
        },
        start_slot: i.start_slot,
        end_slot: if i.end_slot == u64::MAX { 0 } else { i.end_slot },
        slot,
    }
}

impl<M: Proxied> Link<M> {
    /// The link of proxied topic `t`, the `n`-th of the suite.
    fn new(ctx: &mut NodeCtx<'_>, n: usize, t: &str) -> Result<Self> {
        let suite = ctx.suite;
        let hold_limit = match suite.class(t) {
            crate::qos::TopicClass::Periodic { t_cyc } => Duration::from_secs_f64(t_cyc),
            _ => Duration::from_secs_f64(suite.t_period()),
        };
        Ok(Link {
            topic: t.to_string(),
            input: ctx.subscribe(&topic::raw(t))?,
            output: ctx.publish(t)?,
            proxy: Proxy::new(suite.scenario.noise.seed.wrapping_add(1000 + n as u64)),
            held: None,
            hold_limit,
        })
    }

    /// Forwards what has arrived; returns whether anything did.
    fn pump(&mut self, ctx: &NodeCtx<'_>, live: &mut [Live], events: &Out<FaultInjection>) -> Result<bool> {
        let sched = &ctx.suite.scenario.model.schedule;
        let spp = ctx.suite.slots_per_period();
        let arrived = self.input.drain()?;
        for m in &arrived {
            let within = (m.belongs_to() % spp) as usize;
            let unit = sched.units.iter().rposition(|u| u.first_slot <= within).unwrap_or(0);
            let slot = m.belongs_to();
            for l in live.iter_mut().filter(|l| l.injection.topic == self.topic) {
                if !l.activated && !l.cleared && l.injection.active(slot) {
                    l.activated = true;
                    events.send(event(ctx.suite.t_slot(), FaultInjection::ACTIVATED, &l.injection, slot))?;
                } else if l.activated && !l.deactivated && (l.cleared || slot >= l.injection.end_slot) {
                    // The event's slot is when it stopped acting (a clear ends it early).
                    l.deactivated = true;
                    events.send(event(ctx.suite.t_slot(), FaultInjection::DEACTIVATED, &l.injection, slot))?;
                }
            }
            let active: Vec<&Injection> =
                live.iter().filter(|l| l.injection.topic == self.topic && !l.cleared).map(|l| &l.injection).collect();
            let out = self.proxy.apply(&active, m.packet(unit));
            for p in &out {
                let original = match &self.held {
                    Some((h, _)) if h.belongs_to() == p.slot && p.slot != slot => h.clone(),
                    _ => m.clone(),
                };
                self.output.send(original.with(p))?;
            }
            if self.proxy.holds() && !out.iter().any(|p| p.slot == slot) {
                self.held = Some((m.clone(), Instant::now()));
            } else if !self.proxy.holds() {
                self.held = None;
            }
        }
        if let Some((m, since)) = &self.held {
            if since.elapsed() >= self.hold_limit {
                if let Some(p) = self.proxy.take_held() {
                    self.output.send(m.with(&p))?;
                }
                self.held = None;
            }
        }
        Ok(!arrived.is_empty())
    }
}

/// Runs the fault injector.
pub async fn run(ctx: &mut NodeCtx<'_>) -> Result<()> {
    let suite = ctx.suite;
    let mut measurements: Vec<Link<Measurement>> = Vec::new();
    let mut commands: Vec<Link<Command>> = Vec::new();
    for (n, t) in suite.proxied.iter().enumerate() {
        if t.ends_with("/command") {
            commands.push(Link::new(ctx, n, t)?);
        } else {
            measurements.push(Link::new(ctx, n, t)?);
        }
    }
    let mut control: In<FaultInjection> = ctx.subscribe(topic::INJECTION_COMMAND)?;
    let events: Out<FaultInjection> = ctx.publish(topic::INJECTION_EVENTS)?;
    let services = Services::new(ctx)?;
    let mut endpoints: Vec<&dyn Endpoint> = vec![&control, &events];
    for l in &measurements {
        endpoints.extend([&l.input as &dyn Endpoint, &l.output]);
    }
    for l in &commands {
        endpoints.extend([&l.input as &dyn Endpoint, &l.output]);
    }
    ctx.ready(&endpoints).await?;
    ctx.ack(suite.end_slot)?;
    let mut faults = Faults::new(&suite.injections, &suite.proxied, suite.scenario.model.schedule.theta());
    loop {
        for c in control.drain()? {
            apply_command(ctx, &mut faults, &c);
        }
        let mut busy = services.serve(ctx, &mut faults);
        for l in &mut measurements {
            busy |= l.pump(ctx, &mut faults.live, &events)?;
        }
        for l in &mut commands {
            busy |= l.pump(ctx, &mut faults.live, &events)?;
        }
        let holding = measurements.iter().any(|l| l.held.is_some()) || commands.iter().any(|l| l.held.is_some());
        if !busy && !holding && ctx.run_over()? {
            break;
        }
        if !busy {
            smol::Timer::after(Duration::from_micros(200)).await;
        }
    }
    Ok(())
}

/// The injection a FaultInjection message describes (a SET command or an event).
pub(crate) fn spec_of(c: &FaultInjection) -> InjectionSpec {
    InjectionSpec {
        name: c.name.clone(),
        topic: c.topic.clone(),
        channel: c.channel.clone(),
        kind: c.kind.clone(),
        magnitude: c.magnitude,
        pattern: c.pattern.clone(),
        start_slot: c.start_slot,
        end_slot: c.end_slot,
    }
}

/// SET or CLEAR from `/fault_injection/command` (a rejected SET is logged with its field).
fn apply_command(ctx: &NodeCtx<'_>, faults: &mut Faults, c: &FaultInjection) {
    match c.action {
        FaultInjection::SET => match faults.set(c) {
            Ok(done) => ctx.info(&done),
            Err(e) => ctx.warn(&format!("{}: {e}: ignored", topic::INJECTION_COMMAND)),
        },
        FaultInjection::CLEAR => ctx.info(&cleared_message(&c.name, faults.clear(&c.name))),
        a => ctx.warn(&format!("{}: action {a} is not SET or CLEAR: ignored", topic::INJECTION_COMMAND)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A SET of a bias of `name` on `topic` over `start..end`.
    fn bias(name: &str, topic: &str, start: u64, end: u64) -> FaultInjection {
        FaultInjection {
            action: FaultInjection::SET,
            name: name.into(),
            topic: topic.into(),
            channel: "tank2.sensor".into(),
            kind: "bias".into(),
            magnitude: 0.05,
            start_slot: start,
            end_slot: end,
            ..FaultInjection::default()
        }
    }

    /// Faults on a proxied `/tank2/level` of a 4-unit schedule, with `b` from the fault file.
    fn faults() -> Faults {
        let file = spec_of(&bias("b", "/tank2/level", 100, 200)).build().unwrap();
        Faults::new(&[file], &["/tank2/level".to_string()], 4)
    }

    fn names(f: &Faults) -> Vec<String> {
        f.list(0.001).faults.into_iter().map(|c| c.name).collect()
    }

    #[test]
    fn set_adds_and_replaces_by_name() {
        let mut f = faults();
        let done = f.set(&bias("live", "/tank2/level", 300, 400)).unwrap();
        assert_eq!(done, "SET live on /tank2/level (bias 0.05) slots 300..400");
        assert_eq!(names(&f), ["b", "live"]);
        // A SET of the same name clears the old one (its deactivation is still due).
        f.set(&bias("b", "/tank2/level", 500, 0)).unwrap();
        assert_eq!(names(&f), ["live", "b"]);
        assert_eq!(f.live.len(), 3);
        assert!(f.live[0].cleared && f.live[0].injection.start_slot == 100);
        // Listed as SET commands that give the same fault back; "until cleared" is end 0.
        let listed = f.list(0.001);
        assert!(listed.faults.iter().all(|c| c.action == FaultInjection::SET));
        assert_eq!((listed.faults[1].start_slot, listed.faults[1].end_slot), (500, 0));
        assert_eq!(spec_of(&listed.faults[0]).build().unwrap(), f.live[1].injection);
    }

    #[test]
    fn a_bad_set_names_the_field_and_changes_nothing() {
        let mut f = faults();
        let cases = [
            (
                FaultInjection { kind: "wobble".into(), ..bias("x", "/tank2/level", 1, 2) },
                "kind: unknown kind `wobble`",
            ),
            (bias("x", "/tank2/level", 300, 200), "end_slot: must be after start_slot"),
            (bias("x", "/tank1/level", 1, 2), "topic: /tank1/level is not a proxied topic"),
            (bias("", "/tank2/level", 1, 2), "name: must not be empty"),
            (
                FaultInjection { magnitude: f64::NAN, ..bias("x", "/tank2/level", 1, 2) },
                "magnitude: must be within [-100, 100]; got NaN",
            ),
            (
                FaultInjection { kind: "drop_pattern".into(), pattern: vec![1, 0], ..bias("x", "/tank2/level", 1, 2) },
                "pattern: needs 4 entries",
            ),
        ];
        for (c, expected) in cases {
            let e = f.set(&c).unwrap_err();
            assert!(e.starts_with(expected), "{e}");
        }
        assert_eq!(names(&f), ["b"]);
        assert_eq!(f.live.len(), 1);
    }

    #[test]
    fn clear_by_name_or_all_counts() {
        let mut f = faults();
        f.set(&bias("one", "/tank2/level", 300, 400)).unwrap();
        f.set(&bias("two", "/tank2/level", 500, 600)).unwrap();
        assert_eq!(f.clear("one"), 1);
        assert_eq!(f.clear("one"), 0, "already cleared");
        assert_eq!(f.clear("nothing"), 0);
        assert_eq!(names(&f), ["b", "two"]);
        assert_eq!(f.clear(""), 2);
        assert!(names(&f).is_empty());
        assert_eq!(cleared_message("", 2), "CLEAR all: 2 cleared");
        assert_eq!(cleared_message("one", 1), "CLEAR one: 1 cleared");
        assert_eq!(cleared_message("nothing", 0), "CLEAR nothing: no fault of that name");
    }

    #[test]
    fn list_says_which_faults_act_now() {
        let mut f = faults();
        f.set(&bias("later", "/tank2/level", 300, 400)).unwrap();
        assert_eq!(f.list(0.001).active, [false, false]);
        f.live[0].activated = true;
        assert_eq!(f.list(0.001).active, [true, false]);
        f.live[0].deactivated = true;
        assert_eq!(f.list(0.001).active, [false, false]);
    }
}
