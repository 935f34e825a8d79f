//! A node's ROS 2 parameters: declared with their descriptors (type, description, range,
//! read-only) and served on the six `rcl_interfaces` parameter services under the node's
//! name (`/<node>/list_parameters`, `get_parameters`, `get_parameter_types`,
//! `describe_parameters`, `set_parameters`, `set_parameters_atomically`), as rclcpp and
//! rclpy serve them, so `ros2 param` and rclpy's `AsyncParameterClient` work on every node:
//! over DDS with rmw_fastrtps's DDS-RPC mapping, over Zenoh as rmw_zenoh's queryables, with
//! the services' own type hashes (`wncs_msgs::rcl_interfaces`, from the `.srv` files).
//!
//! ros2-client's own services describe no range and no read-only flag, so the node starts
//! without them and serves these instead. A set is checked against the declaration
//! (declared, writable, of the declared type, within the range) and refused with the
//! reason in `SetParametersResult`; an accepted value is stored at once, announced on
//! `/parameter_events` and taken by the node at its next step ([`Params::take_changes`]),
//! which logs it.

use crate::middleware::{Context, Node, Publisher, Wire};
use anyhow::{anyhow, Context as _, Result};
use ros2_client::dds::rustdds::{DomainParticipant, GUID};
use ros2_client::dds::{Node as DdsNode, Server, ServiceMapping};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{Message, Name, QosProfile, ServiceTypeName};
use smol::Timer;
use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use wncs_msgs::builtin_interfaces::msg::Time;
use wncs_msgs::rcl_interfaces::msg::{
    FloatingPointRange, IntegerRange, ListParametersResult, Parameter, ParameterDescriptor, ParameterEvent,
    ParameterType, ParameterValue, SetParametersResult,
};
use wncs_msgs::rcl_interfaces::srv::{
    DescribeParameters, DescribeParametersResponse, GetParameterTypes, GetParameterTypesResponse, GetParameters,
    GetParametersResponse, ListParameters, ListParametersRequest, ListParametersResponse, SetParameters,
    SetParametersAtomically, SetParametersAtomicallyResponse, SetParametersResponse,
};
use wncs_msgs::RosService;

/// The QoS of a node's services: rmw's services default (reliable, volatile, keep last 10).
pub const SERVICE_QOS: QosProfile = QosProfile::publisher_default()
    .reliability_reliable(WhenFull::DEFAULT)
    .durability(Durability::Volatile)
    .history(History::KeepLast { depth: 10 });

/// A parameter's value, of one of the types the suite declares.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Bool(bool),
    Integer(i64),
    Double(f64),
    Text(String),
    Texts(Vec<String>),
}

impl Value {
    /// The `rcl_interfaces/ParameterType` code.
    fn type_code(&self) -> u8 {
        match self {
            Value::Bool(_) => ParameterType::PARAMETER_BOOL,
            Value::Integer(_) => ParameterType::PARAMETER_INTEGER,
            Value::Double(_) => ParameterType::PARAMETER_DOUBLE,
            Value::Text(_) => ParameterType::PARAMETER_STRING,
            Value::Texts(_) => ParameterType::PARAMETER_STRING_ARRAY,
        }
    }

