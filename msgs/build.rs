//! Generates the Rust types of `msg/*.msg` and `srv/*.srv` (package `wncs_msgs`) and of the
//! standard interfaces they and the nodes use (`ros_interfaces/<package>/{msg,srv}/`).
//!
//! The `.msg` and `.srv` files are the single source of truth (DESIGN.md section 5): a field
//! added there appears here at the next build, in the same order, so the CDR bytes the nodes
//! write are the ones rosidl-generated readers expect. Supported: the ROS 2 primitive
//! types, `string`, bounded strings (`string<=N`, unbounded here), nested messages
//! (`pkg/Type` or a type of the same package), unbounded, bounded and fixed arrays, and
//! constants. A default value is accepted where it is the type's zero (rcl_interfaces'
//! `bool read_only false`), which the generated `Default` gives; any other is rejected with
//! the file and line, not ignored. A `.srv` file is two such texts split by a `---` line:
//! its request and its response. A package's services are `srv/*.srv` (`wncs_msgs`) or
//! `ros_interfaces/<package>/srv/*.srv`.
//!
//! Each type also gets its ROS 2 type description hash (`RosMessage::TYPE_HASH`,
//! `RosService::TYPE_HASH`, `RIHS01_<sha256>`, REP 2011), computed as
//! rosidl_generator_type_description computes it: see [`type_hash`] and [`service_types`].

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

/// One parsed `.msg` file (`pub(crate)`, like `parse` and `type_hash`, for
/// `tests/type_hash_algorithm.rs`, which compiles this file as a module).
pub(crate) struct Msg {
    package: String,
    pub(crate) name: String,
    /// Leading comment lines.
    doc: Vec<String>,
    fields: Vec<Field>,
    constants: Vec<Constant>,
    /// The file's text, verbatim (rosbag2 schemas need it).
    text: String,
    /// `pkg/msg/Type` of every nested type, in order of first use.
    dependencies: Vec<String>,
}

struct Field {
    name: String,
    rust_type: String,
    doc: String,
    /// The field's type as REP 2011 describes it.
    ros_type: FieldType,
}

/// A field type as `type_description_interfaces/msg/FieldType` describes it (REP 2011), the
/// `type` object of rosidl_generator_type_description's `serialize_field_type`.
struct FieldType {
    /// One of the `FIELD_TYPE_*` constants of `FieldType.msg`.
    type_id: u8,
    /// The size of a fixed array, the bound of a bounded sequence, else 0.
    capacity: u64,
    /// The bound of a bounded string (or of the strings of an array of them), else 0.
    string_capacity: u64,
    /// `pkg/msg/Type` of a nested type (or of the elements of an array of them), else empty.
    nested_type_name: String,
}

/// `FIELD_TYPE_NESTED_TYPE` of `type_description_interfaces/msg/FieldType.msg`.
const FIELD_TYPE_NESTED_TYPE: u8 = 1;
/// `FIELD_TYPE_UINT8`: also the type of the member rosidl adds to an empty message.
const FIELD_TYPE_UINT8: u8 = 3;
/// `FieldType.msg` offsets from an element type to its fixed array (`T[N]`), bounded
/// sequence (`T[<=N]`) and unbounded sequence (`T[]`): `FIELD_TYPE_INT8` is 2,
/// `FIELD_TYPE_INT8_ARRAY` 50, `..._BOUNDED_SEQUENCE` 98, `..._UNBOUNDED_SEQUENCE` 146.
const ARRAY_OFFSET: u8 = 48;
const BOUNDED_SEQUENCE_OFFSET: u8 = 96;
const UNBOUNDED_SEQUENCE_OFFSET: u8 = 144;
/// The member rosidl_adapter gives a message without fields (`rosidl_parser.definition.
/// EMPTY_STRUCTURE_REQUIRED_MEMBER_NAME`, a `uint8`): it is part of the type description.
const EMPTY_STRUCTURE_MEMBER: &str = "structure_needs_at_least_one_member";

