use crate::{Mesh, Point3, PointCloud, Pose};
use std::collections::BTreeMap;

/// A camera's projection model (see `shared/design/scan-archive.md`).
#[derive(Debug, Clone, PartialEq)]
pub enum Camera {
    /// A full panorama: row from inclination, column from azimuth (upsampling paper, Eq. 1–2).
    Equirectangular,
    /// OpenCV pinhole, with optional `[k1, k2, p1, p2, k3]` distortion.
    Pinhole { fx: f64, fy: f64, cx: f64, cy: f64, width: u32, height: u32, distortion: [f64; 5] },
    /// E57 spherical image: rows and columns at fixed angular steps (radians per pixel).
    Spherical { width: u32, height: u32, pixel_width: f64, pixel_height: f64 },
    /// E57 cylindrical image.
    Cylindrical { width: u32, height: u32, radius: f64, principal_y: f64, pixel_width: f64, pixel_height: f64 },
    /// A photo for reference only: no projection is known.
    VisualReference { width: u32, height: u32 },
}

impl Camera {
    /// The model's name, as `inspect` reports it.
    pub fn kind(&self) -> &'static str {
        match self {
            Camera::Equirectangular => "equirectangular",
            Camera::Pinhole { .. } => "pinhole",
            Camera::Spherical { .. } => "spherical",
            Camera::Cylindrical { .. } => "cylindrical",
            Camera::VisualReference { .. } => "visual",
        }
    }
}

/// A photo taken at a station; its pose maps the camera frame into the station's sensor frame.
#[derive(Debug, Clone, PartialEq)]
pub struct StationImage {
    /// Path inside the archive.
    pub file: String,
    pub camera: Camera,
    pub pose: Pose,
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