    /// The value as the services send it.
    fn to_raw(&self) -> ParameterValue {
        let mut raw = ParameterValue { r#type: self.type_code(), ..ParameterValue::default() };
        match self {
            Value::Bool(b) => raw.bool_value = *b,
            Value::Integer(i) => raw.integer_value = *i,
            Value::Double(d) => raw.double_value = *d,
            Value::Text(s) => raw.string_value = s.clone(),
            Value::Texts(v) => raw.string_array_value = v.clone(),
        }
        raw
    }

    /// `raw` as a value of the same type as `self`, or the reason it is not one.
    fn like(&self, raw: &ParameterValue) -> Result<Value, String> {
        if raw.r#type != self.type_code() {
            return Err(format!("is of type {}, not {}", type_name(self.type_code()), type_name(raw.r#type)));
        }
        Ok(match self {
            Value::Bool(_) => Value::Bool(raw.bool_value),
            Value::Integer(_) => Value::Integer(raw.integer_value),
            Value::Double(_) => Value::Double(raw.double_value),
            Value::Text(_) => Value::Text(raw.string_value.clone()),
            Value::Texts(_) => Value::Texts(raw.string_array_value.clone()),
        })
    }
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Bool(b) => write!(f, "{b}"),
            Value::Integer(i) => write!(f, "{i}"),
            Value::Double(d) => write!(f, "{d}"),
            Value::Text(s) => write!(f, "{s:?}"),
            Value::Texts(v) => write!(f, "{v:?}"),
        }
    }
}

/// The name ROS 2 gives a `ParameterType` code.
fn type_name(code: u8) -> &'static str {
    match code {
        ParameterType::PARAMETER_NOT_SET => "not set",
        ParameterType::PARAMETER_BOOL => "bool",
        ParameterType::PARAMETER_INTEGER => "integer",
        ParameterType::PARAMETER_DOUBLE => "double",
        ParameterType::PARAMETER_STRING => "string",
        ParameterType::PARAMETER_BYTE_ARRAY => "byte array",
        ParameterType::PARAMETER_BOOL_ARRAY => "bool array",
        ParameterType::PARAMETER_INTEGER_ARRAY => "integer array",
        ParameterType::PARAMETER_DOUBLE_ARRAY => "double array",
        ParameterType::PARAMETER_STRING_ARRAY => "string array",
        _ => "unknown",
    }
}

/// A declared parameter.
#[derive(Debug, Clone)]
struct Declared {
    value: Value,
    description: String,
    /// Inclusive bounds of a number.
    range: Option<(f64, f64)>,
    read_only: bool,
}

impl Declared {
    /// Its descriptor, named `name`.
    fn descriptor(&self, name: &str) -> ParameterDescriptor {
        let (floating_point_range, integer_range) = match (&self.value, self.range) {
            (Value::Double(_), Some((lo, hi))) => {
                (vec![FloatingPointRange { from_value: lo, to_value: hi, step: 0.0 }], vec![])
            }
            // Integer bounds are declared as whole numbers.
            (Value::Integer(_), Some((lo, hi))) => {
                (vec![], vec![IntegerRange { from_value: lo as i64, to_value: hi as i64, step: 0 }])
            }
            _ => (vec![], vec![]),
        };
        ParameterDescriptor {
            name: name.to_string(),
            r#type: self.value.type_code(),
            description: self.description.clone(),
            additional_constraints: String::new(),
            read_only: self.read_only,
            dynamic_typing: false,
            floating_point_range,
            integer_range,
        }
    }

    /// `raw` as this parameter's new value, or why it cannot be (for `name`).
    fn accept(&self, name: &str, raw: &ParameterValue) -> Result<Value, String> {
        if self.read_only {
            return Err(format!("parameter '{name}' is read-only (fixed for the run)"));
        }
        let value = self.value.like(raw).map_err(|e| format!("parameter '{name}' {e}"))?;
        let number = match value {
            Value::Double(d) => Some(d),
            Value::Integer(i) => Some(i as f64),
            _ => None,
        };
        if let (Some(v), Some((lo, hi))) = (number, self.range) {
            if !(lo..=hi).contains(&v) {
                return Err(format!("parameter '{name}' must be in [{lo}, {hi}], not {v}"));
            }
        }
        Ok(value)
    }
}

/// A node's parameters: what it declared, their values, and the changes it has not taken.
#[derive(Debug, Default)]
pub struct Params {
    declared: Mutex<BTreeMap<String, Declared>>,
    /// Accepted sets, in order, not yet taken by the node.
    changes: Mutex<Vec<(String, Value)>>,
}

