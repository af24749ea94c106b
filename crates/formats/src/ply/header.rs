use crate::{FormatError, Limits, Problem};

/// How the body is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

/// A PLY scalar type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScalarType {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl ScalarType {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => ScalarType::I8,
            "uchar" | "uint8" => ScalarType::U8,
            "short" | "int16" => ScalarType::I16,
            "ushort" | "uint16" => ScalarType::U16,
            "int" | "int32" => ScalarType::I32,
            "uint" | "uint32" => ScalarType::U32,
            "float" | "float32" => ScalarType::F32,
            "double" | "float64" => ScalarType::F64,
            _ => return None,
        })
    }

    pub fn size(self) -> usize {
        match self {
            ScalarType::I8 | ScalarType::U8 => 1,
            ScalarType::I16 | ScalarType::U16 => 2,
            ScalarType::I32 | ScalarType::U32 | ScalarType::F32 => 4,
            ScalarType::F64 => 8,
        }
    }
}

/// A property of an element: a scalar, or a list with a count type and an item type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Property {
    pub name: String,
    pub kind: PropertyKind,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PropertyKind {
    Scalar(ScalarType),
    List { count: ScalarType, item: ScalarType },
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Element {
    pub name: String,
    pub count: u64,
    pub properties: Vec<Property>,
}

impl Element {
    /// Bytes per item when no property is a list (binary only).
    pub fn fixed_stride(&self) -> Option<usize> {
        self.properties
            .iter()
            .map(|p| match p.kind {
                PropertyKind::Scalar(t) => Some(t.size()),
                PropertyKind::List { .. } => None,
            })
            .sum()
    }

    /// The fewest bytes one item can take, used to check a declared count against the body.
    pub fn min_item_bytes(&self, encoding: Encoding) -> usize {
        match encoding {
            // Each value needs at least one digit and one separator.
            Encoding::Ascii => 2 * self.properties.len().max(1),
            _ => self
                .properties
                .iter()
                .map(|p| match p.kind {
                    PropertyKind::Scalar(t) => t.size(),
                    PropertyKind::List { count, .. } => count.size(),
                })
                .sum::<usize>()
                .max(1),
        }
    }

    pub fn property(&self, name: &str) -> Option<usize> {
        self.properties.iter().position(|p| p.name == name)
    }
}

/// A parsed header and where the body starts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    pub encoding: Encoding,
    pub elements: Vec<Element>,
    pub comments: Vec<String>,
    /// Byte offset of the first body byte.
    pub body_offset: usize,
}

impl Header {
    pub fn element(&self, name: &str) -> Option<&Element> {
        self.elements.iter().find(|e| e.name == name)
    }
}

