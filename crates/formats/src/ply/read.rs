use super::header::{Element, Encoding, Header, PropertyKind, ScalarType, parse_header};
use crate::{FormatError, Limits, Problem};
use scanforge_geom::PointCloud;

/// What a PLY file holds that we use.
#[derive(Debug, Clone, PartialEq)]
pub struct PlyData {
    pub header: Header,
    /// Vertices as a cloud, with whichever attributes the file carries.
    pub cloud: PointCloud,
    /// Triangles (polygons are fanned), indexing `cloud.positions`; empty for a pure cloud.
    pub faces: Vec<[u32; 3]>,
    /// Vertices dropped because a coordinate was NaN or infinite (only for clouds without faces).
    pub dropped_non_finite: usize,
}

/// Which vertex properties feed which attribute.
struct VertexRoles {
    xyz: [usize; 3],
    color: Option<([usize; 3], ScalarType)>,
    intensity: Option<usize>,
    normal: Option<[usize; 3]>,
    ring: Option<usize>,
    time: Option<usize>,
    /// Scalar properties no other role uses, kept by name.
    extras: Vec<usize>,
}

impl VertexRoles {
    fn of(element: &Element) -> Result<Self, FormatError> {
        let find = |names: &[&str]| names.iter().find_map(|n| element.property(n));
        let triple =
            |names: [&[&str]; 3]| -> Option<[usize; 3]> { Some([find(names[0])?, find(names[1])?, find(names[2])?]) };
        let xyz = triple([&["x"], &["y"], &["z"]]).ok_or_else(|| {
            FormatError::invalid(Problem::new("vertex element lacks one of the properties x, y, z").at("header"))
        })?;
        for &i in &xyz {
            if matches!(element.properties[i].kind, PropertyKind::List { .. }) {
                return Err(FormatError::invalid(
                    Problem::new(format!(
                        "vertex property {} is a list, expected a number",
                        element.properties[i].name
                    ))
                    .at("header"),
                ));
            }
        }
        let scalar = |i: usize| match element.properties[i].kind {
            PropertyKind::Scalar(t) => Some(t),
            PropertyKind::List { .. } => None,
        };
        let color =
            triple([&["red", "r", "diffuse_red"], &["green", "g", "diffuse_green"], &["blue", "b", "diffuse_blue"]])
                .and_then(|c| Some((c, scalar(c[0])?)));
        let intensity = find(&["intensity", "scalar_intensity", "scalar_Intensity", "reflectance"])
            .filter(|&i| scalar(i).is_some());
        let normal = triple([&["nx", "normal_x"], &["ny", "normal_y"], &["nz", "normal_z"]])
            .filter(|n| n.iter().all(|&i| scalar(i).is_some()));
        let ring = find(&["ring", "laser_id"]).filter(|&i| scalar(i).is_some());
        let time = find(&["time", "timestamp", "gps_time"]).filter(|&i| scalar(i).is_some());
        let mut used: Vec<usize> = xyz.to_vec();
        used.extend(color.iter().flat_map(|(c, _)| c.iter().copied()));
        used.extend(intensity);
        used.extend(normal.iter().flatten().copied());
        used.extend(ring);
        used.extend(time);
        let extras = (0..element.properties.len()).filter(|i| !used.contains(i) && scalar(*i).is_some()).collect();
        Ok(VertexRoles { xyz, color, intensity, normal, ring, time, extras })
    }
}

/// Columns being filled while the vertex element is decoded.
struct VertexColumns {
    positions: Vec<[f64; 3]>,
    colors: Option<Vec<[u8; 3]>>,
    intensity: Option<Vec<f32>>,
    normals: Option<Vec<[f32; 3]>>,
    ring: Option<Vec<u16>>,
    time: Option<Vec<f64>>,
    extras: Vec<Vec<f32>>,
    extra_names: Vec<String>,
}

impl VertexColumns {
    fn new(element: &Element, roles: &VertexRoles, capacity: usize) -> Self {
        VertexColumns {
            positions: Vec::with_capacity(capacity),
            colors: roles.color.map(|_| Vec::with_capacity(capacity)),
            intensity: roles.intensity.map(|_| Vec::with_capacity(capacity)),
            normals: roles.normal.map(|_| Vec::with_capacity(capacity)),
            ring: roles.ring.map(|_| Vec::with_capacity(capacity)),
            time: roles.time.map(|_| Vec::with_capacity(capacity)),
            extras: roles.extras.iter().map(|_| Vec::with_capacity(capacity)).collect(),
            extra_names: roles.extras.iter().map(|&i| element.properties[i].name.clone()).collect(),
        }
    }