impl Params {
    /// Declares `name` with `value`; `range` bounds a number (inclusive), `read_only`
    /// fixes it for the run.
    pub fn declare(&self, name: &str, value: Value, description: &str, range: Option<(f64, f64)>, read_only: bool) {
        let d = Declared { value, description: description.to_string(), range, read_only };
        self.declared.lock().expect("parameters").insert(name.to_string(), d);
    }

    /// Declares a read-only parameter (a setting fixed for the run).
    pub fn fixed(&self, name: &str, value: Value, description: &str) {
        self.declare(name, value, description, None, true);
    }

    /// The value of `name`, if declared.
    pub fn get(&self, name: &str) -> Option<Value> {
        self.declared.lock().expect("parameters").get(name).map(|d| d.value.clone())
    }

    /// Sets `name` to `value` before the node starts (a parameter file's or a `-p`'s
    /// override): as a set, except that a read-only parameter takes a value equal to the
    /// one it has (the run fixes it elsewhere: the scenario, the launch file).
    ///
    /// # Errors
    /// Why not: not declared, of another type, out of range, read-only with another value.
    pub fn override_with(&self, name: &str, value: &Value) -> Result<(), String> {
        let mut declared = self.declared.lock().expect("parameters");
        let d = declared.get_mut(name).ok_or_else(|| format!("parameter '{name}' is not declared"))?;
        if d.read_only {
            return if d.value.type_code() == value.type_code() && d.value == *value {
                Ok(())
            } else {
                Err(format!("parameter '{name}' is read-only: the run fixes it to {}", d.value))
            };
        }
        d.value = Declared { read_only: false, ..d.clone() }.accept(name, &value.to_raw())?;
        Ok(())
    }

    /// The sets accepted since the last call, in order (`(name, new value)`).
    pub fn take_changes(&self) -> Vec<(String, Value)> {
        std::mem::take(&mut *self.changes.lock().expect("parameters"))
    }

    /// Sets every parameter of `params`, or none if one is refused (then the reason).
    fn set_all(&self, params: &[Parameter]) -> Result<(), String> {
        let mut declared = self.declared.lock().expect("parameters");
        let mut accepted = Vec::with_capacity(params.len());
        for p in params {
            let d = declared.get(&p.name).ok_or_else(|| format!("parameter '{}' is not declared", p.name))?;
            accepted.push((p.name.clone(), d.accept(&p.name, &p.value)?));
        }
        let mut changes = self.changes.lock().expect("parameters");
        for (name, value) in accepted {
            if let Some(d) = declared.get_mut(&name) {
                d.value = value.clone();
            }
            changes.push((name, value));
        }
        Ok(())
    }

    /// The `ListParameters` answer: names equal to a prefix or under `prefix.`, every name
    /// if none is given; `depth` (0: any) bounds the dots below the prefix.
    fn list(&self, request: &ListParametersRequest) -> ListParametersResult {
        let declared = self.declared.lock().expect("parameters");
        let within = |rest: &str| request.depth == 0 || (rest.matches('.').count() as u64) < request.depth;
        let names: Vec<String> = declared
            .keys()
            .filter(|name| {
                if request.prefixes.is_empty() {
                    return within(name);
                }
                request.prefixes.iter().any(|p| {
                    *name == p || name.strip_prefix(p.as_str()).and_then(|r| r.strip_prefix('.')).is_some_and(within)
                })
            })
            .cloned()
            .collect();
        let prefixes: BTreeSet<String> =
            names.iter().filter_map(|n| n.rsplit_once('.').map(|(p, _)| p.to_string())).collect();
        ListParametersResult { names, prefixes: prefixes.into_iter().collect() }
    }