/// Parses the header at the start of `bytes`; `bytes` may be only a prefix of the file.
pub fn parse_header(bytes: &[u8], limits: &Limits) -> Result<Header, FormatError> {
    let window = &bytes[..bytes.len().min(limits.max_header_bytes)];
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut comments = Vec::new();
    let mut offset = 0;
    let mut line_no = 0;
    let bad =
        |line_no: usize, message: String| FormatError::invalid(Problem::new(message).at(format!("line {line_no}")));
    loop {
        let Some(len) = window[offset..].iter().position(|&b| b == b'\n') else {
            return Err(if bytes.len() > limits.max_header_bytes {
                FormatError::TooLarge(Problem::new(format!(
                    "PLY header has no end_header within {} bytes",
                    limits.max_header_bytes
                )))
            } else {
                bad(line_no + 1, "PLY header ends before end_header (truncated file?)".into())
            });
        };
        let raw = &window[offset..offset + len];
        offset += len + 1;
        line_no += 1;
        let line = std::str::from_utf8(raw)
            .map_err(|_| bad(line_no, "PLY header line is not text".into()))?
            .trim_end_matches('\r');
        let mut words = line.split_ascii_whitespace();
        let keyword = words.next().unwrap_or("");
        if line_no == 1 {
            if line != "ply" {
                return Err(bad(1, format!("expected `ply` as the first line, found {line:?}")));
            }
            continue;
        }
        match keyword {
            "format" => {
                encoding = Some(match words.next() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::BinaryLittleEndian,
                    Some("binary_big_endian") => Encoding::BinaryBigEndian,
                    other => return Err(bad(line_no, format!("unknown PLY format {other:?}"))),
                });
            }
            "comment" | "obj_info" => comments.push(line[keyword.len()..].trim().to_string()),
            "element" => {
                let (Some(name), Some(count)) = (words.next(), words.next()) else {
                    return Err(bad(line_no, format!("expected `element NAME COUNT`, found {line:?}")));
                };
                let count: u64 =
                    count.parse().map_err(|_| bad(line_no, format!("element count {count:?} is not a number")))?;
                elements.push(Element { name: name.to_string(), count, properties: Vec::new() });
            }
            "property" => {
                let Some(element) = elements.last_mut() else {
                    return Err(bad(line_no, "property before any element".into()));
                };
                let parts: Vec<&str> = words.collect();
                let ty = |name: &str| {
                    ScalarType::parse(name).ok_or_else(|| bad(line_no, format!("unknown PLY type {name:?}")))
                };
                let property = match parts.as_slice() {
                    ["list", count, item, name] => Property {
                        name: name.to_string(),
                        kind: PropertyKind::List { count: ty(count)?, item: ty(item)? },
                    },
                    [t, name] => Property { name: name.to_string(), kind: PropertyKind::Scalar(ty(t)?) },
                    _ => {
                        return Err(bad(line_no, format!("expected `property TYPE NAME`, found {line:?}")));
                    }
                };
                element.properties.push(property);
            }
            "end_header" => break,
            "" => {}
            other => {
                return Err(bad(line_no, format!("unknown PLY header keyword {other:?}")));
            }
        }
    }
    let encoding = encoding.ok_or_else(|| bad(line_no, "PLY header has no `format` line".into()))?;
    Ok(Header { encoding, elements, comments, body_offset: offset })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_with_obj_info_and_lists() {
        let text = b"ply\r\nformat binary_little_endian 1.0\nobj_info num_cols 512\nelement vertex 3\nproperty float x\nproperty double y\nproperty float z\nelement range_grid 4\nproperty list uchar int vertex_indices\nend_header\n";
        let h = parse_header(text, &Limits::default()).expect("valid");
        assert_eq!(h.encoding, Encoding::BinaryLittleEndian);
        assert_eq!(h.elements.len(), 2);
        assert_eq!(h.elements[0].fixed_stride(), Some(16));
        assert_eq!(h.elements[1].fixed_stride(), None);
        assert_eq!(h.body_offset, text.len());
    }

    #[test]
    fn errors_name_the_line() {
        let err = parse_header(b"ply\nformat ascii 1.0\nelement vertex many\nend_header\n", &Limits::default())
            .expect_err("must be refused");
        assert!(err.to_string().contains("line 3") && err.to_string().contains("many"), "{err}");
        let err = parse_header(b"ply\nformat ascii 1.0\nproperty float x\n", &Limits::default())
            .expect_err("must be refused");
        assert!(err.to_string().contains("before any element"), "{err}");
        let err = parse_header(b"ply\nformat ascii 1.0\nelement vertex 1\n", &Limits::default())
            .expect_err("must be refused");
        assert!(err.to_string().contains("truncated"), "{err}");
    }

    #[test]
    fn endless_header_is_refused_at_the_cap() {
        let mut text = b"ply\nformat ascii 1.0\n".to_vec();
        while text.len() < 100_000 {
            text.extend_from_slice(b"comment padding padding padding\n");
        }
        let limits = Limits { max_header_bytes: 4096, ..Limits::default() };
        assert!(matches!(parse_header(&text, &limits), Err(FormatError::TooLarge(_))));
    }
}
