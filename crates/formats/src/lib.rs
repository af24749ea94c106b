//! Readers and writers of scan files, and the scan archive (`shared/design/scan-archive.md`):
//! bytes in, `scanforge_geom` types out, every problem reported with the file, the place and what
//! was expected.

mod archive;
mod detect;
pub mod e57;
mod error;
pub mod glb;
pub mod images;
pub mod inspect;
pub mod kitti;
mod kitti_archive;
pub mod las;
mod limits;
pub(crate) mod load;
mod manifest;
pub mod pcd;
pub mod ply;
pub mod writers;
pub mod xyz;

pub use archive::Archive;
pub use detect::{CloudFormat, detect_cloud_format};
pub use error::{FormatError, Problem};
pub use kitti_archive::{Hold, kitti_archive};
pub use limits::Limits;
pub use load::{LoadMode, LoadReport, load_survey, read_cloud_file};
pub use manifest::{Manifest, Units};