    /// Serves the six parameter services of node `node_name` on `node` of `context`, and
    /// announces accepted sets on its `/parameter_events`, for as long as the node lives:
    /// on DDS each service on its own task of smol's global executor, on Zenoh each
    /// answered as its requests arrive.
    pub fn serve(self: &Arc<Self>, node: &mut Node, context: &Context, node_name: &str) -> Result<()> {
        let participant = context.dds().map(|c| c.domain_participant());
        let mut services = Services { node, participant, node_name };
        let p = Arc::clone(self);
        services.serve::<ListParameters>("list_parameters", move |r| ListParametersResponse { result: p.list(&r) })?;
        let p = Arc::clone(self);
        services.serve::<GetParameters>("get_parameters", move |r| {
            let declared = p.declared.lock().expect("parameters");
            let not_set = ParameterValue { r#type: ParameterType::PARAMETER_NOT_SET, ..ParameterValue::default() };
            let values = r.names.iter().map(|n| declared.get(n).map_or_else(|| not_set.clone(), |d| d.value.to_raw()));
            GetParametersResponse { values: values.collect() }
        })?;
        let p = Arc::clone(self);
        services.serve::<GetParameterTypes>("get_parameter_types", move |r| {
            let declared = p.declared.lock().expect("parameters");
            let types = r
                .names
                .iter()
                .map(|n| declared.get(n).map_or(ParameterType::PARAMETER_NOT_SET, |d| d.value.type_code()));
            GetParameterTypesResponse { types: types.collect() }
        })?;
        let p = Arc::clone(self);
        services.serve::<DescribeParameters>("describe_parameters", move |r| {
            let declared = p.declared.lock().expect("parameters");
            let described = r.names.iter().filter_map(|n| declared.get(n).map(|d| d.descriptor(n)));
            DescribeParametersResponse { descriptors: described.collect() }
        })?;
        let events = Events::new(services.node, node_name)?;
        let setter = Arc::new(Setter { params: Arc::clone(self), events });
        let each = Arc::clone(&setter);
        services.serve::<SetParameters>("set_parameters", move |r| SetParametersResponse {
            results: r.parameters.iter().map(|one| each.set(std::slice::from_ref(one))).collect(),
        })?;
        services.serve::<SetParametersAtomically>("set_parameters_atomically", move |r| {
            SetParametersAtomicallyResponse { result: setter.set(&r.parameters) }
        })
    }
}

/// Where [`Params::serve`] serves: the node, its DDS participant (on DDS) and its name.
struct Services<'a> {
    node: &'a mut Node,
    participant: Option<DomainParticipant>,
    node_name: &'a str,
}

impl Services<'_> {
    /// Serves `S` as `/<node_name>/<base>`, answering each request with `answer`: on DDS
    /// (rmw_fastrtps's DDS-RPC mapping) on a task of its own, where a request that cannot
    /// be read or answered is dropped (the client times out); on Zenoh as rmw_zenoh serves
    /// it ([`crate::middleware::zenoh::Node::serve`]).
    fn serve<S: RosService>(
        &mut self,
        base: &str,
        answer: impl Fn(S::Request) -> S::Response + Send + Sync + 'static,
    ) -> Result<()> {
        let node_name = self.node_name;
        match (&mut *self.node, &self.participant) {
            (Node::Dds(node), Some(participant)) => {
                let server: Server<Wire<S::Request>, Wire<S::Response>> =
                    node_service(node, node_name, base, S::PACKAGE, S::NAME)?;
                let (participant, reply) = (participant.clone(), format!("rr/{node_name}/{base}Reply"));
                smol::spawn(async move {
                    loop {
                        if let Ok((id, Wire(request))) = server.async_receive_request().await {
                            let response = Wire(answer(request));
                            until_reader_of(&participant, &reply, GUID::from(id.writer_gid)).await;
                            let _ = server.async_send_response(id, response).await;
                        }
                    }
                })
                .detach();
                Ok(())
            }
            (Node::Dds(_), None) => Err(anyhow!("{node_name}: a DDS node without a DDS participant")),
            #[cfg(feature = "zenoh")]
            (Node::Zenoh(node), _) => node
                .serve::<S>(&format!("/{node_name}/{base}"), &SERVICE_QOS, answer)
                .with_context(|| format!("{node_name}: service /{node_name}/{base}")),
        }
    }
}