/// The `FieldType.msg` id of a `.msg` primitive type (without bound), as rosidl_adapter maps
/// it to IDL (`byte` -> `octet`, `char` -> `uint8`, `float64` -> `double`, ...) and
/// rosidl_generator_type_description maps IDL to `FIELD_TYPE_*`.
fn primitive_type_id(t: &str) -> Option<u8> {
    Some(match t {
        "int8" => 2,
        "uint8" | "char" => FIELD_TYPE_UINT8,
        "int16" => 4,
        "uint16" => 5,
        "int32" => 6,
        "uint32" => 7,
        "int64" => 8,
        "uint64" => 9,
        "float32" => 10,
        "float64" => 11,
        "bool" => 15,
        "byte" => 16,
        "string" => 17,
        "wstring" => 18,
        _ => return None,
    })
}

/// The REP 2011 field type of a `.msg` base type (`uint64`, `string<=8`, `pkg/Type`) with its
/// array suffix (`None`, `""`, `"<=N"` or `"N"`, the text between the brackets).
fn field_type(base: &str, nested: Option<String>, array: Option<&str>) -> Result<FieldType, String> {
    let (type_id, string_capacity) = match (nested.is_some(), base.split_once("<=")) {
        (true, _) => (FIELD_TYPE_NESTED_TYPE, 0),
        (false, Some((s, n))) => {
            let id = match s {
                "string" => 21,  // FIELD_TYPE_BOUNDED_STRING
                "wstring" => 22, // FIELD_TYPE_BOUNDED_WSTRING
                _ => return Err(format!("only strings can be bounded: `{base}`")),
            };
            (id, n.parse().map_err(|_| format!("bad string bound `{n}`"))?)
        }
        (false, None) => (primitive_type_id(base).ok_or_else(|| format!("unknown type `{base}`"))?, 0),
    };
    let (offset, capacity) = match array {
        None => (0, 0),
        Some("") => (UNBOUNDED_SEQUENCE_OFFSET, 0),
        Some(a) => match a.strip_prefix("<=") {
            Some(n) => (BOUNDED_SEQUENCE_OFFSET, n.parse().map_err(|_| format!("bad sequence bound `{n}`"))?),
            None => (ARRAY_OFFSET, a.parse().map_err(|_| format!("bad array size `{a}`"))?),
        },
    };
    Ok(FieldType { type_id: type_id + offset, capacity, string_capacity, nested_type_name: nested.unwrap_or_default() })
}

struct Constant {
    name: String,
    rust_type: String,
    value: String,
    doc: String,
}

fn primitive(t: &str) -> Option<&'static str> {
    Some(match t {
        "bool" => "bool",
        "byte" | "char" | "uint8" => "u8",
        "int8" => "i8",
        "int16" => "i16",
        "uint16" => "u16",
        "int32" => "i32",
        "uint32" => "u32",
        "int64" => "i64",
        "uint64" => "u64",
        "float32" => "f32",
        "float64" => "f64",
        "string" | "wstring" => "String",
        _ => return None,
    })
}

/// The Rust type of a `.msg` base type (without array suffix) and, for a nested message,
/// its `pkg/msg/Type` name.
fn base_type(package: &str, t: &str) -> Result<(String, Option<String>), String> {
    let t = t.split("<=").next().unwrap_or(t); // bounded string: unbounded here
    if let Some(p) = primitive(t) {
        return Ok((p.to_string(), None));
    }
    let (pkg, name) = match t.split_once('/') {
        Some((pkg, name)) => (pkg, name),
        None => (package, t),
    };
    if name.is_empty() || !name.chars().next().is_some_and(|c| c.is_ascii_uppercase()) {
        return Err(format!("unknown type `{t}`"));
    }
    let path = if pkg == "wncs_msgs" { format!("crate::msg::{name}") } else { format!("crate::{pkg}::msg::{name}") };
    Ok((path, Some(format!("{pkg}/msg/{name}"))))
}

/// The stem of an interface file's name: the type's name.
fn type_name_of(path: &Path) -> Result<&str, String> {
    path.file_stem().and_then(|s| s.to_str()).ok_or_else(|| format!("{}: bad file name", path.display()))
}

