//! Generates the Rust types of `msg/*.msg` (package `wncs_msgs`) and of the standard
//! interfaces they and the nodes use (`ros_interfaces/<package>/msg/*.msg`).
//!
//! The `.msg` files are the single source of truth (DESIGN.md section 5): a field added
//! there appears here at the next build, in the same order, so the CDR bytes the nodes
//! write are the ones rosidl-generated readers expect. Supported: the ROS 2 primitive
//! types, `string`, bounded strings (`string<=N`, unbounded here), nested messages
//! (`pkg/Type` or a type of the same package), unbounded, bounded and fixed arrays, and
//! constants. Default values are rejected with the file and line, not ignored.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

/// One parsed `.msg` file.
struct Msg {
    package: String,
    name: String,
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

fn parse(package: &str, path: &Path) -> Result<Msg, String> {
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
        msg.fields.push(Field { name: rest.to_string(), rust_type, doc: comment });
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

fn emit(out: &mut String, m: &Msg, file: &Path) {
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
        "impl crate::RosMessage for {name} {{\n    const PACKAGE: &'static str = {pkg:?};\n    const NAME: &'static str = {name:?};\n    const DEFINITION: &'static str = {text:?};\n    const DEPENDENCIES: &'static [&'static str] = &[{deps}];\n    const FIELDS: &'static [(&'static str, &'static str)] = &[{fields}];\n}}\n",
        name = m.name,
        pkg = m.package,
        text = m.text,
        deps = deps.join(", "),
        fields = m.fields.iter().map(|f| format!("({:?}, {:?})", f.name, f.rust_type)).collect::<Vec<_>>().join(", "),
    );
}

fn msg_files(dir: &Path) -> Result<Vec<PathBuf>, String> {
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
    let mut out = String::from("// Generated by msgs/build.rs from the .msg files. Do not edit.\n\n");
    let mut registry = Vec::new();
    for (package, dir) in &packages {
        println!("cargo:rerun-if-changed={}", dir.display());
        let mut body = String::new();
        for file in msg_files(dir)? {
            println!("cargo:rerun-if-changed={}", file.display());
            let m = parse(package, &file)?;
            let rel = file.strip_prefix(&root).unwrap_or(&file).to_path_buf();
            emit(&mut body, &m, &rel);
            registry.push(format!("({:?}, {:?})", format!("{package}/msg/{}", m.name), m.text));
        }
        let body =
            body.lines().map(|l| if l.is_empty() { String::new() } else { format!("    {l}") }).collect::<Vec<_>>();
        if package == "wncs_msgs" {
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
    let dest = PathBuf::from(std::env::var("OUT_DIR").map_err(|e| e.to_string())?).join("generated.rs");
    fs::write(&dest, out).map_err(|e| format!("{}: {e}", dest.display()))?;
    Ok(())
}