/// What both set services do with a request's parameters.
struct Setter {
    params: Arc<Params>,
    events: Events,
}

impl Setter {
    /// Sets `params` all or none ([`Params::set_all`]), announcing them if accepted.
    fn set(&self, params: &[Parameter]) -> SetParametersResult {
        match self.params.set_all(params) {
            Ok(()) => {
                self.events.announce(params);
                SetParametersResult { successful: true, reason: String::new() }
            }
            Err(reason) => SetParametersResult { successful: false, reason },
        }
    }
}

/// The node's `/parameter_events` writer: every accepted set goes out as a
/// `rcl_interfaces/ParameterEvent` naming the node, as rclcpp's nodes announce theirs.
struct Events {
    writer: Publisher<ParameterEvent>,
    /// The node's fully qualified name.
    node: String,
}

impl Events {
    fn new(node: &mut Node, node_name: &str) -> Result<Self> {
        let writer = node
            .create_publisher("/parameter_events", &PARAMETER_EVENTS_QOS)
            .with_context(|| format!("{node_name}: publishing /parameter_events"))?;
        Ok(Events { writer, node: format!("/{node_name}") })
    }

    /// Announces `params` as changed.
    fn announce(&self, params: &[Parameter]) {
        let event = ParameterEvent {
            stamp: Time::from_nanos(u128::try_from(super::wall_clock_ns()).unwrap_or(0)),
            node: self.node.clone(),
            new_parameters: Vec::new(),
            changed_parameters: params.to_vec(),
            deleted_parameters: Vec::new(),
        };
        // An event that cannot go out loses nothing the node needs.
        let _ = self.writer.publish(event);
    }
}

/// The QoS of `/parameter_events`: rmw's (reliable, volatile, keep last 1000).
const PARAMETER_EVENTS_QOS: QosProfile = QosProfile::publisher_default()
    .reliability_reliable(WhenFull::DEFAULT)
    .durability(Durability::Volatile)
    .history(History::KeepLast { depth: 1000 });

/// The server of service `<package>/<ty>` as `/<node_name>/<base>` on `node`, with the
/// DDS-RPC mapping of rmw_fastrtps ("enhanced") and [`SERVICE_QOS`].
pub fn node_service<Req, Resp>(
    node: &mut DdsNode,
    node_name: &str,
    base: &str,
    package: &str,
    ty: &str,
) -> Result<Server<Req, Resp>>
where
    Req: Message + Clone + 'static,
    Resp: Message + 'static,
{
    let namespace = format!("/{node_name}");
    let name = Name::new(&namespace, base).map_err(|e| anyhow!("service {namespace}/{base}: {e:?}"))?;
    node.create_server(ServiceMapping::Enhanced, &name, &ServiceTypeName::new(package, ty), SERVICE_QOS, SERVICE_QOS)
        .with_context(|| format!("{node_name}: service {namespace}/{base}"))
}

/// Waits (up to 2 s) until `participant` has discovered a reader of `topic` in the
/// participant of `client` (the request's writer): a client that has just found the service may send its request
/// before the server has met its response reader, and a response sent then is lost (the
/// reply topic is volatile). rmw_fastrtps's servers wait the same way. A reader found only
/// after waiting gets 20 ms more, for its writer to match it.
async fn until_reader_of(participant: &DomainParticipant, topic: &str, client: GUID) {
    let found = || reader_found(participant, topic, client);
    if found() {
        return;
    }
    let end = Instant::now() + Duration::from_secs(2);
    while !found() && Instant::now() < end {
        Timer::after(Duration::from_millis(10)).await;
    }
    Timer::after(Duration::from_millis(20)).await;
}