/// Parses the `.msg` file `path` of `package`.
pub(crate) fn parse(package: &str, path: &Path) -> Result<Msg, String> {
    let text = fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    parse_text(package, type_name_of(path)?, &text, path, 0)
}

/// Parses a `.msg` text: a `.msg` file, one half of a `.srv` file (its first line is line
/// `first_line + 1` of `path`, for the errors) or a built-in definition.
fn parse_text(package: &str, name: &str, text: &str, path: &Path, first_line: usize) -> Result<Msg, String> {
    let mut msg = Msg {
        package: package.to_string(),
        name: name.to_string(),
        doc: Vec::new(),
        fields: Vec::new(),
        constants: Vec::new(),
        text: text.to_string(),
        dependencies: Vec::new(),
    };
    for (n, line) in text.lines().enumerate() {
        let at = |e: String| format!("{}:{}: {e}", path.display(), first_line + n + 1);
        let (body, comment) = match line.split_once('#') {
            Some((b, c)) => (b.trim(), c.trim().to_string()),
            None => (line.trim(), String::new()),
        };
        if body.is_empty() {
            if msg.fields.is_empty() && msg.constants.is_empty() && line.trim_start().starts_with('#') {
                msg.doc.push(comment);
            }
            continue;
        }
        let (ty, rest) =
            body.split_once(char::is_whitespace).ok_or_else(|| at(format!("expected `type name`: `{body}`")))?;
        let rest = rest.trim();
        if let Some((cname, value)) = rest.split_once('=') {
            let rust_type = primitive(ty).ok_or_else(|| at(format!("constant of non-primitive type `{ty}`")))?;
            msg.constants.push(Constant {
                name: cname.trim().to_string(),
                rust_type: if rust_type == "String" { "&str".into() } else { rust_type.into() },
                value: value.trim().to_string(),
                doc: comment,
            });
            continue;
        }
        let rest = match rest.split_once(char::is_whitespace) {
            Some((name, default)) if is_zero(ty, default.trim()) => name,
            Some(_) => {
                return Err(at(format!(
                    "default values other than the type's zero (which the generated `Default` gives) \
                     are not supported: `{body}`"
                )))
            }
            None => rest,
        };
        let (base, array) = match ty.split_once('[') {
            Some((b, a)) => (b, Some(a.trim_end_matches(']'))),
            None => (ty, None),
        };
        let (rust_base, dep) = base_type(package, base).map_err(at)?;
        let ros_type = field_type(base, dep.clone(), array).map_err(at)?;
        if let Some(dep) = dep {
            if !msg.dependencies.contains(&dep) {
                msg.dependencies.push(dep);
            }
        }
        let rust_type = match array {
            None => rust_base,
            Some(a) if a.is_empty() || a.starts_with("<=") => format!("Vec<{rust_base}>"),
            Some(a) => {
                let n: usize = a.parse().map_err(|_| at(format!("bad array size `{a}`")))?;
                format!("[{rust_base}; {n}]")
            }
        };
        msg.fields.push(Field { name: rest.to_string(), rust_type, doc: comment, ros_type });
    }
    Ok(msg)
}

/// Whether `value` is the zero of the scalar `.msg` type `ty` (`false`, `0`, `0.0`, `""`): a
/// default the generated `Default` gives, as rcl_interfaces' `bool read_only false`.
fn is_zero(ty: &str, value: &str) -> bool {
    match primitive(ty) {
        Some("bool") => value == "false",
        Some("String") => value == "\"\"" || value == "''",
        Some(_) => value.parse::<f64>().is_ok_and(|v| v == 0.0),
        None => false,
    }
}

/// One parsed `.srv` file (`pub(crate)` for `tests/type_hash_algorithm.rs`).
pub(crate) struct Srv {
    pub(crate) name: String,
    /// Leading comment lines of the file.
    doc: Vec<String>,
    /// The file's text, verbatim.
    text: String,
    /// The request, as rosidl names it `<Name>_Request`; its Rust type is `<Name>Request`.
    pub(crate) request: Msg,
    /// The response (`<Name>_Response`, in Rust `<Name>Response`).
    pub(crate) response: Msg,
}