    /// Takes one decoded vertex (`values[i]` is property `i`).
    fn push(&mut self, roles: &VertexRoles, values: &[f64]) {
        self.positions.push(roles.xyz.map(|i| values[i]));
        if let (Some(colors), Some((idx, ty))) = (self.colors.as_mut(), roles.color) {
            colors.push(idx.map(|i| color_byte(values[i], ty)));
        }
        if let (Some(col), Some(i)) = (self.intensity.as_mut(), roles.intensity) {
            col.push(values[i] as f32);
        }
        if let (Some(col), Some(idx)) = (self.normals.as_mut(), roles.normal) {
            col.push(idx.map(|i| values[i] as f32));
        }
        if let (Some(col), Some(i)) = (self.ring.as_mut(), roles.ring) {
            col.push(values[i].clamp(0.0, u16::MAX as f64) as u16);
        }
        if let (Some(col), Some(i)) = (self.time.as_mut(), roles.time) {
            col.push(values[i]);
        }
        for (col, &i) in self.extras.iter_mut().zip(&roles.extras) {
            col.push(values[i] as f32);
        }
    }
}

/// Colour channels of any type to 0–255: floats are taken as 0–1, 16-bit as 0–65535.
fn color_byte(v: f64, ty: ScalarType) -> u8 {
    let scaled = match ty {
        ScalarType::F32 | ScalarType::F64 => v * 255.0,
        ScalarType::U16 | ScalarType::I16 => v / 257.0,
        _ => v,
    };
    scaled.round().clamp(0.0, 255.0) as u8
}

/// Reads a whole PLY file held in memory.
pub fn read_ply(bytes: &[u8], limits: &Limits) -> Result<PlyData, FormatError> {
    let header = parse_header(bytes, limits)?;
    let mut body =
        Body { bytes, pos: header.body_offset, encoding: header.encoding, line: header_lines(&header, bytes) };
    let mut columns = None;
    let mut faces = Vec::new();
    for element in &header.elements {
        body.check_room(element, limits)?;
        match element.name.as_str() {
            "vertex" if columns.is_none() => {
                let roles = VertexRoles::of(element)?;
                let mut cols = VertexColumns::new(element, &roles, element.count as usize);
                body.read_vertices(element, &roles, &mut cols)?;
                columns = Some(cols);
            }
            "face" => {
                if let Some(list) = element.properties.iter().position(|p| {
                    matches!(p.kind, PropertyKind::List { .. })
                        && (p.name == "vertex_indices" || p.name == "vertex_index")
                }) {
                    faces.reserve(element.count as usize);
                    body.read_faces(element, list, &mut faces)?;
                } else {
                    body.skip(element)?;
                }
            }
            _ => body.skip(element)?,
        }
    }
    let cols =
        columns.ok_or_else(|| FormatError::invalid(Problem::new("PLY file has no vertex element").at("header")))?;
    let mut cloud = PointCloud {
        positions: cols.positions,
        colors: cols.colors,
        intensity: cols.intensity,
        normals: cols.normals,
        ring: cols.ring,
        time: cols.time,
        extras: cols.extra_names.into_iter().zip(cols.extras).collect(),
        ..Default::default()
    };
    let vertex_count = cloud.len();
    if let Some(face) = faces.iter().find(|f| f.iter().any(|&i| i as usize >= vertex_count)) {
        return Err(FormatError::invalid(Problem::new(format!(
            "face {face:?} indexes past the {vertex_count} vertices"
        ))));
    }
    let finite: Vec<usize> = (0..vertex_count).filter(|&i| cloud.positions[i].iter().all(|c| c.is_finite())).collect();
    let dropped_non_finite = vertex_count - finite.len();
    if dropped_non_finite > 0 {
        if !faces.is_empty() {
            return Err(FormatError::invalid(Problem::new(format!(
                "mesh has {dropped_non_finite} vertices with NaN or infinite coordinates"
            ))));
        }
        cloud = cloud.select(&finite);
    }
    Ok(PlyData { header, cloud, faces, dropped_non_finite })
}

fn header_lines(header: &Header, bytes: &[u8]) -> usize {
    bytes[..header.body_offset].iter().filter(|&&b| b == b'\n').count()
}

/// A cursor over the body, in either encoding.
struct Body<'a> {
    bytes: &'a [u8],
    pos: usize,
    encoding: Encoding,
    /// Lines consumed so far (ascii), for error positions.
    line: usize,
}

