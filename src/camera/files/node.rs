//! A format-neutral tree of a parsed YAML or JSON document, and the checked accessors every
//! format reader uses so that each error names the file, the field and the problem.
//!
//! Both YAML and JSON are parsed with serde-saphyr (JSON is YAML 1.2 flow syntax), because its
//! float parsing is Rust's correctly rounded `str::parse::<f64>`: serde_json without its
//! `float_roundtrip` feature may be one ulp off, which would break bit-exact round trips.

use super::super::CalibFileError;
use serde::de::{Deserialize, Deserializer, MapAccess, SeqAccess, Visitor};
use std::fmt;
use std::path::Path;

/// One node of a parsed document. Maps keep the file's key order.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Node {
    Null,
    Bool(bool),
    Int(i128),
    Float(f64),
    Str(String),
    Seq(Vec<Node>),
    Map(Vec<(String, Node)>),
}

impl Node {
    /// A short description for "found ..." messages.
    pub(crate) fn describe(&self) -> String {
        match self {
            Node::Null => "nothing (null)".to_string(),
            Node::Bool(b) => format!("the boolean {b}"),
            Node::Int(i) => format!("the integer {i}"),
            Node::Float(f) => format!("the number {f}"),
            Node::Str(s) => {
                let short: String = s.chars().take(40).collect();
                let more = if short.len() < s.len() { "..." } else { "" };
                format!("the string \"{short}{more}\"")
            }
            Node::Seq(v) if v.len() == 1 => "a list of 1 item".to_string(),
            Node::Seq(v) => format!("a list of {} items", v.len()),
            Node::Map(m) if m.len() == 1 => "a map of 1 field".to_string(),
            Node::Map(m) => format!("a map of {} fields", m.len()),
        }
    }

    /// The value under `key` when this is a map.
    pub(crate) fn get(&self, key: &str) -> Option<&Node> {
        match self {
            Node::Map(m) => m.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }

    /// The keys of a map (empty otherwise).
    pub(crate) fn keys(&self) -> Vec<&str> {
        match self {
            Node::Map(m) => m.iter().map(|(k, _)| k.as_str()).collect(),
            _ => Vec::new(),
        }
    }
}

impl<'de> Deserialize<'de> for Node {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(NodeVisitor)
    }
}

struct NodeVisitor;