/// Parses the `.srv` file `path` of `package`: the request's fields, a `---` line, the
/// response's fields.
pub(crate) fn parse_srv(package: &str, path: &Path) -> Result<Srv, String> {
    let text = fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let name = type_name_of(path)?;
    let lines: Vec<&str> = text.lines().collect();
    let separators: Vec<usize> = lines.iter().enumerate().filter(|(_, l)| l.trim() == "---").map(|(n, _)| n).collect();
    let &[sep] = separators.as_slice() else {
        return Err(format!(
            "{}: a service needs exactly one `---` line between request and response, found {}",
            path.display(),
            separators.len()
        ));
    };
    let half = |part: &[&str]| part.iter().map(|l| format!("{l}\n")).collect::<String>();
    let mut request = parse_text(package, &format!("{name}Request"), &half(&lines[..sep]), path, 0)?;
    let mut response = parse_text(package, &format!("{name}Response"), &half(&lines[sep + 1..]), path, sep + 1)?;
    let doc = std::mem::take(&mut request.doc);
    request.doc = vec![format!("The request of [`{name}`] (ROS 2: `{package}/srv/{name}_Request`).")];
    response.doc.insert(0, format!("The response of [`{name}`] (ROS 2: `{package}/srv/{name}_Response`)."));
    Ok(Srv { name: name.to_string(), doc, text, request, response })
}

/// `service_msgs/msg/ServiceEventInfo` (ROS 2 Kilted), which the event message of every
/// service uses: only its fields enter the type hash.
const SERVICE_EVENT_INFO: &str = "uint8 REQUEST_SENT = 0\nuint8 REQUEST_RECEIVED = 1\nuint8 RESPONSE_SENT = 2\n\
    uint8 RESPONSE_RECEIVED = 3\nuint8 event_type\nbuiltin_interfaces/Time stamp\nchar[16] client_gid\n\
    int64 sequence_number\n";

/// A field of a nested type (`bounded`: a sequence of at most that many), for the
/// descriptions [`service_types`] derives.
fn nested_field(name: &str, type_name: &str, bounded: Option<u64>) -> Field {
    Field {
        name: name.to_string(),
        rust_type: String::new(),
        doc: String::new(),
        ros_type: FieldType {
            type_id: FIELD_TYPE_NESTED_TYPE + if bounded.is_some() { BOUNDED_SEQUENCE_OFFSET } else { 0 },
            capacity: bounded.unwrap_or(0),
            string_capacity: 0,
            nested_type_name: type_name.to_string(),
        },
    }
}

/// The two descriptions rosidl derives from the service `s` of `package` for its type hash,
/// by `pkg/srv/Type` (rosidl_parser's `Service` and rosidl_generator_type_description's
/// `add_srv`; the request and the response are `s.request` and `s.response`): the service
/// itself, a type of the fields `request_message`, `response_message` and `event_message`,
/// and the event message `<Name>_Event` (`service_msgs/msg/ServiceEventInfo info`, then the
/// request and the response as sequences of at most one).
pub(crate) fn service_types(package: &str, s: &Srv) -> [(String, Msg); 2] {
    let full = |suffix: &str| format!("{package}/srv/{}{suffix}", s.name);
    let derived = |name: String, fields: Vec<Field>| Msg {
        package: package.to_string(),
        dependencies: fields.iter().map(|f| f.ros_type.nested_type_name.clone()).collect(),
        name,
        doc: Vec::new(),
        fields,
        constants: Vec::new(),
        text: String::new(),
    };
    let service = derived(
        s.name.clone(),
        vec![
            nested_field("request_message", &full("_Request"), None),
            nested_field("response_message", &full("_Response"), None),
            nested_field("event_message", &full("_Event"), None),
        ],
    );
    let event = derived(
        format!("{}_Event", s.name),
        vec![
            nested_field("info", "service_msgs/msg/ServiceEventInfo", None),
            nested_field("request", &full("_Request"), Some(1)),
            nested_field("response", &full("_Response"), Some(1)),
        ],
    );
    [(full(""), service), (full("_Event"), event)]
}