/// Whether `participant` has discovered a reader of `topic` in the participant of `client`
/// (a service client's request writer): its response reader ([`until_reader_of`]).
pub(crate) fn reader_found(participant: &DomainParticipant, topic: &str, client: GUID) -> bool {
    participant.discovered_readers().iter().any(|r| {
        r.subscription_topic_data.topic_name == topic && r.reader_proxy.remote_reader_guid.prefix == client.prefix
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw(v: Value) -> ParameterValue {
        v.to_raw()
    }

    fn supervisor() -> Params {
        let p = Params::default();
        p.declare("sensor_threshold", Value::Double(0.02), "m", Some((0.0, f64::MAX)), false);
        p.fixed("topics", Value::Texts(vec!["/tank1/level".into()]), "proxied");
        p
    }

    fn set(p: &Params, name: &str, v: Value) -> Result<(), String> {
        p.set_all(&[Parameter { name: name.into(), value: raw(v) }])
    }

    #[test]
    fn a_valid_set_is_stored_and_handed_to_the_node_once() {
        let p = supervisor();
        set(&p, "sensor_threshold", Value::Double(0.005)).unwrap();
        assert_eq!(p.get("sensor_threshold"), Some(Value::Double(0.005)));
        assert_eq!(p.take_changes(), vec![("sensor_threshold".to_string(), Value::Double(0.005))]);
        assert!(p.take_changes().is_empty());
    }

    #[test]
    fn refusals_say_why_and_change_nothing() {
        let p = supervisor();
        let e = set(&p, "sensor_threshold", Value::Double(-1.0)).unwrap_err();
        assert!(e.contains("must be in [0,") && e.contains("-1"), "{e}");
        let e = set(&p, "sensor_threshold", Value::Text("low".into())).unwrap_err();
        assert!(e.contains("is of type double, not string"), "{e}");
        let e = set(&p, "sensor_threshold", Value::Integer(0)).unwrap_err();
        assert!(e.contains("not integer"), "{e}");
        let e = set(&p, "topics", Value::Texts(vec![])).unwrap_err();
        assert!(e.contains("read-only"), "{e}");
        let e = set(&p, "nope", Value::Bool(true)).unwrap_err();
        assert!(e.contains("not declared"), "{e}");
        assert_eq!(p.get("sensor_threshold"), Some(Value::Double(0.02)));
        assert!(p.take_changes().is_empty());
    }

    #[test]
    fn an_atomic_set_is_all_or_nothing() {
        let p = supervisor();
        let both = [
            Parameter { name: "sensor_threshold".into(), value: raw(Value::Double(0.01)) },
            Parameter { name: "topics".into(), value: raw(Value::Texts(vec![])) },
        ];
        assert!(p.set_all(&both).is_err());
        assert_eq!(p.get("sensor_threshold"), Some(Value::Double(0.02)));
    }

    #[test]
    fn descriptors_carry_range_and_read_only() {
        let p = supervisor();
        let d = p.declared.lock().unwrap();
        let s = d["sensor_threshold"].descriptor("sensor_threshold");
        assert_eq!((s.r#type, s.read_only, s.floating_point_range.len()), (ParameterType::PARAMETER_DOUBLE, false, 1));
        assert!(d["topics"].descriptor("topics").read_only);
    }

    #[test]
    fn listing_follows_prefix_and_depth() {
        let p = Params::default();
        for n in ["a", "noise.seed", "noise.std.process"] {
            p.fixed(n, Value::Integer(1), "");
        }
        let all = p.list(&ListParametersRequest { prefixes: vec![], depth: 0 });
        assert_eq!(all.names, ["a", "noise.seed", "noise.std.process"]);
        let top = p.list(&ListParametersRequest { prefixes: vec![], depth: 1 });
        assert_eq!(top.names, ["a"]);
        let noise = p.list(&ListParametersRequest { prefixes: vec!["noise".into()], depth: 1 });
        assert_eq!(noise.names, ["noise.seed"]);
    }
}