impl<'de> Visitor<'de> for NodeVisitor {
    type Value = Node;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("any YAML or JSON value")
    }
    fn visit_bool<E>(self, v: bool) -> Result<Node, E> {
        Ok(Node::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> Result<Node, E> {
        Ok(Node::Int(v.into()))
    }
    fn visit_u64<E>(self, v: u64) -> Result<Node, E> {
        Ok(Node::Int(v.into()))
    }
    fn visit_i128<E>(self, v: i128) -> Result<Node, E> {
        Ok(Node::Int(v))
    }
    fn visit_u128<E>(self, v: u128) -> Result<Node, E> {
        // Beyond i128 only as a float: such a value is never a valid calibration entry.
        Ok(i128::try_from(v).map_or(Node::Float(v as f64), Node::Int))
    }
    fn visit_f64<E>(self, v: f64) -> Result<Node, E> {
        Ok(Node::Float(v))
    }
    fn visit_str<E>(self, v: &str) -> Result<Node, E> {
        Ok(Node::Str(v.to_string()))
    }
    fn visit_string<E>(self, v: String) -> Result<Node, E> {
        Ok(Node::Str(v))
    }
    fn visit_bytes<E>(self, v: &[u8]) -> Result<Node, E> {
        Ok(Node::Str(String::from_utf8_lossy(v).into_owned()))
    }
    fn visit_unit<E>(self) -> Result<Node, E> {
        Ok(Node::Null)
    }
    fn visit_none<E>(self) -> Result<Node, E> {
        Ok(Node::Null)
    }
    fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Node, D::Error> {
        Node::deserialize(d)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Node, A::Error> {
        let mut out = Vec::new();
        while let Some(v) = seq.next_element::<Node>()? {
            out.push(v);
        }
        Ok(Node::Seq(out))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Node, A::Error> {
        let mut out = Vec::new();
        while let Some(k) = map.next_key::<Node>()? {
            let v = map.next_value::<Node>()?;
            out.push((key_text(k), v));
        }
        Ok(Node::Map(out))
    }
}

/// Parses YAML (or JSON) text into a [`Node`] tree: the first of its documents (see
/// [`parse_documents`]), or null when it has none.
pub(crate) fn parse_tree(text: &str, path: &Path, what: &str) -> Result<Node, CalibFileError> {
    Ok(parse_documents(text, path, what)?
        .into_iter()
        .next()
        .unwrap_or(Node::Null))
}

/// Parses YAML (or JSON) text into the [`Node`] trees of its documents, empty ones (a lone
/// `---`, as `ros2 topic echo` ends every message with) left out. `.nan`/`.inf` become floats
/// so that the readers can name the field that holds them; OpenCV's `.Nan` spelling stays a
/// string and is recognised by [`Ctx::number`]. Errors name the line and column and never the
/// parser's own API (see [`parser_message`]).
pub(crate) fn parse_documents(
    text: &str,
    path: &Path,
    what: &str,
) -> Result<Vec<Node>, CalibFileError> {
    let docs = parse_yaml::<Node>(text, what).map_err(|message| CalibFileError::Parse {
        path: path.to_path_buf(),
        message,
    })?;
    // A document that is only `~` or `null` is empty too.
    Ok(docs.into_iter().filter(|d| *d != Node::Null).collect())
}

/// The documents of YAML (or JSON) text, each deserialized as `T`, with OpenCV's `%YAML:1.0`
/// header accepted. The error is a message for a user: "not valid {what} at line L column C:
/// ..." without the parser's API words (see [`parser_message`]).
fn parse_yaml<T: serde::de::DeserializeOwned>(text: &str, what: &str) -> Result<Vec<T>, String> {
    let options = serde_saphyr::options! {
        non_finite_float_policy: serde_saphyr::NonFiniteFloatPolicy::PassThrough,
        with_snippet: false,
    };
    // OpenCV's `%YAML:1.0` is not a valid YAML directive without a following `---`: blank
    // that line (keeping line numbers for error messages).
    let text = match text.trim_start().strip_prefix("%YAML:") {
        Some(rest) => {
            let skipped = text.len() - rest.len();
            let line_end = text[skipped..]
                .find('\n')
                .map_or(text.len(), |i| skipped + i);
            std::borrow::Cow::Owned(text[line_end..].to_string())
        }
        None => std::borrow::Cow::Borrowed(text),
    };
    serde_saphyr::from_multiple_with_options::<T>(&text, options).map_err(|e| {
        let location = e
            .location()
            .map(|l| format!(" at line {} column {}", l.line(), l.column()))
            .unwrap_or_default();
        format!("not valid {what}{location}: {}", parser_message(&e))
    })
}

/// One `key: value` of a YAML document's maps, nested maps flattened (see [`flat_fields`]).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Field {
    /// The key (a nested map's own name is not part of it).
    pub(crate) key: String,
    /// 1-based line of the value.
    pub(crate) line: u64,
    /// The value: a scalar or a list, never a map.
    pub(crate) value: Node,
}

/// A document as maps of located values, for [`flat_fields`].
enum Located {
    Value(Node),
    Map(Vec<(String, serde_saphyr::Spanned<Located>)>),
}

impl<'de> Deserialize<'de> for Located {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(LocatedVisitor)
    }
}

struct LocatedVisitor;

impl<'de> Visitor<'de> for LocatedVisitor {
    type Value = Located;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("any YAML value")
    }
    fn visit_bool<E>(self, v: bool) -> Result<Located, E> {
        Ok(Located::Value(Node::Bool(v)))
    }
    fn visit_i64<E>(self, v: i64) -> Result<Located, E> {
        Ok(Located::Value(Node::Int(v.into())))
    }
    fn visit_u64<E>(self, v: u64) -> Result<Located, E> {
        Ok(Located::Value(Node::Int(v.into())))
    }
    fn visit_i128<E>(self, v: i128) -> Result<Located, E> {
        Ok(Located::Value(Node::Int(v)))
    }
    fn visit_u128<E>(self, v: u128) -> Result<Located, E> {
        Ok(Located::Value(
            i128::try_from(v).map_or(Node::Float(v as f64), Node::Int),
        ))
    }
    fn visit_f64<E>(self, v: f64) -> Result<Located, E> {
        Ok(Located::Value(Node::Float(v)))
    }
    fn visit_str<E>(self, v: &str) -> Result<Located, E> {
        Ok(Located::Value(Node::Str(v.to_string())))
    }
    fn visit_string<E>(self, v: String) -> Result<Located, E> {
        Ok(Located::Value(Node::Str(v)))
    }
    fn visit_bytes<E>(self, v: &[u8]) -> Result<Located, E> {
        Ok(Located::Value(Node::Str(
            String::from_utf8_lossy(v).into_owned(),
        )))
    }
    fn visit_unit<E>(self) -> Result<Located, E> {
        Ok(Located::Value(Node::Null))
    }
    fn visit_none<E>(self) -> Result<Located, E> {
        Ok(Located::Value(Node::Null))
    }
    fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Located, D::Error> {
        Located::deserialize(d)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<Located, A::Error> {
        NodeVisitor.visit_seq(seq).map(Located::Value)
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Located, A::Error> {
        let mut out = Vec::new();
        while let Some(k) = map.next_key::<Node>()? {
            let v = map.next_value::<serde_saphyr::Spanned<Located>>()?;
            out.push((key_text(k), v));
        }
        Ok(Located::Map(out))
    }
}

/// A map key as text (YAML keys may be numbers or booleans).
fn key_text(k: Node) -> String {
    match k {
        Node::Str(s) => s,
        Node::Int(i) => i.to_string(),
        Node::Float(f) => f.to_string(),
        Node::Bool(b) => b.to_string(),
        Node::Null => "null".to_string(),
        other => other.describe(),
    }
}

/// The `key: value` fields of every document of YAML text, in file order, for the flat files
/// OpenCV writes (detector parameters, dictionaries): a nested map's fields are read as if
/// they stood at the top (its own name is dropped), an empty document (none, `~`) has no
/// fields. OpenCV's `%YAML:1.0` header is accepted.
///
/// # Errors
/// A message for a user (without the file name): not valid YAML (with the line and column),
/// or a document that is not a map of fields.
pub(crate) fn flat_fields(text: &str) -> Result<Vec<Field>, String> {
    fn flatten(map: Vec<(String, serde_saphyr::Spanned<Located>)>, out: &mut Vec<Field>) {
        for (key, value) in map {
            match value.value {
                Located::Map(inner) => flatten(inner, out),
                Located::Value(v) => out.push(Field {
                    key,
                    line: value.referenced.line(),
                    value: v,
                }),
            }
        }
    }
    let mut out = Vec::new();
    for (index, doc) in parse_yaml::<Located>(text, "YAML")?.into_iter().enumerate() {
        match doc {
            Located::Map(map) => flatten(map, &mut out),
            Located::Value(Node::Null) => {}
            Located::Value(other) => {
                let which = if index == 0 {
                    String::new()
                } else {
                    format!(" (document {})", index + 1)
                };
                return Err(format!(
                    "not `key: value` fields: the file{which} holds {}",
                    other.describe()
                ));
            }
        }
    }
    Ok(out)
}

/// Words that belong to a Rust programmer, not to someone whose file was refused: the YAML
/// parser's function, type and option names in its hints ("use from_str_multiple",
/// "use Option<String>", "set DuplicateKeyPolicy in Options") and Rust's number types.
const API_WORDS: [&str; 24] = [
    "from_str",
    "from_slice",
    "from_reader",
    "from_multiple",
    "Option<",
    "String",
    "Cow<",
    "&str",
    "Options",
    "Policy",
    "serde",
    "saphyr",
    "::",
    "deserialize",
    "struct",
    "u128",
    "i128",
    "u64",
    "i64",
    "u32",
    "i32",
    "f64",
    "f32",
    "usize",
];

/// The YAML parser's message for a user, without its location (the caller gives it): its own
/// words for the errors whose message is Rust debug output (`budget breached: Nodes { .. }`)
/// or names a Rust type (`invalid u128`), else the parser's first line with any clause that
/// names its API (see [`API_WORDS`]) left out.
pub(crate) fn parser_message(e: &serde_saphyr::Error) -> String {
    use serde_saphyr::Error as E;
    match e {
        E::AliasError { error, .. } | E::WithSnippet { error, .. } => parser_message(error),
        E::Budget { .. } => {
            "the document is larger or more deeply nested than the YAML reader allows".to_string()
        }
        E::AliasReplayCounterOverflow { .. }
        | E::AliasReplayLimitExceeded { .. }
        | E::AliasExpansionLimitExceeded { .. }
        | E::AliasReplayStackDepthExceeded { .. } => {
            "too many alias (*name) expansions".to_string()
        }
        E::DuplicateMappingKey { key: Some(key), .. } => {
            format!("the key `{key}` appears twice in one map")
        }
        E::DuplicateMappingKey { key: None, .. } => "a key appears twice in one map".to_string(),
        E::BinaryNotUtf8 { .. } => "a !!binary value that is not UTF-8 text".to_string(),
        E::InvalidScalar { ty, .. } => {
            let what = match ty.as_bytes().first() {
                Some(b'u' | b'i') => "integer",
                Some(b'f') => "number",
                Some(b'b') => "boolean",
                _ => "value",
            };
            format!("not a valid {what}")
        }
        _ => {
            let message = e.to_string();
            let line = message.lines().next().unwrap_or("").trim();
            without_api_words(without_location(line))
        }
    }
}

/// `message` without a trailing ` at line N, column M`.
fn without_location(message: &str) -> &str {
    match message.rfind(" at line ") {
        Some(i) if message[i + 9..].starts_with(|c: char| c.is_ascii_digit()) => &message[..i],
        _ => message,
    }
}

/// `message` without its clauses (split at `; `, `, ` and `. `) that contain an [`API_WORDS`]
/// word; "the YAML reader refused the document" when nothing is left.
pub(crate) fn without_api_words(message: &str) -> String {
    let mut kept = Vec::new();
    for sentence in message.split("; ").flat_map(|part| part.split(". ")) {
        let clauses: Vec<&str> = sentence.split(", ").collect();
        if let Some(bad) = clauses
            .iter()
            .position(|c| API_WORDS.iter().any(|w| c.contains(w)))
        {
            // The clauses before the first that names the API still read as a sentence.
            kept.extend(
                clauses[..bad]
                    .iter()
                    .map(|c| c.trim())
                    .filter(|c| !c.is_empty()),
            );
        } else {
            kept.push(sentence.trim());
        }
    }
    kept.retain(|c| !c.is_empty());
    if kept.is_empty() {
        "the YAML reader refused the document".to_string()
    } else {
        kept.join("; ")
    }
}

/// OpenCV's and YAML's spellings of NaN and infinity, which may arrive as strings.
pub(crate) fn is_non_finite_spelling(s: &str) -> bool {
    let t = s.trim();
    let t = t.strip_prefix(['-', '+']).unwrap_or(t);
    matches!(
        t.to_ascii_lowercase().as_str(),
        ".nan" | ".inf" | "nan" | "inf" | "infinity"
    )
}

/// A double-quoted string valid both as JSON and as YAML: `\\`, `"` and every character YAML
/// does not allow unescaped (controls, DEL, C1 controls, BOM, line separators) escaped.
pub(crate) fn quoted(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '\\' => out.push_str("\\\\"),
            '"' => out.push_str("\\\""),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if c.is_control() || matches!(c, '\u{feff}' | '\u{2028}' | '\u{2029}') => {
                out.push_str(&format!("\\u{:04x}", c as u32));
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Words that YAML readers (1.1 or 1.2) resolve to a boolean, null or special float when
/// unquoted, so a string with that text must be quoted.
pub(crate) fn is_yaml_keyword(s: &str) -> bool {
    matches!(
        s.to_ascii_lowercase().as_str(),
        "true" | "false" | "yes" | "no" | "on" | "off" | "y" | "n" | "null" | "~"
    ) || is_non_finite_spelling(s)
}

/// Edit distance with adjacent transpositions (optimal string alignment), for "did you
/// mean" suggestions: `widht` is one edit from `width`.
fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut d = vec![vec![0usize; b.len() + 1]; a.len() + 1];
    for (i, row) in d.iter_mut().enumerate() {
        row[0] = i;
    }
    for (j, cell) in d[0].iter_mut().enumerate() {
        *cell = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut v = (d[i - 1][j] + 1)
                .min(d[i][j - 1] + 1)
                .min(d[i - 1][j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                v = v.min(d[i - 2][j - 2] + 1);
            }
            d[i][j] = v;
        }
    }
    d[a.len()][b.len()]
}

/// The candidate closest to `name` when it is close enough to be a misspelling: at most a
/// third of the name's length in edits (at least 1, at most 3), case ignored.
pub(crate) fn closest<'a>(
    name: &str,
    candidates: impl IntoIterator<Item = &'a str>,
) -> Option<String> {
    let lower = name.to_ascii_lowercase();
    let limit = (name.chars().count() / 3).clamp(1, 3);
    candidates
        .into_iter()
        .filter(|c| *c != name)
        .map(|c| (edit_distance(&lower, &c.to_ascii_lowercase()), c))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c.to_string())
}

/// The reading context: the file's path, for every error.
#[derive(Clone, Copy)]
pub(crate) struct Ctx<'a> {
    pub(crate) path: &'a Path,
}

