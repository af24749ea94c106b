//! `manifest.json`: the index of a scan archive (`shared/design/scan-archive.md`). Unknown keys are
//! kept as metadata, but a key that looks like a misspelling of a known one is an error naming the
//! key it resembles: a silently ignored `rotaton_wxyz` would put a station in the wrong place.

use crate::{FormatError, Problem};
use scanforge_geom::{Camera, Pose};
use serde::Deserialize;
use serde_json::{Map, Value};
use std::collections::BTreeMap;

/// The length unit of every coordinate in the archive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
pub enum Units {
    #[default]
    #[serde(rename = "m")]
    Metres,
    #[serde(rename = "cm")]
    Centimetres,
    #[serde(rename = "mm")]
    Millimetres,
    #[serde(rename = "ft")]
    Feet,
}

impl Units {
    /// Metres per unit.
    pub fn to_metres(self) -> f64 {
        match self {
            Units::Metres => 1.0,
            Units::Centimetres => 0.01,
            Units::Millimetres => 0.001,
            Units::Feet => 0.3048,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Manifest {
    pub version: u32,
    #[serde(default)]
    pub name: Option<String>,
    #[serde(default)]
    pub units: Units,
    pub stations: Vec<StationEntry>,
    #[serde(default)]
    pub ground_truth: Option<GroundTruthEntry>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct StationEntry {
    pub id: String,
    pub cloud: String,
    #[serde(default)]
    pub pose: Option<PoseEntry>,
    #[serde(default)]
    pub images: Vec<ImageEntry>,
    /// Every other key (e.g. `platform_height`), kept as given.
    #[serde(flatten)]
    pub metadata: BTreeMap<String, Value>,
}

/// A pose as written: quaternion (w first) and translation, or a row-major 4×4 matrix.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum PoseEntry {
    Quaternion { translation: [f64; 3], rotation_wxyz: [f64; 4] },
    Matrix { matrix: [[f64; 4]; 4] },
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct ImageEntry {
    pub file: String,
    pub camera: CameraEntry,
    #[serde(default)]
    pub pose: Option<PoseEntry>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct CameraEntry {
    pub model: String,
    pub fx: Option<f64>,
    pub fy: Option<f64>,
    pub cx: Option<f64>,
    pub cy: Option<f64>,
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub distortion: Option<Vec<f64>>,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
pub struct GroundTruthEntry {
    #[serde(default)]
    pub mesh: Option<String>,
    #[serde(default)]
    pub points: Option<String>,
    #[serde(default)]
    pub poses: BTreeMap<String, PoseEntry>,
}

const MANIFEST_KEYS: &[&str] = &["version", "name", "units", "stations", "ground_truth"];
const STATION_KEYS: &[&str] = &["id", "cloud", "pose", "images", "platform_height"];
const POSE_KEYS: &[&str] = &["translation", "rotation_wxyz", "matrix"];
const IMAGE_KEYS: &[&str] = &["file", "camera", "pose"];
const CAMERA_KEYS: &[&str] = &["model", "fx", "fy", "cx", "cy", "width", "height", "distortion"];
const GROUND_TRUTH_KEYS: &[&str] = &["mesh", "points", "poses"];
/// The manifest versions this reader understands.
pub const SUPPORTED_VERSIONS: &[u32] = &[1];

impl Manifest {
    /// Parses and checks `manifest.json`, listing every problem found.
    pub fn parse(bytes: &[u8]) -> Result<Manifest, FormatError> {
        let value: Value = serde_json::from_slice(bytes).map_err(|e| {
            FormatError::invalid(Problem::in_file("manifest.json", format!("not valid JSON: {e}")).at(format!(
                "line {} column {}",
                e.line(),
                e.column()
            )))
        })?;
        let mut problems = Vec::new();
        let Some(root) = value.as_object() else {
            return Err(FormatError::invalid(Problem::in_file(
                "manifest.json",
                "expected a JSON object at the top level",
            )));
        };
        check_keys(root, MANIFEST_KEYS, false, "manifest", &mut problems);
        if let Some(Value::Array(stations)) = root.get("stations") {
            for (i, station) in stations.iter().enumerate() {
                let at = format!("stations[{i}]");
                let Some(obj) = station.as_object() else {
                    continue;
                };
                check_keys(obj, STATION_KEYS, false, &at, &mut problems);
                check_pose_keys(obj.get("pose"), &format!("{at}.pose"), &mut problems);
                if let Some(Value::Array(images)) = obj.get("images") {
                    for (j, image) in images.iter().enumerate() {
                        let at = format!("{at}.images[{j}]");
                        let Some(img) = image.as_object() else {
                            continue;
                        };
                        check_keys(img, IMAGE_KEYS, true, &at, &mut problems);
                        check_pose_keys(img.get("pose"), &format!("{at}.pose"), &mut problems);
                        if let Some(Value::Object(cam)) = img.get("camera") {
                            check_keys(cam, CAMERA_KEYS, true, &format!("{at}.camera"), &mut problems);
                        }
                    }
                }
            }
        }
        if let Some(Value::Object(gt)) = root.get("ground_truth") {
            check_keys(gt, GROUND_TRUTH_KEYS, true, "ground_truth", &mut problems);
            if let Some(Value::Object(poses)) = gt.get("poses") {
                for (id, pose) in poses {
                    check_pose_keys(Some(pose), &format!("ground_truth.poses.{id}"), &mut problems);
                }
            }
        }
        if !problems.is_empty() {
            return Err(FormatError::Invalid(problems));
        }
        let manifest: Manifest = serde_json::from_value(value)
            .map_err(|e| FormatError::invalid(Problem::in_file("manifest.json", describe_serde_error(&e))))?;
        manifest.check()?;
        Ok(manifest)
    }

    fn check(&self) -> Result<(), FormatError> {
        let mut problems = Vec::new();
        if !SUPPORTED_VERSIONS.contains(&self.version) {
            problems.push(
                Problem::in_file("manifest.json", format!("version {} is not supported; expected 1", self.version))
                    .at("version"),
            );
        }
        if self.stations.is_empty() {
            problems.push(Problem::in_file("manifest.json", "the archive lists no stations").at("stations"));
        }
        let mut seen = std::collections::BTreeSet::new();
        for (i, s) in self.stations.iter().enumerate() {
            if s.id.trim().is_empty() {
                problems.push(Problem::in_file("manifest.json", "station id is empty").at(format!("stations[{i}].id")));
            } else if !seen.insert(s.id.as_str()) {
                problems.push(
                    Problem::in_file("manifest.json", format!("station id {:?} is used twice", s.id))
                        .at(format!("stations[{i}].id")),
                );
            }
            for (j, image) in s.images.iter().enumerate() {
                if let Err(message) = image.camera.to_camera() {
                    problems.push(
                        Problem::in_file("manifest.json", message).at(format!("stations[{i}].images[{j}].camera")),
                    );
                }
            }
        }
        if let Some(gt) = &self.ground_truth {
            for id in gt.poses.keys() {
                if !seen.contains(id.as_str()) {
                    problems.push(
                        Problem::in_file("manifest.json", format!("pose for unknown station {id:?}"))
                            .at("ground_truth.poses"),
                    );
                }
            }
        }
        if problems.is_empty() { Ok(()) } else { Err(FormatError::Invalid(problems)) }
    }
}

impl PoseEntry {
    /// The rigid pose, with translations converted by `metres_per_unit`.
    pub fn to_pose(&self, metres_per_unit: f64) -> Result<Pose, scanforge_geom::PoseError> {
        match self {
            PoseEntry::Quaternion { translation, rotation_wxyz } => {
                Pose::from_translation_wxyz(translation.map(|v| v * metres_per_unit), *rotation_wxyz)
            }
            PoseEntry::Matrix { matrix } => {
                let mut m = *matrix;
                for row in m.iter_mut().take(3) {
                    row[3] *= metres_per_unit;
                }
                Pose::from_matrix(m)
            }
        }
    }
}

impl CameraEntry {
    pub fn to_camera(&self) -> Result<Camera, String> {
        match self.model.as_str() {
            "equirectangular" => Ok(Camera::Equirectangular),
            "pinhole" => {
                let need = |v: Option<f64>, name: &str| v.ok_or_else(|| format!("pinhole camera needs `{name}`"));
                let distortion = match self.distortion.as_deref() {
                    None => [0.0; 5],
                    Some(d) if d.len() <= 5 => std::array::from_fn(|i| d.get(i).copied().unwrap_or(0.0)),
                    Some(d) => {
                        return Err(format!(
                            "distortion has {} coefficients; expected up to 5 [k1, k2, p1, p2, k3]",
                            d.len()
                        ));
                    }
                };
                Ok(Camera::Pinhole {
                    fx: need(self.fx, "fx")?,
                    fy: need(self.fy, "fy")?,
                    cx: need(self.cx, "cx")?,
                    cy: need(self.cy, "cy")?,
                    width: self.width.ok_or("pinhole camera needs `width`")?,
                    height: self.height.ok_or("pinhole camera needs `height`")?,
                    distortion,
                })
            }
            other => Err(format!("unknown camera model {other:?}; expected \"equirectangular\" or \"pinhole\"")),
        }
    }
}

fn check_pose_keys(pose: Option<&Value>, at: &str, problems: &mut Vec<Problem>) {
    if let Some(Value::Object(obj)) = pose {
        check_keys(obj, POSE_KEYS, true, at, problems);
        let quaternion = obj.contains_key("translation") || obj.contains_key("rotation_wxyz");
        if quaternion && obj.contains_key("matrix") {
            problems.push(
                Problem::in_file("manifest.json", "give either `translation` + `rotation_wxyz` or `matrix`, not both")
                    .at(at.to_string()),
            );
        }
    }
}

/// Reports unknown keys: all of them when `strict`, otherwise only those that look like a
/// misspelling of a known key.
fn check_keys(obj: &Map<String, Value>, known: &[&str], strict: bool, at: &str, problems: &mut Vec<Problem>) {
    for key in obj.keys() {
        if known.contains(&key.as_str()) {
            continue;
        }
        let nearest = known
            .iter()
            .map(|k| (strsim::damerau_levenshtein(&key.to_lowercase(), k), *k))
            .min()
            .filter(|(d, k)| *d <= 2.max(k.len() / 4) && *d < k.len());
        let message = match (nearest, strict) {
            (Some((_, k)), _) => format!("unknown key `{key}`; did you mean `{k}`?"),
            (None, true) => format!("unknown key `{key}`; expected one of {}", known.join(", ")),
            (None, false) => continue,
        };
        problems.push(Problem::in_file("manifest.json", message).at(at.to_string()));
    }
}

fn describe_serde_error(e: &serde_json::Error) -> String {
    let text = e.to_string();
    if text.contains("did not match any variant of untagged enum PoseEntry") {
        "a pose needs `translation` (3 numbers) with `rotation_wxyz` (4 numbers), or `matrix` (4 rows of 4 numbers)"
            .into()
    } else {
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{"version": 1, "units": "mm", "stations": [
        {"id": "s01", "cloud": "scans/s01.ply", "platform_height": 1.9,
         "pose": {"translation": [1000, 0, 0], "rotation_wxyz": [1, 0, 0, 0]},
         "images": [{"file": "p.jpg", "camera": {"model": "equirectangular"}}]},
        {"id": "s02", "cloud": "scans/s02.ply", "pose": {"matrix": [[1,0,0,5],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}}],
        "ground_truth": {"mesh": "gt.ply", "poses": {"s01": {"matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}}}}"#;

    #[test]
    fn parses_units_poses_and_metadata() {
        let m = Manifest::parse(GOOD.as_bytes()).expect("valid");
        assert_eq!(m.units, Units::Millimetres);
        assert_eq!(m.stations[0].metadata.get("platform_height"), Some(&serde_json::json!(1.9)));
        let pose = m.stations[0].pose.as_ref().expect("pose").to_pose(m.units.to_metres()).expect("rigid");
        assert_eq!(pose.translation(), [1.0, 0.0, 0.0]);
        let pose = m.stations[1].pose.as_ref().expect("pose").to_pose(m.units.to_metres()).expect("rigid");
        assert_eq!(pose.translation(), [0.005, 0.0, 0.0]);
    }

    #[test]
    fn misspelled_keys_name_the_nearest_valid_key() {
        let text = GOOD.replace("\"stations\"", "\"statoins\"");
        let err = Manifest::parse(text.as_bytes()).expect_err("must be refused").to_string();
        assert!(err.contains("did you mean `stations`"), "{err}");
        let text = GOOD
            .replace("rotation_wxyz", "rotaton_wxyz")
            .replace("\"cloud\": \"scans/s02.ply\"", "\"clowd\": \"scans/s02.ply\"");
        let err = Manifest::parse(text.as_bytes()).expect_err("must be refused").to_string();
        assert!(err.contains("stations[0].pose") && err.contains("did you mean `rotation_wxyz`"), "{err}");
        assert!(err.contains("stations[1]") && err.contains("did you mean `cloud`"), "{err}");
        // Keys far from every known one are kept as metadata.
        let text = GOOD.replace("platform_height", "operator_notes");
        let m = Manifest::parse(text.as_bytes()).expect("valid");
        assert!(m.stations[0].metadata.contains_key("operator_notes"));
    }

    #[test]
    fn not_json_names_the_line() {
        let err = Manifest::parse(b"{\n  \"version\": 1,\n  oops\n}").expect_err("must be refused").to_string();
        assert!(err.contains("not valid JSON") && err.contains("line 3"), "{err}");
    }

    #[test]
    fn semantic_problems_are_all_listed() {
        let text = r#"{"version": 2, "stations": [{"id": "a", "cloud": "a.ply"}, {"id": "a", "cloud": "b.ply",
            "images": [{"file": "x.png", "camera": {"model": "fisheye"}}]}]}"#;
        let FormatError::Invalid(problems) = Manifest::parse(text.as_bytes()).expect_err("must be refused") else {
            panic!("invalid")
        };
        assert_eq!(problems.len(), 3, "{problems:?}");
    }
}
