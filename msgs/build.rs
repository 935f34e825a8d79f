//! Generates the Rust types of `msg/*.msg` (package `wncs_msgs`) and of the standard
//! interfaces they and the nodes use (`ros_interfaces/<package>/msg/*.msg`).
//!
//! The `.msg` files are the single source of truth (DESIGN.md section 5): a field added
//! there appears here at the next build, in the same order, so the CDR bytes the nodes
//! write are the ones rosidl-generated readers expect. Supported: the ROS 2 primitive
//! types, `string`, bounded strings (`string<=N`, unbounded here), nested messages
//! (`pkg/Type` or a type of the same package), unbounded, bounded and fixed arrays, and
//! constants. Default values are rejected with the file and line, not ignored.
//!
//! Each type also gets its ROS 2 type description hash (`RosMessage::TYPE_HASH`,
//! `RIHS01_<sha256>`, REP 2011), computed as rosidl_generator_type_description computes it:
//! see [`type_hash`].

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

pub(crate) fn parse(package: &str, path: &Path) -> Result<Msg, String> {
    let text = fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let name = path.file_stem().and_then(|s| s.to_str()).ok_or_else(|| format!("{}: bad file name", path.display()))?;
    let mut msg = Msg {
        package: package.to_string(),
        name: name.to_string(),
        doc: Vec::new(),
        fields: Vec::new(),
        constants: Vec::new(),
        text: text.clone(),
        dependencies: Vec::new(),
    };
    for (n, line) in text.lines().enumerate() {
        let at = |e: String| format!("{}:{}: {e}", path.display(), n + 1);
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
        if rest.contains(char::is_whitespace) {
            return Err(at(format!("default values are not supported: `{body}`")));
        }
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

fn emit(out: &mut String, m: &Msg, file: &Path, type_hash: &str) {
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

pub(crate) fn msg_files(dir: &Path) -> Result<Vec<PathBuf>, String> {
    let mut files: Vec<PathBuf> = fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "msg"))
        .collect();
    files.sort();
    Ok(files)
}

fn main() -> Result<(), String> {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").map_err(|e| e.to_string())?);
    let mut packages: BTreeMap<String, PathBuf> = BTreeMap::new();
    packages.insert("wncs_msgs".into(), root.join("msg"));
    for e in fs::read_dir(root.join("ros_interfaces")).map_err(|e| e.to_string())?.flatten() {
        packages.insert(e.file_name().to_string_lossy().into_owned(), e.path().join("msg"));
    }
    let mut parsed: Vec<(&String, Vec<(PathBuf, Msg)>)> = Vec::new();
    for (package, dir) in &packages {
        println!("cargo:rerun-if-changed={}", dir.display());
        let mut msgs = Vec::new();
        for file in msg_files(dir)? {
            println!("cargo:rerun-if-changed={}", file.display());
            let m = parse(package, &file)?;
            msgs.push((file.strip_prefix(&root).unwrap_or(&file).to_path_buf(), m));
        }
        parsed.push((package, msgs));
    }
    let types: BTreeMap<String, (&Path, &Msg)> = parsed
        .iter()
        .flat_map(|(package, msgs)| {
            msgs.iter().map(move |(f, m)| (format!("{package}/msg/{}", m.name), (f.as_path(), m)))
        })
        .collect();
    let mut out = String::from("// Generated by msgs/build.rs from the .msg files. Do not edit.\n\n");
    let mut registry = Vec::new();
    let mut hashes = Vec::new();
    for (package, msgs) in &parsed {
        let mut body = String::new();
        for (rel, m) in msgs {
            let full_name = format!("{package}/msg/{}", m.name);
            let hash = type_hash(&full_name, &types)?;
            emit(&mut body, m, rel, &hash);
            registry.push(format!("({full_name:?}, {:?})", m.text));
            let path = if *package == "wncs_msgs" {
                format!("msg::{}", m.name)
            } else {
                format!("{package}::msg::{}", m.name)
            };
            hashes.push(format!("({full_name:?}, <{path} as RosMessage>::TYPE_HASH)"));
        }
        let body =
            body.lines().map(|l| if l.is_empty() { String::new() } else { format!("    {l}") }).collect::<Vec<_>>();
        if *package == "wncs_msgs" {
            let _ =
                writeln!(out, "/// Messages of `wncs_msgs` (`msg/*.msg`).\npub mod msg {{\n{}\n}}\n", body.join("\n"));
        } else {
            let _ = writeln!(
                out,
                "/// The standard interfaces of `{package}` that wncs uses.\npub mod {package} {{\n    /// Messages.\n    pub mod msg {{\n{}\n    }}\n}}\n",
                body.iter().map(|l| if l.is_empty() { l.clone() } else { format!("    {l}") }).collect::<Vec<_>>().join("\n")
            );
        }
    }
    let _ = writeln!(
        out,
        "/// Every interface of the crate: `(pkg/msg/Type, .msg text)`.\npub const DEFINITIONS: &[(&str, &str)] = &[{}];",
        registry.join(", ")
    );
    let _ = writeln!(
        out,
        "/// Every interface of the crate: `(pkg/msg/Type, RosMessage::TYPE_HASH)` (REP 2011).\npub const TYPE_HASHES: &[(&str, &str)] = &[{}];",
        hashes.join(", ")
    );
    let dest = PathBuf::from(std::env::var("OUT_DIR").map_err(|e| e.to_string())?).join("generated.rs");
    fs::write(&dest, out).map_err(|e| format!("{}: {e}", dest.display()))?;
    Ok(())
}