impl Ctx<'_> {
    pub(crate) fn err_type(&self, field: &str, expected: &str, found: &Node) -> CalibFileError {
        CalibFileError::WrongType {
            path: self.path.to_path_buf(),
            field: field.to_string(),
            expected: expected.to_string(),
            found: found.describe(),
        }
    }

    /// The value of a required field of `map`; a missing one is reported with the closest
    /// key of the map (ignoring keys in `known`, which are other fields of the format).
    pub(crate) fn required<'n>(
        &self,
        map: &'n Node,
        prefix: &str,
        field: &str,
        known: &[&str],
    ) -> Result<&'n Node, CalibFileError> {
        map.get(field).ok_or_else(|| {
            let keys = map.keys();
            let similar = closest(field, keys.into_iter().filter(|k| !known.contains(k)));
            CalibFileError::MissingField {
                path: self.path.to_path_buf(),
                field: format!("{prefix}{field}"),
                similar,
            }
        })
    }

    /// A finite number (an integer is converted exactly when it fits f64's 53 bits, else
    /// rounded to nearest, as `strtod` would).
    pub(crate) fn number(&self, node: &Node, field: &str) -> Result<f64, CalibFileError> {
        let not_finite = |text: String| CalibFileError::NotFinite {
            path: self.path.to_path_buf(),
            field: field.to_string(),
            text,
        };
        match node {
            Node::Int(i) => Ok(*i as f64),
            Node::Float(f) if f.is_finite() => Ok(*f),
            Node::Float(f) => Err(not_finite(f.to_string())),
            Node::Str(s) if is_non_finite_spelling(s) => Err(not_finite(s.clone())),
            other => Err(self.err_type(field, "a number", other)),
        }
    }

    /// A non-negative integer (a float with an integral value is accepted, e.g. `3.`).
    pub(crate) fn count(&self, node: &Node, field: &str) -> Result<u64, CalibFileError> {
        let bad = || self.err_type(field, "a non-negative integer", node);
        match node {
            Node::Int(i) => u64::try_from(*i).map_err(|_| bad()),
            Node::Float(f) if f.fract() == 0.0 && *f >= 0.0 && *f < 1.8e19 => Ok(*f as u64),
            _ => Err(bad()),
        }
    }

    /// A string (a number is given back as its text, since YAML resolves unquoted `123`).
    pub(crate) fn string(&self, node: &Node, field: &str) -> Result<String, CalibFileError> {
        match node {
            Node::Str(s) => Ok(s.clone()),
            Node::Int(i) => Ok(i.to_string()),
            Node::Float(f) => Ok(f.to_string()),
            Node::Bool(b) => Ok(b.to_string()),
            other => Err(self.err_type(field, "a string", other)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_finds_one_letter_typos_only() {
        let keys = ["image_width", "camera_matix", "flags"];
        assert_eq!(closest("camera_matrix", keys), Some("camera_matix".into()));
        assert_eq!(closest("distortion_coefficients", keys), None);
        assert_eq!(
            closest("camera_matrix", ["Camera_Matrix"]),
            Some("Camera_Matrix".into())
        );
    }

    #[test]
    fn parser_messages_never_name_the_parsers_api() {
        let deep = format!("{}1{}", "[".repeat(3000), "]".repeat(3000));
        let bomb = "a: &a [x, x, x, x, x, x, x, x, x, x]\n\
                    b: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a, *a]\n\
                    c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b, *b]\n\
                    d: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c, *c]\n\
                    e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d, *d]\n\
                    f: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e, *e]\n\
                    g: &g [*f, *f, *f, *f, *f, *f, *f, *f, *f, *f]\n";
        let inputs = [
            "a: [1, 2\n",
            "a: 1\n a: 2\n",
            "a: 1\na: 2\n",
            "a: *nothing\n",
            "a: !!binary gIA=\n",
            "a: !!int x\n",
            "key: \"unterminated\n",
            "- a\nb: c\n",
            "a: |\nb\n",
            "{a: 1}}\n",
            "a: @x\n",
            "\t- a\n",
            &deep,
            bomb,
        ];
        let mut refused = 0;
        for text in inputs {
            let Err(e) = parse_documents(text, Path::new("t.yml"), "YAML") else {
                continue;
            };
            refused += 1;
            let message = e.to_string();
            assert!(!message.contains('\n'), "{text:?}: {message}");
            for word in API_WORDS.iter().chain(&["If you", "budget", "{"]) {
                assert!(!message.contains(word), "{text:?}: {message}");
            }
        }
        assert!(refused >= 10, "only {refused} inputs refused");
        // The clause filter: the message is kept, the hint dropped.
        assert_eq!(
            without_api_words("multiple YAML documents detected; use from_str_multiple"),
            "multiple YAML documents detected"
        );
        assert_eq!(
            without_api_words("cannot deserialize null into string; use Option<String>"),
            "the YAML reader refused the document"
        );
    }

    #[test]
    fn documents_are_split_and_empty_ones_dropped() {
        let docs =
            parse_documents("---\na: 1\n---\n---\nb: 2\n---\n", Path::new("t"), "YAML").unwrap();
        assert_eq!(docs.len(), 2);
        assert_eq!(docs[1].get("b"), Some(&Node::Int(2)));
        assert!(parse_documents("---\n", Path::new("t"), "YAML")
            .unwrap()
            .is_empty());
    }

    #[test]
    fn tree_keeps_key_order_ints_and_floats() {
        let t = parse_tree("b: 1\na: 2.\nc: [1, .5, x]\n", Path::new("t.yml"), "YAML").unwrap();
        assert_eq!(t.keys(), vec!["b", "a", "c"]);
        assert_eq!(t.get("b"), Some(&Node::Int(1)));
        assert_eq!(t.get("a"), Some(&Node::Float(2.0)));
        assert_eq!(
            t.get("c"),
            Some(&Node::Seq(vec![
                Node::Int(1),
                Node::Float(0.5),
                Node::Str("x".into())
            ]))
        );
    }
}
