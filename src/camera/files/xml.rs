//! OpenCV FileStorage XML (read only), as `cv2.FileStorage("x.xml", WRITE)` writes it:
//!
//! ```xml
//! <?xml version="1.0"?>
//! <opencv_storage>
//! <image_width>640</image_width>
//! <camera_matrix type_id="opencv-matrix">
//!   <rows>3</rows><cols>3</cols><dt>d</dt>
//!   <data>800.5 0. 319.5 0. 801.25 239.5 0. 0. 1.</data></camera_matrix>
//! </opencv_storage>
//! ```
//! The document becomes the same tree the YAML reader builds (an element with child elements
//! is a map, or a list when the children are all `<_>`; text is one scalar, or a list when it
//! has several space-separated tokens, and `data` is always a list), so every check and error
//! message is the YAML reader's. Only the XML OpenCV writes is handled: elements, attributes,
//! comments, the `<?xml ?>` declaration and the five predefined entities plus `&#N;`.

use super::node::{Ctx, Node};
use super::Calibration;
use crate::camera::CalibFileError;

/// Deepest element nesting accepted (OpenCV's calibrations use 3).
const MAX_DEPTH: usize = 64;

pub(crate) fn parse(text: &str, ctx: Ctx<'_>) -> Result<Calibration, CalibFileError> {
    let tree = parse_tree(text, ctx)?;
    super::opencv::parse_tree_opencv(&tree, ctx)
}

struct Parser<'a> {
    text: &'a str,
    pos: usize,
    ctx: Ctx<'a>,
}

impl<'a> Parser<'a> {
    fn error(&self, what: &str) -> CalibFileError {
        let line = self.text[..self.pos.min(self.text.len())]
            .matches('\n')
            .count()
            + 1;
        CalibFileError::Parse {
            path: self.ctx.path.to_path_buf(),
            message: format!("not valid OpenCV FileStorage XML at line {line}: {what}"),
        }
    }

    fn rest(&self) -> &'a str {
        &self.text[self.pos..]
    }

    fn skip_ws(&mut self) {
        let rest = self.rest();
        self.pos += rest.len() - rest.trim_start().len();
    }

    /// Skips `<?...?>`, `<!--...-->` and `<!...>` items and whitespace.
    fn skip_misc(&mut self) -> Result<(), CalibFileError> {
        loop {
            self.skip_ws();
            let (open, close) = if self.rest().starts_with("<?") {
                ("<?", "?>")
            } else if self.rest().starts_with("<!--") {
                ("<!--", "-->")
            } else if self.rest().starts_with("<!") {
                ("<!", ">")
            } else {
                return Ok(());
            };
            match self.rest()[open.len()..].find(close) {
                Some(i) => self.pos += open.len() + i + close.len(),
                None => return Err(self.error(&format!("`{open}` without `{close}`"))),
            }
        }
    }

    fn name(&mut self) -> Result<&'a str, CalibFileError> {
        let rest = self.rest();
        let len = rest
            .find(|c: char| c.is_whitespace() || matches!(c, '>' | '/' | '='))
            .unwrap_or(rest.len());
        if len == 0 {
            return Err(self.error("expected an element name"));
        }
        self.pos += len;
        Ok(&rest[..len])
    }

    /// Parses `<name attrs>content</name>` at the current position (just before `<`).
    fn element(&mut self, depth: usize) -> Result<(String, Node), CalibFileError> {
        if depth > MAX_DEPTH {
            return Err(self.error(&format!("elements nested deeper than {MAX_DEPTH}")));
        }
        if !self.rest().starts_with('<') {
            return Err(self.error("expected `<`"));
        }
        self.pos += 1;
        let name = self.name()?.to_string();
        let tag_end = self
            .rest()
            .find('>')
            .ok_or_else(|| self.error(&format!("unterminated tag <{name}")))?;
        let empty = self.rest()[..tag_end].trim_end().ends_with('/');
        self.pos += tag_end + 1;
        if empty {
            return Ok((name, Node::Null));
        }
        let mut children: Vec<(String, Node)> = Vec::new();
        let mut text = String::new();
        loop {
            if self.rest().starts_with("<!--") {
                self.skip_misc()?;
                continue;
            }
            if let Some(after) = self.rest().strip_prefix("</") {
                let close = after
                    .find('>')
                    .ok_or_else(|| self.error(&format!("unterminated </{name}")))?;
                if after[..close].trim() != name {
                    return Err(
                        self.error(&format!("<{name}> closed by </{}>", after[..close].trim()))
                    );
                }
                self.pos += 2 + close + 1;
                break;
            }
            if self.rest().starts_with('<') {
                children.push(self.element(depth + 1)?);
                continue;
            }
            let len = self.rest().find('<').unwrap_or(self.rest().len());
            if len == 0 {
                return Err(self.error(&format!("<{name}> is not closed")));
            }
            text.push_str(&self.rest()[..len]);
            self.pos += len;
        }
        let node = if !children.is_empty() {
            if children.iter().all(|(k, _)| k == "_") {
                Node::Seq(children.into_iter().map(|(_, v)| v).collect())
            } else {
                Node::Map(children)
            }
        } else {
            let tokens = tokens(&text).map_err(|e| self.error(&format!("in <{name}>: {e}")))?;
            if name == "data" || tokens.len() > 1 {
                Node::Seq(tokens)
            } else {
                tokens.into_iter().next().unwrap_or(Node::Null)
            }
        };
        Ok((name, node))
    }
}

