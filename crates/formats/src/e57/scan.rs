//! One E57 `data3D` scan → a station: its columns (`columns.rs`) turned into points in the scan's
//! own frame, with the semantics of ASTM E2807 §9.4 that the `e57` crate's point reader also
//! follows (so the two agree value for value, see `tests/e57_columns.rs`):
//! - a point is kept when its Cartesian state is 0 (valid), else when its spherical state is 0, in
//!   which case (range, azimuth, elevation) is converted; direction-only and invalid points, and
//!   non-finite ones, are dropped and counted;
//! - colour and intensity are normalised by the scan's limits (else the field's own range); a
//!   point with an invalid colour takes its intensity as grey;
//! - row/column indices, time stamps and the `normalX/Y/Z` extension are kept when present.

use super::columns::{Column, decode};
use super::paged::{Pages, corrupt};
use crate::{FormatError, Problem};
use e57::{PointCloud as E57Cloud, RecordDataType, RecordName, RecordValue};
use scanforge_geom::{PointCloud, Pose, Station};

/// The station of scan `index` (its declared count already checked against the limits) and the
/// number of points it dropped as invalid.
pub fn read_scan(pages: &mut Pages, pc: &E57Cloud, index: usize) -> Result<(Station, usize), FormatError> {
    let id = super::scan_name(pc, index);
    let pose = match &pc.transform {
        None => Pose::identity(),
        Some(t) => Pose::from_translation_wxyz(
            [t.translation.x, t.translation.y, t.translation.z],
            [t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z],
        )
        .map_err(|e| FormatError::invalid(Problem::new(format!("data3D[{index}] pose: {e}"))))?,
    };
    let columns = decode(pages, pc).map_err(|e| within_scan(e, index))?;
    let (cloud, invalid) = assemble_points(pc, &columns).map_err(|e| within_scan(e, index))?;
    Ok((Station { id, cloud, pose, images: Vec::new(), metadata: metadata(pc) }, invalid))
}

fn within_scan(error: FormatError, index: usize) -> FormatError {
    match error {
        FormatError::Invalid(problems) => FormatError::Invalid(
            problems.into_iter().map(|p| if p.at.is_some() { p } else { p.at(format!("data3D[{index}]")) }).collect(),
        ),
        other => other,
    }
}

fn metadata(pc: &E57Cloud) -> std::collections::BTreeMap<String, serde_json::Value> {
    let mut metadata = std::collections::BTreeMap::new();
    if let Some(guid) = &pc.guid {
        metadata.insert("e57_guid".to_string(), serde_json::json!(guid));
    }
    for (key, value) in
        [("sensor_vendor", &pc.sensor_vendor), ("sensor_model", &pc.sensor_model), ("sensor_serial", &pc.sensor_serial)]
    {
        if let Some(v) = value {
            metadata.insert(key.to_string(), serde_json::json!(v));
        }
    }
    metadata
}