fn rust_ident(name: &str) -> String {
    match name {
        "type" | "struct" | "enum" | "fn" | "match" | "ref" | "move" | "loop" | "use" | "mod" | "impl" => {
            format!("r#{name}")
        }
        _ => name.to_string(),
    }
}

/// `s` as Python's `json.dumps(s, ensure_ascii=True)` writes it.
fn json_string(out: &mut String, s: &str) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            '\u{8}' => out.push_str("\\b"),
            '\u{c}' => out.push_str("\\f"),
            ' '..='~' => out.push(c),
            _ => {
                for u in c.encode_utf16(&mut [0; 2]) {
                    let _ = write!(out, "\\u{u:04x}");
                }
            }
        }
    }
    out.push('"');
}

/// The hashable JSON of one `IndividualTypeDescription` (rosidl_generator_type_description's
/// `serialize_individual_type_description` without the `default_value` of the fields, which
/// `calculate_type_hash` removes): keys in rosidl's order, separators `", "` and `": "`.
fn individual_description(out: &mut String, full_name: &str, m: &Msg) {
    out.push_str("{\"type_name\": ");
    json_string(out, full_name);
    out.push_str(", \"fields\": [");
    let empty = [Field {
        name: EMPTY_STRUCTURE_MEMBER.into(),
        rust_type: String::new(),
        doc: String::new(),
        ros_type: FieldType {
            type_id: FIELD_TYPE_UINT8,
            capacity: 0,
            string_capacity: 0,
            nested_type_name: String::new(),
        },
    }];
    let fields = if m.fields.is_empty() { &empty[..] } else { &m.fields[..] };
    for (i, f) in fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        let t = &f.ros_type;
        out.push_str("{\"name\": ");
        json_string(out, &f.name);
        let _ = write!(
            out,
            ", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": {}, \"nested_type_name\": ",
            t.type_id, t.capacity, t.string_capacity
        );
        json_string(out, &t.nested_type_name);
        out.push_str("}}");
    }
    out.push_str("]}");
}

/// The REP 2011 type hash of `full_name` (`pkg/msg/Type`), exactly as
/// rosidl_generator_type_description (`calculate_type_hash`) computes it: the JSON of the
/// `TypeDescription` `{"type_description": <the type>, "referenced_type_descriptions": [<every
/// type it uses, transitively, sorted by type_name>]}` without default values, written like
/// Python's `json.dumps(..., separators=(", ", ": "), sort_keys=False, ensure_ascii=True)`;
/// then `RIHS01_` and the lowercase hex SHA-256 of its UTF-8 bytes.
pub(crate) fn type_hash(full_name: &str, types: &BTreeMap<String, (&Path, &Msg)>) -> Result<String, String> {
    let nested = |m: &Msg| -> Vec<String> {
        m.fields.iter().map(|f| f.ros_type.nested_type_name.clone()).filter(|n| !n.is_empty()).collect()
    };
    let (_, top) = types.get(full_name).ok_or_else(|| format!("no .msg file for `{full_name}`"))?;
    // The transitive closure of the nested types, sorted by name as rosidl sorts it.
    let mut referenced: BTreeMap<&str, &Msg> = BTreeMap::new();
    let mut queue: Vec<(String, &str)> = nested(top).into_iter().map(|n| (n, full_name)).collect();
    while let Some((name, used_by)) = queue.pop() {
        if referenced.contains_key(name.as_str()) {
            continue;
        }
        let (key, (_, m)) = types.get_key_value(&name).ok_or_else(|| {
            let file = types.get(used_by).map_or_else(|| used_by.to_string(), |(f, _)| f.display().to_string());
            format!("{file}: uses `{name}`, which has no .msg file here (add it under ros_interfaces/)")
        })?;
        queue.extend(nested(m).into_iter().map(|n| (n, key.as_str())));
        referenced.insert(key.as_str(), m);
    }
    let mut json = String::from("{\"type_description\": ");
    individual_description(&mut json, full_name, top);
    json.push_str(", \"referenced_type_descriptions\": [");
    for (i, (name, m)) in referenced.iter().enumerate() {
        if i > 0 {
            json.push_str(", ");
        }
        individual_description(&mut json, name, m);
    }
    json.push_str("]}");
    let digest = Sha256::digest(json.as_bytes());
    let mut hash = String::from("RIHS01_");
    for b in digest.iter() {
        let _ = write!(hash, "{b:02x}");
    }
    Ok(hash)
}

