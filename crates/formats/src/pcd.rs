//! PCD (the Point Cloud Library's format, v0.7): ascii, binary and binary_compressed (LZF,
//! fields stored column by column), any field order, `rgb`/`rgba` packed colour, intensity,
//! normals, ring and time; `VIEWPOINT` is applied, as E57 scan poses are, so the points come out
//! in the file's frame.
//!
//! Written by hand: `pcd-rs` was not checked on this machine (`shared/design/crates.md`), and a
//! reader that decodes straight into our columns, checks the declared sizes against the bytes
//! first and names the line or byte of every problem is about as long as the glue to adapt it.

use crate::{FormatError, Limits, Problem};
use scanforge_geom::{PointCloud, Pose};

#[derive(Debug, Clone)]
struct Field {
    name: String,
    size: usize,
    kind: u8,
    count: usize,
}

fn bad(message: impl Into<String>) -> FormatError {
    FormatError::invalid(Problem::new(message))
}

pub fn read_pcd(bytes: &[u8], limits: &Limits) -> Result<(PointCloud, usize), FormatError> {
    let mut fields: Vec<Field> = Vec::new();
    let (mut points, mut data, mut viewpoint) = (None, None, None);
    let mut offset = 0;
    let mut line_no = 0;
    while data.is_none() {
        let rest = &bytes[offset..];
        let end = rest
            .iter()
            .position(|&b| b == b'\n')
            .ok_or_else(|| bad("PCD header ends before its DATA line (truncated file?)"))?;
        if offset + end > limits.max_header_bytes {
            return Err(FormatError::TooLarge(Problem::new(format!(
                "PCD header longer than {} bytes",
                limits.max_header_bytes
            ))));
        }
        let line = std::str::from_utf8(&rest[..end])
            .map_err(|_| bad(format!("PCD header line {} is not text", line_no + 1)))?
            .trim();
        offset += end + 1;
        line_no += 1;
        let at = |m: String| FormatError::invalid(Problem::new(m).at(format!("line {line_no}")));
        let mut words = line.split_whitespace();
        let Some(key) = words.next() else { continue };
        let values: Vec<&str> = words.collect();
        let numbers = |what: &str| -> Result<Vec<usize>, FormatError> {
            values
                .iter()
                .map(|v| v.parse::<usize>().map_err(|_| at(format!("{what} value {v:?} is not a whole number"))))
                .collect()
        };
        match key.to_ascii_uppercase().as_str() {
            k if k.starts_with('#') => {}
            "VERSION" | "WIDTH" | "HEIGHT" => {}
            "FIELDS" => {
                fields = values.iter().map(|n| Field { name: n.to_string(), size: 4, kind: b'F', count: 1 }).collect()
            }
            "SIZE" => {
                for (f, s) in fields.iter_mut().zip(numbers("SIZE")?) {
                    f.size = s;
                }
            }
            "TYPE" => {
                for (f, t) in fields.iter_mut().zip(&values) {
                    f.kind = t.bytes().next().unwrap_or(b'F').to_ascii_uppercase();
                }
            }
            "COUNT" => {
                for (f, c) in fields.iter_mut().zip(numbers("COUNT")?) {
                    f.count = c;
                }
            }
            "VIEWPOINT" => {
                let v: Result<Vec<f64>, _> = values.iter().map(|v| v.parse::<f64>()).collect();
                let v = v.map_err(|_| at("VIEWPOINT needs 7 numbers: tx ty tz qw qx qy qz".into()))?;
                if v.len() != 7 {
                    return Err(at(format!("VIEWPOINT has {} numbers; expected 7 (tx ty tz qw qx qy qz)", v.len())));
                }
                viewpoint = Some(
                    Pose::from_translation_wxyz([v[0], v[1], v[2]], [v[3], v[4], v[5], v[6]])
                        .map_err(|e| at(format!("VIEWPOINT: {e}")))?,
                );
            }
            "POINTS" => {
                points = Some(numbers("POINTS")?.first().copied().ok_or_else(|| at("POINTS needs a count".into()))?)
            }
            "DATA" => data = Some(values.first().map(|v| v.to_ascii_lowercase()).unwrap_or_default()),
            other => return Err(at(format!("unknown PCD header keyword {other:?}"))),
        }
    }
    let n = points.ok_or_else(|| bad("PCD header has no POINTS line"))?;
    if n as u64 > limits.max_points_per_cloud {
        return Err(FormatError::TooLarge(Problem::new(format!(
            "header declares {n} points; the limit is {}",
            limits.max_points_per_cloud
        ))));
    }
    for f in &fields {
        if !matches!((f.kind, f.size), (b'F', 4 | 8) | (b'I' | b'U', 1 | 2 | 4 | 8)) || f.count == 0 {
            return Err(bad(format!(
                "field {} has TYPE {} SIZE {} COUNT {}, which PCD does not define",
                f.name, f.kind as char, f.size, f.count
            )));
        }
    }
    let find = |name: &str| fields.iter().position(|f| f.name == name);
    let (Some(x), Some(y), Some(z)) = (find("x"), find("y"), find("z")) else {
        return Err(bad("PCD FIELDS lack one of x, y, z"));
    };
    let stride: usize = fields.iter().map(|f| f.size * f.count).sum();
    let body = &bytes[offset..];
    // Decode into one f64 per field (first element of each field), point by point.
    let values: Vec<Vec<f64>> = match data.as_deref() {
        Some("ascii") => ascii(body, &fields, n, line_no)?,
        Some("binary") => {
            if (body.len() as u128) < n as u128 * stride as u128 {
                return Err(bad(format!(
                    "header declares {n} points of {stride} bytes, but only {} bytes follow (truncated file?)",
                    body.len()
                )));
            }
            (0..n).map(|i| row(&body[i * stride..], &fields)).collect()
        }
        Some("binary_compressed") => compressed(body, &fields, n, stride)?,
        other => return Err(bad(format!("DATA {other:?}; expected ascii, binary or binary_compressed"))),
    };
    let mut cloud = PointCloud::default();
    let mut keep = Vec::with_capacity(n);
    for (i, v) in values.iter().enumerate() {
        if v[x].is_finite() && v[y].is_finite() && v[z].is_finite() {
            keep.push(i);
        }
    }
    let dropped = n - keep.len();
    cloud.positions = keep.iter().map(|&i| [values[i][x], values[i][y], values[i][z]]).collect();
    let col = |j: usize| -> Vec<f64> { keep.iter().map(|&i| values[i][j]).collect() };
    if let Some(j) = find("rgb").or_else(|| find("rgba")) {
        let packed = |v: f64, f: &Field| if f.kind == b'F' { (v as f32).to_bits() } else { v as u32 };
        cloud.colors = Some(
            col(j)
                .into_iter()
                .map(|v| packed(v, &fields[j]))
                .map(|p| [(p >> 16) as u8, (p >> 8) as u8, p as u8])
                .collect(),
        );
    }
    if let Some(j) = find("intensity") {
        cloud.intensity = Some(col(j).into_iter().map(|v| v as f32).collect());
    }
    if let (Some(a), Some(b), Some(c)) = (find("normal_x"), find("normal_y"), find("normal_z")) {
        let (a, b, c) = (col(a), col(b), col(c));
        cloud.normals = Some((0..keep.len()).map(|i| [a[i] as f32, b[i] as f32, c[i] as f32]).collect());
    }
    if let Some(j) = find("ring") {
        cloud.ring = Some(col(j).into_iter().map(|v| v as u16).collect());
    }
    if let Some(j) = find("time").or_else(|| find("timestamp")) {
        cloud.time = Some(col(j));
    }
    if let Some(pose) = viewpoint.filter(|p| *p != Pose::identity()) {
        cloud = cloud.transformed(&pose);
    }
    Ok((cloud, dropped))
}

