//! The fuzz harness's targets (`benches/fuzz/`) on their seeds and on every failure it
//! found (`tests/data/fuzz/<target>/<case>/`, with the failure in `FOUND`): each seed, a
//! shipped file or a test bag, is accepted, and no kept case panics any more.

#[path = "../benches/fuzz/targets.rs"]
mod targets;

fn run(target: targets::Target, input: &targets::Input) -> Result<Result<(), String>, String> {
    let dir = tempfile::tempdir().unwrap();
    targets::write(input, dir.path());
    std::panic::catch_unwind(|| targets::run(target, dir.path())).map_err(|p| {
        p.downcast_ref::<String>().cloned().or(p.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default()
    })
}

#[test]
fn every_seed_is_accepted() {
    for target in targets::ALL {
        let seeds = targets::seeds(target);
        assert!(!seeds.is_empty(), "{target:?} has no seeds");
        for input in &seeds {
            let names: Vec<&str> = input.iter().map(|(n, _)| n.as_str()).collect();
            let r = run(target, input);
            assert_eq!(r, Ok(Ok(())), "{target:?} on a seed ({names:?}, {} bytes)", input[0].1.len());
        }
    }
}

#[test]
fn no_kept_failure_panics() {
    let corpus = targets::root().join("tests/data/fuzz");
    for target in targets::ALL {
        let Ok(cases) = std::fs::read_dir(corpus.join(target.name())) else { continue };
        for case in cases.filter_map(Result::ok).map(|e| e.path()) {
            let input: targets::Input = std::fs::read_dir(&case)
                .unwrap()
                .filter_map(Result::ok)
                .filter(|e| e.file_name() != "FOUND")
                .map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap()))
                .collect();
            let found = std::fs::read_to_string(case.join("FOUND")).unwrap_or_default();
            let r = run(target, &input);
            assert!(r.is_ok(), "{}: {} (found: {found})", case.display(), r.unwrap_err());
        }
    }
}
