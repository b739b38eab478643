//! The README shows only flags the CLI accepts (issue 23: it documented `localize --map FILE`
//! before the flag existed).
//!
//! Every shell line of the README's code blocks (continuations joined) and every inline code
//! span is read. Where it names a subcommand (`overcam SUB ...`, `cargo run --release -- SUB
//! ...`, or a span starting with `SUB --`), each `--flag` after it must appear in `overcam SUB
//! --help` (`overcam SUB NESTED --help` when SUB has subcommands, as `board charuco` does, so
//! the parent's examples cannot vouch for a flag); a span of flags alone (prose such as "`--map FILE` gives ...") must name a flag of
//! some subcommand. Lines of other tools (cargo's own flags before `--`, Python, scripts) are
//! skipped; the few flags of other tools that the prose names alone are listed in
//! [`FOREIGN`] with the file that must define them, so the list cannot go stale.

use crate::common;

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// Flags of other programs the README names in prose, and the file that defines each.
const FOREIGN: &[(&str, &str)] = &[
    ("--quick", "scripts/bench-all.sh"),
    (
        "--fisheye",
        "crates/overcam-tools/src/bin/render_chessboards.rs",
    ),
];

fn help(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_overcam"))
        .args(args)
        .output()
        .expect("run overcam");
    String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr)
}

/// `--name`: two dashes and a letter (`---`, a YAML document separator, is not a flag).
fn is_flag(w: &str) -> bool {
    w.strip_prefix("--")
        .is_some_and(|rest| rest.starts_with(|c: char| c.is_ascii_alphabetic()))
}

/// The long flags of a help text (`--name` as a word).
fn flags_of(text: &str) -> BTreeSet<String> {
    text.split(|c: char| !(c.is_ascii_alphanumeric() || c == '-' || c == '_'))
        .filter(|w| is_flag(w))
        .map(str::to_owned)
        .collect()
}

/// The subcommands of `overcam --help`.
fn subcommands() -> Vec<String> {
    let out = subcommands_of(&[]);
    assert!(out.len() >= 5, "subcommands of overcam --help: {out:?}");
    out
}

/// The subcommands of `overcam ARGS... --help` (none for most).
fn subcommands_of(args: &[&str]) -> Vec<String> {
    let mut args = args.to_vec();
    args.push("--help");
    let text = help(&args);
    let mut out = Vec::new();
    let mut inside = false;
    for line in text.lines() {
        if line.starts_with("Commands:") {
            inside = true;
        } else if inside {
            let Some(name) = line
                .strip_prefix("  ")
                .and_then(|l| l.split_whitespace().next())
            else {
                break;
            };
            if name != "help" {
                out.push(name.to_owned());
            }
        }
    }
    out
}

/// Shell lines of the fenced code blocks (a trailing `\` joins the next line), then the
/// inline code spans of the prose.
fn readme_commands(readme: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut in_block = false;
    let mut joined = String::new();
    let mut prose = String::new();
    for line in readme.lines() {
        if line.trim_start().starts_with("```") {
            in_block = !in_block;
            continue;
        }
        if in_block {
            let l = line.trim();
            if l.starts_with('#') {
                continue;
            }
            if let Some(head) = l.strip_suffix('\\') {
                joined.push_str(head);
                joined.push(' ');
            } else {
                joined.push_str(l);
                out.push(std::mem::take(&mut joined));
            }
        } else {
            prose.push_str(line);
            prose.push('\n');
        }
    }
    out.extend(prose.split('`').skip(1).step_by(2).map(str::to_owned));
    out
}

#[test]
fn every_flag_the_readme_shows_is_accepted() {
    let root = common::root();
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let subs = subcommands();
    let helps: BTreeMap<&str, BTreeSet<String>> = subs
        .iter()
        .map(|s| (s.as_str(), flags_of(&help(&[s, "--help"]))))
        .collect();
    // Flags of nested subcommands (`overcam board charuco --squares`): checked against
    // `overcam board charuco --help`, not the parent's examples.
    let nested: BTreeMap<(&str, String), BTreeSet<String>> = subs
        .iter()
        .flat_map(|s| {
            subcommands_of(&[s])
                .into_iter()
                .map(move |n| (s.as_str(), n))
        })
        .map(|(s, n)| {
            let flags = flags_of(&help(&[s, &n, "--help"]));
            ((s, n), flags)
        })
        .collect();
    assert!(
        nested.contains_key(&("board", "guess".to_owned())),
        "nested subcommands: {:?}",
        nested.keys()
    );
    let all: BTreeSet<&String> = helps.values().chain(nested.values()).flatten().collect();
    for (flag, file) in FOREIGN {
        let text = std::fs::read_to_string(root.join(file)).unwrap();
        assert!(
            text.contains(flag),
            "{flag} is no longer in {file}: update FOREIGN"
        );
    }
    let mut bad = Vec::new();
    let mut checked = 0;
    for command in readme_commands(&readme) {
        let words: Vec<&str> = command.split_whitespace().collect();
        // Where overcam's own arguments start, and the subcommand if one is named.
        let start = if let Some(i) = words.iter().position(|w| w.ends_with("overcam")) {
            i + 1
        } else if words.first().is_some_and(|w| *w == "cargo") {
            match words.iter().position(|w| *w == "--") {
                Some(i) => i + 1,
                None => continue,
            }
        } else if words.first().is_some_and(|w| subs.iter().any(|s| s == w)) {
            0
        } else if words.first().is_some_and(|w| is_flag(w)) {
            // Prose flags alone: some subcommand must have each.
            for w in &words {
                let flag = w.split('=').next().unwrap_or(w);
                if is_flag(flag) {
                    checked += 1;
                    let foreign = FOREIGN.iter().any(|(f, _)| *f == flag);
                    if !foreign && !all.contains(&flag.to_owned()) {
                        bad.push(format!("`{command}`: no subcommand has {flag}"));
                    }
                }
            }
            continue;
        } else {
            continue;
        };
        let Some(sub) = words.get(start).filter(|w| helps.contains_key(**w)) else {
            continue;
        };
        let (flags, rest, name) = match words
            .get(start + 1)
            .and_then(|n| nested.get(&(*sub, (*n).to_owned())))
        {
            Some(flags) => (flags, start + 2, format!("{sub} {}", words[start + 1])),
            None => (&helps[*sub], start + 1, (*sub).to_owned()),
        };
        for w in &words[rest..] {
            if matches!(*w, "|" | "&&" | ";" | ">" | "2>" | "|&") {
                break;
            }
            let flag = w
                .trim_end_matches([',', '.', ';', ')'])
                .split('=')
                .next()
                .unwrap_or(w);
            if is_flag(flag) {
                checked += 1;
                if !flags.contains(flag) {
                    bad.push(format!("`{command}`: overcam {name} has no {flag}"));
                }
            }
        }
    }
    println!("{checked} flags checked");
    assert!(checked >= 20, "the README parse found only {checked} flags");
    assert!(
        bad.is_empty(),
        "README flags the CLI does not accept:\n{}",
        bad.join("\n")
    );
}
