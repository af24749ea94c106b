use crate::{Camera, Mesh, Pixels, Point3, PointCloud, Pose};
use std::collections::BTreeMap;

/// A photo taken at a station; its pose maps the camera frame into the station's sensor frame.
#[derive(Debug, Clone, PartialEq)]
pub struct StationImage {
    /// Path inside the archive.
    pub file: String,
    pub camera: Camera,
    pub pose: Pose,
    /// The picture, when the loader was asked for pixels (`LoadMode::WithImages`); decoded when a
    /// stage asks.
    pub pixels: Option<Pixels>,
}

/// One scan position: a cloud in the sensor frame and the pose into the world.
#[derive(Debug, Clone, PartialEq)]
pub struct Station {
    pub id: String,
    /// Points in the station's sensor frame, in metres.
    pub cloud: PointCloud,
    /// Sensor → world; identity when the archive gave none.
    pub pose: Pose,
    pub images: Vec<StationImage>,
    /// Keys the reader does not interpret (e.g. `platform_height`), kept as given.
    pub metadata: BTreeMap<String, serde_json::Value>,
}

/// What the archive says the truth is, when it knows.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GroundTruth {
    pub mesh: Option<Mesh>,
    pub points: Option<Vec<Point3>>,
    pub poses: BTreeMap<String, Pose>,
}

impl GroundTruth {
    pub fn is_empty(&self) -> bool {
        self.mesh.is_none() && self.points.is_none() && self.poses.is_empty()
    }
}

/// A whole upload: every station of one site, plus ground truth when present.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Survey {
    pub name: Option<String>,
    pub stations: Vec<Station>,
    pub ground_truth: GroundTruth,
}

impl Survey {
    pub fn point_count(&self) -> usize {
        self.stations.iter().map(|s| s.cloud.len()).sum()
    }
}
