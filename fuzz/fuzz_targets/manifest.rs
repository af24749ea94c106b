//! `manifest.json` parsing and its checks (poses, cameras, units, misspelled keys).
#![no_main]
use libfuzzer_sys::fuzz_target;
use scanforge_formats::Manifest;

fuzz_target!(|data: &[u8]| {
    if let Ok(manifest) = Manifest::parse(data) {
        for station in &manifest.stations {
            if let Some(pose) = &station.pose {
                let _ = pose.to_pose(1.0);
            }
            for image in &station.images {
                let _ = image.camera.to_camera();
            }
        }
    }
});
