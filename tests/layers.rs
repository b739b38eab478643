//! The library's layers point one way (README, "Layers"): no module of `src/` names a module of
//! a higher layer through `crate::`. Reads every `.rs` file under `src/` and fails on an
//! up-import, naming the file, the line and both layers. The simulator and the CLI are crates
//! of their own (`crates/`), above the library, so they cannot be named from it at all.

use crate::common;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Top-level modules of `src/` by layer, lowest first. A module may use its own layer and
/// the ones below.
const LAYERS: &[(&str, &[&str])] = &[
    (
        "foundation",
        &[
            "imgproc",
            "geometry",
            "schedule",
            "simd",
            "image_io",
            "bounded_read",
            "output_file",
            "path_json",
            "test_seed",
            "test_strategies",
        ],
    ),
    ("camera", &["camera"]),
    ("pose", &["pose"]),
    ("detection and calibration", &["aruco", "calib"]),
    ("localize", &["localize"]),
];

/// `#[macro_export]` macros, which Rust places at the crate root (`crate::name`), with the
/// module that defines them and whose layer they belong to.
const EXPORTED_MACROS: &[(&str, &str)] = &[("__simd_twin", "simd")];

/// The module a `crate::name` path stands for: `name`, or an exported macro's module.
fn module_of(name: &str) -> &str {
    EXPORTED_MACROS
        .iter()
        .find(|(m, _)| *m == name)
        .map_or(name, |(_, module)| module)
}

/// The crate root's aggregators, which name every layer by design: the crate-wide error type,
/// the fuzzing entry points and the parity tests' re-exports (both `#[doc(hidden)]`).
const ROOT: &[&str] = &["lib", "error", "fuzzing", "parity"];

fn rank(module: &str) -> Option<usize> {
    LAYERS.iter().position(|(_, ms)| ms.contains(&module))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.expect("directory entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// Every `crate::name` in `line` outside a `//` comment (doc links in comments do not count).
fn crate_paths(line: &str) -> Vec<&str> {
    let code = line.split("//").next().unwrap_or("");
    let mut found = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        let after = &rest[i + "crate::".len()..];
        let end = after
            .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
            .unwrap_or(after.len());
        found.push(&after[..end]);
        rest = &after[end..];
    }
    found
}

/// The first-level names of every `crate::{...}` group in `code` (comments already removed),
/// with the 0-based line each group starts on; groups may span lines and nest.
fn grouped(code: &str) -> Vec<(usize, String)> {
    let mut found = Vec::new();
    let mut from = 0;
    while let Some(i) = code[from..].find("crate::{") {
        let start = from + i + "crate::{".len();
        let line = code[..start].matches('\n').count();
        let (mut depth, mut item, mut end) = (1usize, String::new(), code.len());
        let mut at_top = true;
        for (k, c) in code[start..].char_indices() {
            match c {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        end = start + k;
                        break;
                    }
                }
                ',' if depth == 1 => at_top = true,
                c if depth == 1 && at_top && (c.is_ascii_alphanumeric() || c == '_') => {
                    item.push(c)
                }
                _ if depth == 1 && !item.is_empty() => {
                    found.push((line, std::mem::take(&mut item)));
                    at_top = false;
                }
                _ => {}
            }
        }
        if !item.is_empty() {
            found.push((line, item));
        }
        from = end;
    }
    found
}

/// `text` without `//` comments (doc comments included), line for line.
fn without_comments(text: &str) -> String {
    text.lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn no_module_imports_a_higher_layer() {
    let src = common::root().join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    let mut unknown = BTreeMap::new();
    let mut failures = Vec::new();
    for file in &files {
        let rel = file.strip_prefix(&src).expect("under src");
        let top = rel
            .components()
            .next()
            .and_then(|c| c.as_os_str().to_str())
            .expect("a path")
            .trim_end_matches(".rs")
            .to_string();
        if ROOT.contains(&top.as_str()) || top == "main" {
            continue;
        }
        let Some(own) = rank(&top) else {
            unknown.insert(top, rel.display().to_string());
            continue;
        };
        let text = without_comments(&std::fs::read_to_string(file).expect("readable source"));
        let lines: Vec<&str> = text.lines().collect();
        let mut names: Vec<(usize, String)> = lines
            .iter()
            .enumerate()
            .flat_map(|(n, l)| crate_paths(l).into_iter().map(move |m| (n, m.to_string())))
            .collect();
        names.extend(grouped(&text));
        for (n, name) in names {
            let line = lines.get(n).copied().unwrap_or("");
            {
                let name = module_of(&name).to_string();
                if name.is_empty() || name == top {
                    continue;
                }
                match rank(&name) {
                    Some(r) if r > own => failures.push(format!(
                        "src/{}:{}: {top} ({}) uses crate::{name} ({}): {}",
                        rel.display(),
                        n + 1,
                        LAYERS[own].0,
                        LAYERS[r].0,
                        line.trim()
                    )),
                    Some(_) => {}
                    None if ROOT.contains(&name.as_str()) => failures.push(format!(
                        "src/{}:{}: {top} uses the crate root's crate::{name}",
                        rel.display(),
                        n + 1
                    )),
                    None => {
                        unknown.insert(name, format!("named in src/{}", rel.display()));
                    }
                }
            }
        }
    }
    assert!(
        unknown.is_empty(),
        "modules not in LAYERS (add them to their layer): {unknown:?}"
    );
    assert!(
        failures.is_empty(),
        "imports that point up:\n{}",
        failures.join("\n")
    );
}

#[test]
fn the_parser_sees_grouped_and_inline_paths() {
    assert_eq!(crate_paths("use crate::pose::rotation;"), ["pose"]);
    assert_eq!(
        crate_paths("let x = crate::camera::f(crate::geometry::g());"),
        ["camera", "geometry"]
    );
    assert!(crate_paths("// see crate::localize").is_empty());
    let names = |code: &str| -> Vec<String> { grouped(code).into_iter().map(|g| g.1).collect() };
    assert_eq!(names("use crate::{camera::X, pose};"), ["camera", "pose"]);
    assert_eq!(
        names("use crate::{\n    camera::{a, b},\n    geometry::Pose2,\n};"),
        ["camera", "geometry"]
    );
    assert_eq!(grouped("x\nuse crate::{pose};")[0].0, 1);
    assert_eq!(without_comments("a // crate::x\nb"), "a \nb");
    assert_eq!(rank("localize"), Some(LAYERS.len() - 1));
    assert!(rank("camera") < rank("aruco"));
}