fn scalar(b: &[u8], f: &Field) -> f64 {
    let a = |n: usize| -> [u8; 8] {
        let mut out = [0u8; 8];
        out[..n].copy_from_slice(&b[..n]);
        out
    };
    match (f.kind, f.size) {
        (b'F', 4) => f32::from_le_bytes(a(4)[..4].try_into().unwrap_or([0; 4])) as f64,
        (b'F', _) => f64::from_le_bytes(a(8)),
        (b'U', 1) => b[0] as f64,
        (b'I', 1) => b[0] as i8 as f64,
        (b'U', 2) => u16::from_le_bytes([b[0], b[1]]) as f64,
        (b'I', 2) => i16::from_le_bytes([b[0], b[1]]) as f64,
        (b'U', 4) => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        (b'I', 4) => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        (b'U', _) => u64::from_le_bytes(a(8)) as f64,
        _ => i64::from_le_bytes(a(8)) as f64,
    }
}

/// One point of a row-major record: the first element of each field.
fn row(record: &[u8], fields: &[Field]) -> Vec<f64> {
    let mut at = 0;
    fields
        .iter()
        .map(|f| {
            let v = scalar(&record[at..], f);
            at += f.size * f.count;
            v
        })
        .collect()
}

fn ascii(body: &[u8], fields: &[Field], n: usize, header_lines: usize) -> Result<Vec<Vec<f64>>, FormatError> {
    let text = std::str::from_utf8(body)
        .map_err(|e| bad(format!("PCD ascii body is not text at byte {}", e.valid_up_to())))?;
    let mut out = Vec::with_capacity(n.min(text.len() / 4 + 1));
    for (k, line) in text.lines().filter(|l| !l.trim().is_empty()).enumerate().take(n) {
        let tokens: Vec<&str> = line.split_whitespace().collect();
        let mut at = 0;
        let mut point = Vec::with_capacity(fields.len());
        for f in fields {
            let token = tokens.get(at).ok_or_else(|| {
                FormatError::invalid(
                    Problem::new(format!("point {k} lacks its {}", f.name))
                        .at(format!("line {}", header_lines + k + 1)),
                )
            })?;
            let v = token.parse::<f64>().map_err(|_| {
                FormatError::invalid(
                    Problem::new(format!("{} of point {k} is {token:?}, expected a number", f.name))
                        .at(format!("line {}", header_lines + k + 1)),
                )
            })?;
            // Packed colours are written as the integer of the float's bits, or as a float.
            point.push(
                if (f.name == "rgb" || f.name == "rgba") && f.kind == b'F' && v.fract() == 0.0 && v > 16_777_216.0 {
                    f32::from_bits(v as u32) as f64
                } else {
                    v
                },
            );
            at += f.count;
        }
        out.push(point);
    }
    if out.len() < n {
        return Err(bad(format!("header declares {n} points but the ascii body has {} (truncated file?)", out.len())));
    }
    Ok(out)
}