/// Replaces the predefined XML entities and numeric character references.
fn unescape(s: &str) -> Result<String, String> {
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    while let Some(i) = rest.find('&') {
        out.push_str(&rest[..i]);
        let end = rest[i..]
            .find(';')
            .ok_or_else(|| format!("`&` without `;` in \"{s}\""))?;
        let entity = &rest[i + 1..i + end];
        let c = match entity {
            "lt" => Some('<'),
            "gt" => Some('>'),
            "amp" => Some('&'),
            "quot" => Some('"'),
            "apos" => Some('\''),
            _ => entity
                .strip_prefix("#x")
                .map(|h| u32::from_str_radix(h, 16).ok())
                .or_else(|| entity.strip_prefix('#').map(|d| d.parse::<u32>().ok()))
                .flatten()
                .and_then(char::from_u32),
        };
        out.push(c.ok_or_else(|| format!("unknown entity &{entity};"))?);
        rest = &rest[i + end + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

/// Splits element text into OpenCV's tokens: `"quoted strings"` and space-separated words,
/// each resolved as an integer, a number or a string.
fn tokens(text: &str) -> Result<Vec<Node>, String> {
    // Tokenize first: OpenCV writes a `"` inside a string as `&quot;`, so raw quotes only
    // delimit strings.
    let mut out = Vec::new();
    let mut rest = text.trim_start();
    while !rest.is_empty() {
        if let Some(q) = rest.strip_prefix('"') {
            let mut value = String::new();
            let mut chars = q.char_indices();
            let mut end = None;
            while let Some((i, c)) = chars.next() {
                match c {
                    '"' => {
                        end = Some(i + 1);
                        break;
                    }
                    '\\' => match chars.next().map(|(_, n)| n) {
                        Some('n') => value.push('\n'),
                        Some('t') => value.push('\t'),
                        Some('r') => value.push('\r'),
                        Some(n) => value.push(n),
                        None => {}
                    },
                    c => value.push(c),
                }
            }
            let end = end.ok_or_else(|| "a quoted string is not closed".to_string())?;
            out.push(Node::Str(unescape(&value)?));
            rest = q[end..].trim_start();
        } else {
            let len = rest.find(char::is_whitespace).unwrap_or(rest.len());
            let word = unescape(&rest[..len])?;
            out.push(if let Ok(i) = word.parse::<i128>() {
                Node::Int(i)
            } else if let Ok(f) = word.parse::<f64>() {
                Node::Float(f)
            } else {
                Node::Str(word)
            });
            rest = rest[len..].trim_start();
        }
    }
    Ok(out)
}

/// The `<opencv_storage>` document as a map of its top-level elements.
pub(crate) fn parse_tree(text: &str, ctx: Ctx<'_>) -> Result<Node, CalibFileError> {
    let mut p = Parser { text, pos: 0, ctx };
    p.skip_misc()?;
    let (root, node) = p.element(0)?;
    p.skip_misc()?;
    if !p.rest().is_empty() {
        return Err(p.error("text after the root element"));
    }
    if root != "opencv_storage" {
        return Err(CalibFileError::NotCalibration {
            path: ctx.path.to_path_buf(),
            reason: format!("the XML root element is <{root}>, not OpenCV's <opencv_storage>"),
        });
    }
    Ok(match node {
        Node::Null => Node::Map(Vec::new()),
        Node::Map(m) => Node::Map(m),
        other => {
            return Err(CalibFileError::NotCalibration {
                path: ctx.path.to_path_buf(),
                reason: format!("<opencv_storage> holds {}, not fields", other.describe()),
            })
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// cv2.FileStorage 4.14's XML output (with an escaped string and a sequence).
    const XML: &str = r#"<?xml version="1.0"?>
<opencv_storage>
<calibration_time>"Wed 08 Dec &lt;2021&gt; &amp; &quot;x&quot;"</calibration_time>
<image_width>640</image_width>
<image_height>480</image_height>
<camera_matrix type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    800.5 0. 319.5 0. 801.25 239.5 0. 0. 1.</data></camera_matrix>
<distortion_coefficients type_id="opencv-matrix">
  <rows>1</rows>
  <cols>5</cols>
  <dt>d</dt>
  <data>
    0.10000000000000001 -0.20000000000000001 1.0000000000000001e-05 0.
    .5</data></distortion_coefficients>
<avg_reprojection_error>0.40999999999999998</avg_reprojection_error>
<seq>
  1 "a b"</seq>
</opencv_storage>
"#;

    #[test]
    fn opencv_xml_reads() {
        let ctx = Ctx {
            path: Path::new("c.xml"),
        };
        let tree = parse_tree(XML, ctx).unwrap();
        assert_eq!(
            tree.get("calibration_time"),
            Some(&Node::Str("Wed 08 Dec <2021> & \"x\"".into()))
        );
        assert_eq!(
            tree.get("seq"),
            Some(&Node::Seq(vec![Node::Int(1), Node::Str("a b".into())]))
        );
        let cal = parse(XML, ctx).unwrap();
        assert_eq!(cal.model.intrinsics.fy, 801.25);
        assert_eq!(cal.model.distortion.coeffs()[2], 1e-5);
        assert_eq!(cal.rms_px, Some(0.41));
    }

    #[test]
    fn broken_xml_names_the_line() {
        let ctx = Ctx {
            path: Path::new("c.xml"),
        };
        let bad = XML.replace("</cols>\n  <dt>d</dt>", "</rows>\n  <dt>d</dt>");
        let msg = parse(&bad, ctx).unwrap_err().to_string();
        assert!(msg.contains("c.xml") && msg.contains("line 8"), "{msg}");
        let msg = parse("<foo></foo>", ctx).unwrap_err().to_string();
        assert!(msg.contains("<opencv_storage>"), "{msg}");
        let msg = parse("<opencv_storage><a>1</a>", ctx)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("not closed") || msg.contains("expected"),
            "{msg}"
        );
    }
}