/// The Rust struct of `m` (generated from `file`) and its constants. A message without
/// fields gets rosidl's member for it, so that its CDR bytes are rosidl's too.
fn emit_struct(out: &mut String, m: &Msg, file: &Path) {
    for d in &m.doc {
        let _ = writeln!(out, "/// {d}");
    }
    if !m.doc.is_empty() {
        let _ = writeln!(out, "///");
    }
    let _ = writeln!(out, "/// Generated from `{}`.", file.display());
    let _ = writeln!(out, "#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]");
    let _ = writeln!(out, "pub struct {} {{", m.name);
    for f in &m.fields {
        if !f.doc.is_empty() {
            let _ = writeln!(out, "    /// {}", f.doc);
        }
        let _ = writeln!(out, "    pub {}: {},", rust_ident(&f.name), f.rust_type);
    }
    if m.fields.is_empty() {
        let _ = writeln!(out, "    /// The member rosidl gives a message without fields (always 0).");
        let _ = writeln!(out, "    pub {EMPTY_STRUCTURE_MEMBER}: u8,");
    }
    let _ = writeln!(out, "}}\n");
    if !m.constants.is_empty() {
        let _ = writeln!(out, "impl {} {{", m.name);
        for c in &m.constants {
            if !c.doc.is_empty() {
                let _ = writeln!(out, "    /// {}", c.doc);
            }
            let value = if c.rust_type == "&str" { format!("{:?}", c.value) } else { c.value.clone() };
            let _ = writeln!(out, "    pub const {}: {} = {};", c.name, c.rust_type, value);
        }
        let _ = writeln!(out, "}}\n");
    }
}

/// The struct of the message `m` (from `file`) and its `RosMessage` impl.
fn emit(out: &mut String, m: &Msg, file: &Path, type_hash: &str) {
    emit_struct(out, m, file);
    let deps: Vec<String> = m.dependencies.iter().map(|d| format!("{d:?}")).collect();
    let _ = writeln!(
        out,
        "impl crate::RosMessage for {name} {{\n    const PACKAGE: &'static str = {pkg:?};\n    const NAME: &'static str = {name:?};\n    const DEFINITION: &'static str = {text:?};\n    const DEPENDENCIES: &'static [&'static str] = &[{deps}];\n    const FIELDS: &'static [(&'static str, &'static str)] = &[{fields}];\n    const TYPE_HASH: &'static str = {type_hash:?};\n}}\n",
        name = m.name,
        pkg = m.package,
        text = m.text,
        deps = deps.join(", "),
        fields = m.fields.iter().map(|f| format!("({:?}, {:?})", f.name, f.rust_type)).collect::<Vec<_>>().join(", "),
    );
}

/// The request and response structs of the service `s` (from `file`), its marker type and
/// its `RosService` impl; `hashes`: of the service, the request, the response and the event.
fn emit_service(out: &mut String, s: &Srv, file: &Path, hashes: [&str; 4]) {
    emit_struct(out, &s.request, file);
    emit_struct(out, &s.response, file);
    for d in &s.doc {
        let _ = writeln!(out, "/// {d}");
    }
    if !s.doc.is_empty() {
        let _ = writeln!(out, "///");
    }
    let _ =
        writeln!(out, "/// Generated from `{}`: [`{}`] and [`{}`].", file.display(), s.request.name, s.response.name);
    let _ = writeln!(out, "#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]");
    let _ = writeln!(out, "pub struct {};\n", s.name);
    let [service, request, response, event] = hashes;
    let _ = writeln!(
        out,
        "impl crate::RosService for {name} {{\n    type Request = {req};\n    type Response = {resp};\n    const PACKAGE: &'static str = {package:?};\n    const NAME: &'static str = {name:?};\n    const DEFINITION: &'static str = {text:?};\n    const TYPE_HASH: &'static str = {service:?};\n    const REQUEST_TYPE_HASH: &'static str = {request:?};\n    const RESPONSE_TYPE_HASH: &'static str = {response:?};\n    const EVENT_TYPE_HASH: &'static str = {event:?};\n}}\n",
        name = s.name,
        req = s.request.name,
        resp = s.response.name,
        package = s.request.package,
        text = s.text,
    );
}

