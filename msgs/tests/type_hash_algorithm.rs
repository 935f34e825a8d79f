//! The REP 2011 hash of `build.rs` on field types the crate's own messages do not use
//! (bounded strings, wstrings, fixed arrays, bounded sequences, `byte`/`char`, nested
//! arrays, an empty message): `build.rs` is compiled here as a module and run on the sample
//! package `tests/data/rihs_samples`, whose hashes rosidl itself computed
//! (`tests/data/sample_type_hashes.json`, made by `tests/data/make_sample_hashes.py`).

use std::collections::BTreeMap;
use std::path::Path;

#[path = "../build.rs"]
#[allow(dead_code)]
mod build;

#[test]
fn sample_hashes_are_rosidls() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let fixture = data.join("sample_type_hashes.json");
    let text = std::fs::read_to_string(&fixture).unwrap_or_else(|e| panic!("{}: {e}", fixture.display()));
    let expected: BTreeMap<String, String> =
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", fixture.display()));

    let files = build::interface_files(&data.join("rihs_samples/msg"), "msg").unwrap();
    let msgs: Vec<(std::path::PathBuf, build::Msg)> =
        files.into_iter().map(|f| (f.clone(), build::parse("rihs_samples", &f).unwrap())).collect();
    let types: BTreeMap<String, (&Path, &build::Msg)> =
        msgs.iter().map(|(f, m)| (format!("rihs_samples/msg/{}", m.name), (f.as_path(), m))).collect();
    let computed: BTreeMap<String, String> =
        types.keys().map(|name| (name.clone(), build::type_hash(name, &types).unwrap())).collect();
    assert_eq!(computed, expected);
}

/// A nested type without a `.msg` file is a build error naming the file that uses it.
#[test]
fn a_missing_nested_type_names_the_file() {
    let dir = std::env::temp_dir().join(format!("wncs-msgs-rihs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("Uses.msg");
    std::fs::write(&file, "other_pkg/Missing thing\n").unwrap();
    let m = build::parse("rihs_samples", &file).unwrap();
    let types = BTreeMap::from([("rihs_samples/msg/Uses".to_string(), (file.as_path(), &m))]);
    let err = build::type_hash("rihs_samples/msg/Uses", &types).unwrap_err();
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(err.contains("Uses.msg") && err.contains("other_pkg/msg/Missing"), "{err}");
}

/// A `.srv` file without exactly one `---` line is a build error naming the file; the
/// response's lines are numbered as in the file, and a default other than the type's zero
/// is refused there (a zero, as rcl_interfaces' `bool read_only false`, is what `Default` gives).
#[test]
fn a_service_needs_one_separator() {
    let dir = std::env::temp_dir().join(format!("wncs-msgs-srv-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("Bad.srv");
    std::fs::write(&file, "string name\n").unwrap();
    let none = build::parse_srv("wncs_msgs", &file).err().unwrap();
    std::fs::write(&file, "string name\n---\nbool ok extra\n").unwrap();
    let default = build::parse_srv("wncs_msgs", &file).err().unwrap();
    std::fs::write(&file, "string name\n---\nbool ok false\nfloat64 gain 0.0\nstring note \"\"\n").unwrap();
    let good = build::parse_srv("wncs_msgs", &file).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(none.contains("Bad.srv") && none.contains("found 0"), "{none}");
    assert!(default.contains("Bad.srv:3:"), "{default}");
    assert_eq!((good.request.name.as_str(), good.response.name.as_str()), ("BadRequest", "BadResponse"));
}