impl Body<'_> {
    fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    /// Refuses a declared count that the remaining bytes cannot hold, before anything is reserved.
    fn check_room(&self, element: &Element, limits: &Limits) -> Result<(), FormatError> {
        if element.name == "vertex" && element.count > limits.max_points_per_cloud {
            return Err(FormatError::TooLarge(Problem::new(format!(
                "header declares {} vertices; the limit is {}",
                element.count, limits.max_points_per_cloud
            ))));
        }
        let needed = (element.count as u128) * element.min_item_bytes(self.encoding) as u128;
        if needed > self.remaining() as u128 {
            return Err(FormatError::invalid(
                Problem::new(format!(
                    "header declares {} {} items needing at least {needed} bytes, but only {} bytes follow (truncated file?)",
                    element.count,
                    element.name,
                    self.remaining()
                ))
                .at(format!("byte {}", self.pos)),
            ));
        }
        Ok(())
    }

    fn truncated(&self, element: &Element, item: u64) -> FormatError {
        let at = match self.encoding {
            Encoding::Ascii => format!("line {}", self.line),
            _ => format!("byte {}", self.pos),
        };
        FormatError::invalid(
            Problem::new(format!(
                "file ends inside {} item {item} of {} (truncated file?)",
                element.name, element.count
            ))
            .at(at),
        )
    }

    fn read_vertices(
        &mut self,
        element: &Element,
        roles: &VertexRoles,
        cols: &mut VertexColumns,
    ) -> Result<(), FormatError> {
        let mut values = vec![0.0; element.properties.len()];
        if self.encoding != Encoding::Ascii
            && let Some(stride) = element.fixed_stride()
        {
            return self.read_fixed_stride_vertices(element, stride, roles, cols);
        }
        for item in 0..element.count {
            self.read_item(element, item, |i, v| {
                if let Some(slot) = values.get_mut(i) {
                    *slot = v;
                }
            })?;
            cols.push(roles, &values);
        }
        Ok(())
    }

    /// The fast path for binary vertices without list properties: fixed offsets per property.
    fn read_fixed_stride_vertices(
        &mut self,
        element: &Element,
        stride: usize,
        roles: &VertexRoles,
        cols: &mut VertexColumns,
    ) -> Result<(), FormatError> {
        let count = element.count as usize;
        let Some(total) = count.checked_mul(stride).filter(|&t| t <= self.remaining()) else {
            return Err(self.truncated(element, (self.remaining() / stride.max(1)) as u64));
        };
        let mut layout = Vec::with_capacity(element.properties.len());
        let mut offset = 0;
        for p in &element.properties {
            if let PropertyKind::Scalar(t) = p.kind {
                layout.push((offset, t));
                offset += t.size();
            }
        }
        let big = self.encoding == Encoding::BinaryBigEndian;
        let mut values = vec![0.0; layout.len()];
        for chunk in self.bytes[self.pos..self.pos + total].chunks_exact(stride) {
            for (slot, &(off, t)) in values.iter_mut().zip(&layout) {
                *slot = decode(&chunk[off..], t, big);
            }
            cols.push(roles, &values);
        }
        self.pos += total;
        Ok(())
    }

    fn read_faces(&mut self, element: &Element, list: usize, faces: &mut Vec<[u32; 3]>) -> Result<(), FormatError> {
        let mut polygon: Vec<u32> = Vec::with_capacity(8);
        for item in 0..element.count {
            polygon.clear();
            let mut bad_index = None;
            self.read_list_item(element, item, list, |v| {
                if v >= 0.0 && v <= u32::MAX as f64 && v.fract() == 0.0 {
                    polygon.push(v as u32);
                } else {
                    bad_index.get_or_insert(v);
                }
            })?;
            if let Some(v) = bad_index {
                return Err(FormatError::invalid(Problem::new(format!(
                    "face {item} has vertex index {v}, expected a non-negative integer"
                ))));
            }
            // Fan-triangulate polygons; drop degenerate ones (fewer than 3 corners).
            for k in 1..polygon.len().saturating_sub(1) {
                faces.push([polygon[0], polygon[k], polygon[k + 1]]);
            }
        }
        Ok(())
    }

    fn skip(&mut self, element: &Element) -> Result<(), FormatError> {
        if self.encoding != Encoding::Ascii
            && let Some(stride) = element.fixed_stride()
        {
            let total = (element.count as usize).saturating_mul(stride);
            if total > self.remaining() {
                return Err(self.truncated(element, (self.remaining() / stride.max(1)) as u64));
            }
            self.pos += total;
            return Ok(());
        }
        for item in 0..element.count {
            self.read_item(element, item, |_, _| {})?;
        }
        Ok(())
    }

    /// Decodes one item, handing each scalar property's value to `sink(property_index, value)`;
    /// list values are consumed and ignored.
    fn read_item(&mut self, element: &Element, item: u64, mut sink: impl FnMut(usize, f64)) -> Result<(), FormatError> {
        self.walk_item(element, item, |i, is_list, v| {
            if !is_list {
                sink(i, v)
            }
        })
    }

    /// Decodes one item, handing the values of list property `list` to `sink`.
    fn read_list_item(
        &mut self,
        element: &Element,
        item: u64,
        list: usize,
        mut sink: impl FnMut(f64),
    ) -> Result<(), FormatError> {
        self.walk_item(element, item, |i, is_list, v| {
            if is_list && i == list {
                sink(v)
            }
        })
    }

    fn walk_item(
        &mut self,
        element: &Element,
        item: u64,
        mut sink: impl FnMut(usize, bool, f64),
    ) -> Result<(), FormatError> {
        match self.encoding {
            Encoding::Ascii => {
                let Some(range) = self.next_line() else {
                    return Err(self.truncated(element, item));
                };
                let bytes = self.bytes;
                // A non-UTF-8 line cannot hold numbers; hand back a token that fails to parse.
                let line = std::str::from_utf8(&bytes[range]).unwrap_or("\u{FFFD}");
                let line_no = self.line;
                let mut tokens = line.split_ascii_whitespace();
                let mut next = |what: &str| -> Result<f64, FormatError> {
                    let token = tokens.next().ok_or_else(|| {
                        FormatError::invalid(
                            Problem::new(format!("{} item {item} is missing its {what}", element.name))
                                .at(format!("line {line_no}")),
                        )
                    })?;
                    token.parse::<f64>().map_err(|_| {
                        FormatError::invalid(
                            Problem::new(format!(
                                "{what} of {} item {item} is {token:?}, expected a number",
                                element.name
                            ))
                            .at(format!("line {line_no}")),
                        )
                    })
                };
                for (i, p) in element.properties.iter().enumerate() {
                    match p.kind {
                        PropertyKind::Scalar(_) => sink(i, false, next(&p.name)?),
                        PropertyKind::List { .. } => {
                            let n = list_len(next(&p.name)?, element, item, &format!("line {line_no}"))?;
                            for _ in 0..n {
                                sink(i, true, next(&p.name)?);
                            }
                        }
                    }
                }
            }
            _ => {
                let big = self.encoding == Encoding::BinaryBigEndian;
                for (i, p) in element.properties.iter().enumerate() {
                    match p.kind {
                        PropertyKind::Scalar(t) => {
                            let v = self.take(t, big).ok_or_else(|| self.truncated(element, item))?;
                            sink(i, false, v);
                        }
                        PropertyKind::List { count, item: item_type } => {
                            let at = format!("byte {}", self.pos);
                            let raw = self.take(count, big).ok_or_else(|| self.truncated(element, item))?;
                            let n = list_len(raw, element, item, &at)?;
                            if n * item_type.size() > self.remaining() {
                                return Err(self.truncated(element, item));
                            }
                            for _ in 0..n {
                                let v = self.take(item_type, big).ok_or_else(|| self.truncated(element, item))?;
                                sink(i, true, v);
                            }
                        }
                    }
                }
            }
        }
        Ok(())
    }

    fn take(&mut self, t: ScalarType, big: bool) -> Option<f64> {
        let end = self.pos + t.size();
        if end > self.bytes.len() {
            return None;
        }
        let v = decode(&self.bytes[self.pos..end], t, big);
        self.pos = end;
        Some(v)
    }

    /// The byte range of the next non-empty line of an ascii body.
    fn next_line(&mut self) -> Option<std::ops::Range<usize>> {
        loop {
            if self.pos >= self.bytes.len() {
                return None;
            }
            let rest = &self.bytes[self.pos..];
            let len = rest.iter().position(|&b| b == b'\n').unwrap_or(rest.len());
            let start = self.pos;
            let blank = rest[..len].iter().all(|b| b.is_ascii_whitespace());
            self.pos += (len + 1).min(rest.len());
            self.line += 1;
            if !blank {
                return Some(start..start + len);
            }
        }
    }
}