/// The files of `dir` named `*.<ext>`, sorted.
pub(crate) fn interface_files(dir: &Path, ext: &str) -> Result<Vec<PathBuf>, String> {
    let mut files: Vec<PathBuf> = fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == ext))
        .collect();
    files.sort();
    Ok(files)
}

/// The interfaces of one package: its messages and services, each with its file (relative
/// to the crate).
struct Package {
    name: String,
    msgs: Vec<(PathBuf, Msg)>,
    srvs: Vec<(PathBuf, Srv)>,
}

impl Package {
    /// The package whose `msg/` and `srv/` directories are in `dir` (either may be absent).
    fn read(name: &str, dir: &Path, root: &Path) -> Result<Self, String> {
        let relative = |f: &Path| f.strip_prefix(root).unwrap_or(f).to_path_buf();
        let files =
            |kind: &str| if dir.join(kind).is_dir() { interface_files(&dir.join(kind), kind) } else { Ok(vec![]) };
        let msgs =
            files("msg")?.into_iter().map(|f| Ok((relative(&f), parse(name, &f)?))).collect::<Result<_, String>>()?;
        let srvs = files("srv")?
            .into_iter()
            .map(|f| Ok((relative(&f), parse_srv(name, &f)?)))
            .collect::<Result<_, String>>()?;
        Ok(Package { name: name.to_string(), msgs, srvs })
    }

    /// The Rust path of its module `kind` (`msg`, `srv`) in the crate: `wncs_msgs`' at the
    /// top, the others' under the package's name.
    fn module(&self, kind: &str) -> String {
        if self.name == "wncs_msgs" {
            kind.to_string()
        } else {
            format!("{}::{kind}", self.name)
        }
    }
}

/// `text` indented by `levels` times four spaces (empty lines stay empty).
fn indent(text: &str, levels: usize) -> String {
    let pad = " ".repeat(4 * levels);
    text.lines().map(|l| if l.is_empty() { String::new() } else { format!("{pad}{l}") }).collect::<Vec<_>>().join("\n")
}