/// `binary_compressed`: u32 compressed size, u32 uncompressed size, then LZF of the fields stored
/// one after another (all x, then all y, …).
fn compressed(body: &[u8], fields: &[Field], n: usize, stride: usize) -> Result<Vec<Vec<f64>>, FormatError> {
    let u32_at = |i: usize| body.get(i..i + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
    let (Some(packed), Some(unpacked)) = (u32_at(0), u32_at(4)) else {
        return Err(bad("binary_compressed body is shorter than its 8-byte size header"));
    };
    if unpacked != n * stride {
        return Err(bad(format!(
            "binary_compressed says {unpacked} bytes uncompressed; {n} points of {stride} bytes need {}",
            n * stride
        )));
    }
    let data = body.get(8..8 + packed).ok_or_else(|| {
        bad(format!("binary_compressed says {packed} compressed bytes; only {} follow", body.len().saturating_sub(8)))
    })?;
    let raw = lzf_decompress(data, unpacked)?;
    let mut columns = Vec::with_capacity(fields.len());
    let mut at = 0;
    for f in fields {
        let width = f.size * f.count;
        columns.push((at, width));
        at += width * n;
    }
    Ok((0..n)
        .map(|i| fields.iter().zip(&columns).map(|(f, &(start, width))| scalar(&raw[start + i * width..], f)).collect())
        .collect())
}

/// LZF (the format PCL uses), into exactly `expected` bytes; every reference is bounds-checked.
pub fn lzf_decompress(input: &[u8], expected: usize) -> Result<Vec<u8>, FormatError> {
    let corrupt =
        |at: usize| FormatError::invalid(Problem::new("the LZF stream is corrupt").at(format!("byte {}", at + 8)));
    let mut out = Vec::with_capacity(expected);
    let mut ip = 0;
    while ip < input.len() {
        let ctrl = input[ip] as usize;
        ip += 1;
        if ctrl < 32 {
            let run = ctrl + 1;
            let literal = input.get(ip..ip + run).ok_or_else(|| corrupt(ip))?;
            out.extend_from_slice(literal);
            ip += run;
        } else {
            let mut len = ctrl >> 5;
            if len == 7 {
                len += *input.get(ip).ok_or_else(|| corrupt(ip))? as usize;
                ip += 1;
            }
            let low = *input.get(ip).ok_or_else(|| corrupt(ip))? as usize;
            ip += 1;
            let back = ((ctrl & 0x1f) << 8) + low + 1;
            if back > out.len() {
                return Err(corrupt(ip));
            }
            let start = out.len() - back;
            for k in 0..len + 2 {
                let byte = out[start + k];
                out.push(byte);
            }
        }
        if out.len() > expected {
            return Err(FormatError::invalid(Problem::new(format!(
                "the LZF stream decompresses past its declared {expected} bytes"
            ))));
        }
    }
    if out.len() != expected {
        return Err(FormatError::invalid(Problem::new(format!(
            "the LZF stream gives {} bytes; {expected} were declared (truncated?)",
            out.len()
        ))));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "# .PCD v0.7\nVERSION 0.7\nFIELDS intensity x y z rgb\nSIZE 4 4 4 4 4\nTYPE F F F F F\nCOUNT 1 1 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\n";

    fn points() -> [[f32; 5]; 2] {
        let rgb = f32::from_bits(0x00ff_8010);
        [[0.5, 1.0, 2.0, 3.0, rgb], [1.0, -1.0, -2.0, -3.0, rgb]]
    }

    #[test]
    fn ascii_binary_and_compressed_agree_in_any_field_order() {
        let ascii =
            format!("{HEADER}DATA ascii\n0.5 1 2 3 {}\n1 -1 -2 -3 {}\n", 0x00ff_8010u32 as f32, 0x00ff_8010u32 as f32);
        let mut binary = format!("{HEADER}DATA binary\n").into_bytes();
        for p in points() {
            for v in p {
                binary.extend_from_slice(&v.to_le_bytes());
            }
        }
        // Column-major, LZF of literal runs only (valid LZF: control bytes < 32).
        let mut columns = Vec::new();
        for field in 0..5 {
            for p in points() {
                columns.extend_from_slice(&p[field].to_le_bytes());
            }
        }
        let mut lzf = Vec::new();
        for chunk in columns.chunks(32) {
            lzf.push((chunk.len() - 1) as u8);
            lzf.extend_from_slice(chunk);
        }
        let mut compressed = format!("{HEADER}DATA binary_compressed\n").into_bytes();
        compressed.extend_from_slice(&(lzf.len() as u32).to_le_bytes());
        compressed.extend_from_slice(&(columns.len() as u32).to_le_bytes());
        compressed.extend_from_slice(&lzf);
        let limits = Limits::default();
        let (b, _) = read_pcd(&binary, &limits).expect("binary");
        let (c, _) = read_pcd(&compressed, &limits).expect("compressed");
        assert_eq!(b.positions, vec![[1.0, 2.0, 3.0], [-1.0, -2.0, -3.0]]);
        assert_eq!(b.colors, Some(vec![[0xff, 0x80, 0x10]; 2]));
        assert_eq!(b, c);
        let (a, _) = read_pcd(ascii.as_bytes(), &limits).expect("ascii");
        assert_eq!(a.positions, b.positions);
        assert_eq!(a.intensity, Some(vec![0.5, 1.0]));
    }

    #[test]
    fn lzf_back_references_and_corruption() {
        // "abcabcabc": literal "abc", then a 6-byte copy from 3 back.
        let stream = [2, b'a', b'b', b'c', (4 << 5) as u8, 2];
        assert_eq!(lzf_decompress(&stream, 9).expect("valid"), b"abcabcabc");
        assert!(lzf_decompress(&[(4 << 5) as u8, 9], 6).is_err(), "a reference before the start");
        assert!(lzf_decompress(&stream[..4], 9).is_err(), "truncated");
    }

    #[test]
    fn viewpoint_poses_the_points_and_lies_are_refused() {
        let text = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nVIEWPOINT 10 0 0 0 0 0 1\nPOINTS 1\nDATA ascii\n1 2 3\n";
        let (c, _) = read_pcd(text.as_bytes(), &Limits::default()).expect("valid");
        // 180° about z, then +10 in x.
        assert!((c.positions[0][0] - 9.0).abs() < 1e-9 && (c.positions[0][1] + 2.0).abs() < 1e-9);
        let liar =
            "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nPOINTS 1000000\nDATA binary\n\0\0\0\0";
        assert!(read_pcd(liar.as_bytes(), &Limits::default()).expect_err("lies").to_string().contains("truncated"));
    }
}
