//! Maps key paths (`joint[1].controller.r_weight`) to source spans of a TOML document.

use toml::de::{DeTable, DeValue};

/// 1-based (line, column) of a byte offset.
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map(|i| offset - i).unwrap_or(offset + 1);
    (line, col)
}

/// One segment of a key path: a table key or an array index.
#[derive(Debug, PartialEq)]
enum Segment<'a> {
    Key(&'a str),
    Index(usize),
}

fn segments(path: &str) -> Vec<Segment<'_>> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let (name, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if !name.is_empty() {
            out.push(Segment::Key(name));
        }
        while let Some(end) = rest.find(']') {
            if let Ok(i) = rest[1..end].parse() {
                out.push(Segment::Index(i));
            }
            rest = &rest[end + 1..];
        }
    }
    out
}

/// The span of the deepest part of `path` present in `text` (the value of the key if it is
/// there, else the closest enclosing table or array element).
pub fn span_of_key(text: &str, path: &str) -> Option<std::ops::Range<usize>> {
    let doc = DeTable::parse(text).ok()?;
    let mut span = None;
    let mut table: Option<&DeTable<'_>> = Some(doc.get_ref());
    let mut value: Option<&DeValue<'_>> = None;
    for seg in segments(path) {
        match seg {
            Segment::Key(k) => {
                let t = match (table, value) {
                    (Some(t), None) => t,
                    (_, Some(DeValue::Table(t))) => t,
                    _ => break,
                };
                let Some((key, v)) = t.get_key_value(k) else { break };
                // Point at the key for scalars (more readable), at the header for tables.
                span = Some(if matches!(v.get_ref(), DeValue::Table(_) | DeValue::Array(_)) { key.span() } else { v.span() });
                value = Some(v.get_ref());
                table = None;
            }
            Segment::Index(i) => {
                let Some(DeValue::Array(a)) = value else { break };
                let Some(el) = a.get(i) else { break };
                span = Some(el.span());
                value = Some(el.get_ref());
            }
        }
    }
    span
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &str = "name = \"x\"\n[run]\nduration_s = 5.0\n[[joint]]\nmodule = \"a\"\n[[joint]]\nmodule = \"b\"\n[joint.controller]\nr_weight = -1.0\n";

    #[test]
    fn finds_nested_keys_in_arrays_of_tables() {
        let span = span_of_key(DOC, "joint[1].controller.r_weight").unwrap();
        assert_eq!(&DOC[span.clone()], "-1.0");
        assert_eq!(line_column(DOC, span.start), (9, 12));
        let span = span_of_key(DOC, "run.duration_s").unwrap();
        assert_eq!(line_column(DOC, span.start).0, 3);
    }

    #[test]
    fn falls_back_to_the_enclosing_element() {
        let span = span_of_key(DOC, "joint[1].controller.q_weight").unwrap();
        assert_eq!(line_column(DOC, span.start).0, 8, "the [joint.controller] header");
        let span = span_of_key(DOC, "joint[0].reference").unwrap();
        assert_eq!(line_column(DOC, span.start).0, 4);
    }
}