/// The columns of the fields a point cloud uses, looked up once.
struct Fields<'c> {
    cartesian: Option<[&'c Column; 3]>,
    cartesian_state: Option<&'c Column>,
    spherical: Option<[&'c Column; 3]>,
    spherical_state: Option<&'c Column>,
    color: Option<[(&'c Column, Normalize); 3]>,
    color_state: Option<&'c Column>,
    intensity: Option<(&'c Column, Normalize)>,
    intensity_state: Option<&'c Column>,
    row: Option<&'c Column>,
    column: Option<&'c Column>,
    time: Option<&'c Column>,
    time_state: Option<&'c Column>,
    normals: Option<[&'c Column; 3]>,
}

impl<'c> Fields<'c> {
    fn new(pc: &E57Cloud, columns: &'c [Column]) -> Result<Self, FormatError> {
        let find = |name: RecordName| pc.prototype.iter().position(|r| r.name == name).map(|i| &columns[i]);
        let extension = |wanted: &str| {
            pc.prototype
                .iter()
                .position(|r| matches!(&r.name, RecordName::Unknown { name, .. } if name == wanted))
                .map(|i| &columns[i])
        };
        let three = |a: Option<&'c Column>, b: Option<&'c Column>, c: Option<&'c Column>| Some([a?, b?, c?]);
        let limits = pc.color_limits.as_ref();
        let color = match (find(RecordName::ColorRed), find(RecordName::ColorGreen), find(RecordName::ColorBlue)) {
            (Some(r), Some(g), Some(b)) => Some([
                (r, Normalize::new(pc, RecordName::ColorRed, limits.map(|l| (&l.red_min, &l.red_max)))?),
                (g, Normalize::new(pc, RecordName::ColorGreen, limits.map(|l| (&l.green_min, &l.green_max)))?),
                (b, Normalize::new(pc, RecordName::ColorBlue, limits.map(|l| (&l.blue_min, &l.blue_max)))?),
            ]),
            _ => None,
        };
        let intensity_limits = pc.intensity_limits.as_ref().map(|l| (&l.intensity_min, &l.intensity_max));
        let intensity = match find(RecordName::Intensity) {
            Some(c) => Some((c, Normalize::new(pc, RecordName::Intensity, intensity_limits)?)),
            None => None,
        };
        Ok(Fields {
            cartesian: three(find(RecordName::CartesianX), find(RecordName::CartesianY), find(RecordName::CartesianZ)),
            cartesian_state: find(RecordName::CartesianInvalidState),
            spherical: three(
                find(RecordName::SphericalRange),
                find(RecordName::SphericalAzimuth),
                find(RecordName::SphericalElevation),
            ),
            spherical_state: find(RecordName::SphericalInvalidState),
            color,
            color_state: find(RecordName::IsColorInvalid),
            intensity,
            intensity_state: find(RecordName::IsIntensityInvalid),
            row: find(RecordName::RowIndex),
            column: find(RecordName::ColumnIndex),
            time: find(RecordName::TimeStamp),
            time_state: find(RecordName::IsTimeStampInvalid),
            normals: three(extension("normalX"), extension("normalY"), extension("normalZ")),
        })
    }
}

/// A state field's value at point `i`: the stored one, else `present` when the data it qualifies
/// exists, else `absent`. States outside `0..=max` are a corrupt file.
fn state(
    column: Option<&Column>,
    i: usize,
    present: bool,
    absent: i64,
    max: i64,
    what: &str,
) -> Result<i64, FormatError> {
    let value = match column {
        Some(c) => c[i] as i64,
        None if present => 0,
        None => absent,
    };
    if present && !(0..=max).contains(&value) {
        return Err(corrupt(format!("point {i} has {what} state {value}")));
    }
    Ok(value)
}

fn assemble_points(pc: &E57Cloud, columns: &[Column]) -> Result<(PointCloud, usize), FormatError> {
    let f = Fields::new(pc, columns)?;
    let n = usize::try_from(pc.records).unwrap_or(0);
    let mut cloud = PointCloud::default();
    cloud.positions.reserve(n);
    let mut colors = f.color.as_ref().map(|_| Vec::with_capacity(n));
    let mut intensity = f.intensity.as_ref().map(|_| Vec::with_capacity(n));
    let mut row_col = (f.row.is_some() && f.column.is_some()).then(|| Vec::with_capacity(n));
    let mut time = f.time.map(|_| Vec::with_capacity(n));
    let mut normals = f.normals.map(|_| Vec::with_capacity(n));
    let mut invalid = 0usize;
    for i in 0..n {
        let cartesian_state = state(f.cartesian_state, i, f.cartesian.is_some(), 2, 2, "a Cartesian invalid")?;
        let spherical_state = state(f.spherical_state, i, f.spherical.is_some(), 2, 2, "a spherical invalid")?;
        let position = match (f.cartesian, f.spherical) {
            (Some([x, y, z]), _) if cartesian_state == 0 => [x[i], y[i], z[i]],
            (_, Some([range, azimuth, elevation])) if spherical_state == 0 => {
                let (r, a, e) = (range[i], azimuth[i], elevation[i]);
                let cos_e = e.cos();
                [r * cos_e * a.cos(), r * cos_e * a.sin(), r * e.sin()]
            }
            _ => {
                invalid += 1;
                continue;
            }
        };
        if !position.iter().all(|v| v.is_finite()) {
            invalid += 1;
            continue;
        }
        cloud.positions.push(position);
        let grey = match &f.intensity {
            Some((c, normalize)) if state(f.intensity_state, i, true, 1, 1, "an intensity")? == 0 => {
                Some(normalize.apply(c[i]))
            }
            _ => None,
        };
        if let (Some(out), Some(channels)) = (colors.as_mut(), &f.color) {
            let rgb = if state(f.color_state, i, true, 1, 1, "a colour")? == 0 {
                channels.each_ref().map(|(c, normalize)| normalize.apply(c[i]))
            } else {
                [grey.unwrap_or(0.0); 3]
            };
            out.push(rgb.map(|v| (v * 255.0).round().clamp(0.0, 255.0) as u8));
        }
        if let Some(out) = intensity.as_mut() {
            out.push(grey.unwrap_or(0.0));
        }
        if let (Some(out), Some(row), Some(column)) = (row_col.as_mut(), f.row, f.column) {
            out.push([row[i] as i64 as i32, column[i] as i64 as i32]);
        }
        if let (Some(out), Some(t)) = (time.as_mut(), f.time) {
            let valid = f.time_state.is_none_or(|s| s[i] == 0.0);
            out.push(if valid { t[i] } else { f64::NAN });
        }
        if let (Some(out), Some([x, y, z])) = (normals.as_mut(), f.normals) {
            out.push([x[i] as f32, y[i] as f32, z[i] as f32]);
        }
    }
    cloud.colors = colors;
    cloud.intensity = intensity;
    cloud.row_col = row_col;
    cloud.time = time;
    cloud.normals = normals;
    Ok((cloud, invalid))
}

/// Maps a colour or intensity value to 0–1 by the scan's limits, or the field's own range when the
/// limits are missing or not numbers (as the `e57` crate's reader does).
#[derive(Clone, Copy)]
struct Normalize {
    min: f64,
    max: f64,
    inverse_range: f64,
}

impl Normalize {
    fn new(
        pc: &E57Cloud,
        field: RecordName,
        limits: Option<(&Option<RecordValue>, &Option<RecordValue>)>,
    ) -> Result<Self, FormatError> {
        let limit = |v: &Option<RecordValue>| match v {
            Some(RecordValue::Double(d)) => Some((*d, 0)),
            Some(RecordValue::Single(s)) => Some((f64::from(*s), 1)),
            Some(RecordValue::Integer(i)) => Some((*i as f64, 2)),
            _ => None,
        };
        if let Some((Some((min, a)), Some((max, b)))) = limits.map(|(lo, hi)| (limit(lo), limit(hi)))
            && a == b
        {
            return Self::between(min, max);
        }
        let data_type = pc.prototype.iter().find(|r| r.name == field).map(|r| &r.data_type);
        match data_type {
            Some(RecordDataType::Single { min, max }) => {
                Self::between(f64::from(min.unwrap_or(f32::MIN)), f64::from(max.unwrap_or(f32::MAX)))
            }
            Some(RecordDataType::Double { min, max }) => {
                Self::between(min.unwrap_or(f64::MIN), max.unwrap_or(f64::MAX))
            }
            Some(RecordDataType::ScaledInteger { min, max, scale, offset }) => {
                Self::between(*min as f64 * scale + offset, *max as f64 * scale + offset)
            }
            Some(RecordDataType::Integer { min, max }) => Self::between(*min as f64, *max as f64),
            None => Self::between(0.0, 1.0),
        }
    }

    fn between(min: f64, max: f64) -> Result<Self, FormatError> {
        let range = max - min;
        if range.is_nan() || range < 0.0 {
            return Err(corrupt(format!("a colour or intensity limit has minimum {min} and maximum {max}")));
        }
        Ok(Normalize { min, max, inverse_range: 1.0 / range })
    }

    fn apply(&self, value: f64) -> f32 {
        ((value.clamp(self.min, self.max) - self.min) * self.inverse_range) as f32
    }
}