fn list_len(raw: f64, element: &Element, item: u64, at: &str) -> Result<usize, FormatError> {
    if raw < 0.0 || raw.fract() != 0.0 || raw > 1e6 {
        return Err(FormatError::invalid(
            Problem::new(format!("{} item {item} has list length {raw}", element.name)).at(at.to_string()),
        ));
    }
    Ok(raw as usize)
}

/// Decodes one scalar; `bytes` holds at least `t.size()` bytes.
fn decode(bytes: &[u8], t: ScalarType, big: bool) -> f64 {
    macro_rules! num {
        ($ty:ty, $n:expr) => {{
            let mut a = [0u8; $n];
            a.copy_from_slice(&bytes[..$n]);
            (if big { <$ty>::from_be_bytes(a) } else { <$ty>::from_le_bytes(a) }) as f64
        }};
    }
    match t {
        ScalarType::I8 => bytes[0] as i8 as f64,
        ScalarType::U8 => bytes[0] as f64,
        ScalarType::I16 => num!(i16, 2),
        ScalarType::U16 => num!(u16, 2),
        ScalarType::I32 => num!(i32, 4),
        ScalarType::U32 => num!(u32, 4),
        ScalarType::F32 => num!(f32, 4),
        ScalarType::F64 => num!(f64, 8),
    }
}