fn main() -> Result<(), String> {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").map_err(|e| e.to_string())?);
    // A directory makes cargo rerun this on a change anywhere below it.
    for dir in ["msg", "srv", "ros_interfaces"] {
        println!("cargo:rerun-if-changed={}", root.join(dir).display());
    }
    let mut packages = vec![Package::read("wncs_msgs", &root, &root)?];
    let mut standard: Vec<PathBuf> =
        fs::read_dir(root.join("ros_interfaces")).map_err(|e| e.to_string())?.flatten().map(|e| e.path()).collect();
    standard.sort();
    for dir in standard {
        let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        packages.push(Package::read(&name, &dir, &root)?);
    }
    // What only the services' type hashes need: the service types rosidl derives, and the
    // event info their event messages use.
    let build_rs = Path::new("build.rs");
    let event_info = parse_text("service_msgs", "ServiceEventInfo", SERVICE_EVENT_INFO, build_rs, 0)?;
    let derived: Vec<(&Path, [(String, Msg); 2])> = packages
        .iter()
        .flat_map(|p| p.srvs.iter().map(move |(f, s)| (f.as_path(), service_types(&p.name, s))))
        .collect();
    let mut types: BTreeMap<String, (&Path, &Msg)> = BTreeMap::new();
    types.insert("service_msgs/msg/ServiceEventInfo".into(), (build_rs, &event_info));
    for p in &packages {
        for (f, m) in &p.msgs {
            types.insert(format!("{}/msg/{}", p.name, m.name), (f.as_path(), m));
        }
        for (f, s) in &p.srvs {
            types.insert(format!("{}/srv/{}_Request", p.name, s.name), (f.as_path(), &s.request));
            types.insert(format!("{}/srv/{}_Response", p.name, s.name), (f.as_path(), &s.response));
        }
    }
    for (f, both) in &derived {
        for (name, m) in both {
            types.insert(name.clone(), (f, m));
        }
    }
    let mut out = String::from("// Generated by msgs/build.rs from the .msg and .srv files. Do not edit.\n\n");
    let mut registry = Vec::new();
    let mut service_registry = Vec::new();
    let mut hashes = Vec::new();
    for p in &packages {
        let mut msgs = String::new();
        for (rel, m) in &p.msgs {
            let full_name = format!("{}/msg/{}", p.name, m.name);
            let hash = type_hash(&full_name, &types)?;
            emit(&mut msgs, m, rel, &hash);
            registry.push(format!("({full_name:?}, {:?})", m.text));
            hashes.push(format!("({full_name:?}, <{}::{} as RosMessage>::TYPE_HASH)", p.module("msg"), m.name));
        }
        let mut srvs = String::new();
        for (rel, s) in &p.srvs {
            let full_name = format!("{}/srv/{}", p.name, s.name);
            let hash = |suffix: &str| type_hash(&format!("{full_name}{suffix}"), &types);
            emit_service(&mut srvs, s, rel, [&hash("")?, &hash("_Request")?, &hash("_Response")?, &hash("_Event")?]);
            service_registry.push(format!("({full_name:?}, {:?})", s.text));
            for (suffix, konst) in [
                ("", "TYPE_HASH"),
                ("_Request", "REQUEST_TYPE_HASH"),
                ("_Response", "RESPONSE_TYPE_HASH"),
                ("_Event", "EVENT_TYPE_HASH"),
            ] {
                hashes.push(format!(
                    "(\"{full_name}{suffix}\", <{}::{} as RosService>::{konst})",
                    p.module("srv"),
                    s.name
                ));
            }
        }
        if p.name == "wncs_msgs" {
            let _ =
                writeln!(out, "/// Messages of `wncs_msgs` (`msg/*.msg`).\npub mod msg {{\n{}\n}}\n", indent(&msgs, 1));
            let _ =
                writeln!(out, "/// Services of `wncs_msgs` (`srv/*.srv`).\npub mod srv {{\n{}\n}}\n", indent(&srvs, 1));
            continue;
        }
        let mut modules = Vec::new();
        if !msgs.is_empty() {
            modules.push(format!("/// Messages.\npub mod msg {{\n{}\n}}", indent(&msgs, 1)));
        }
        if !srvs.is_empty() {
            modules.push(format!("/// Services.\npub mod srv {{\n{}\n}}", indent(&srvs, 1)));
        }
        let _ = writeln!(
            out,
            "/// The standard interfaces of `{}` that wncs uses.\npub mod {} {{\n{}\n}}\n",
            p.name,
            p.name,
            indent(&modules.join("\n\n"), 1)
        );
    }
    let _ = writeln!(
        out,
        "/// Every service of the crate: `(pkg/srv/Type, .srv text)`.\npub const SERVICES: &[(&str, &str)] = &[{}];",
        service_registry.join(", ")
    );
    let _ = writeln!(
        out,
        "/// Every message of the crate: `(pkg/msg/Type, .msg text)`.\npub const DEFINITIONS: &[(&str, &str)] = &[{}];",
        registry.join(", ")
    );
    let _ = writeln!(
        out,
        "/// Every interface of the crate and its REP 2011 type hash: `(pkg/msg/Type, RosMessage::TYPE_HASH)`, and per service `(pkg/srv/Type, RosService::TYPE_HASH)` and its `_Request`, `_Response` and `_Event` with their `RosService` hashes.\npub const TYPE_HASHES: &[(&str, &str)] = &[{}];",
        hashes.join(", ")
    );
    let dest = PathBuf::from(std::env::var("OUT_DIR").map_err(|e| e.to_string())?).join("generated.rs");
    fs::write(&dest, out).map_err(|e| format!("{}: {e}", dest.display()))?;
    Ok(())
}
