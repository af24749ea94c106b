//! Every cloud reader, chosen by content as an upload would be; the first byte picks the file name
//! the reader is told (some formats, KITTI and XYZ, have no magic bytes).
#![no_main]
use libfuzzer_sys::fuzz_target;
use scanforge_formats::{Limits, read_cloud_file};

const NAMES: [&str; 8] = ["a.ply", "a.las", "a.laz", "a.e57", "a.pcd", "a.xyz", "a.bin", "a.txt"];

fuzz_target!(|data: &[u8]| {
    contained_panics_are_not_crashes();
    let Some((pick, bytes)) = data.split_first() else { return };
    let limits = Limits { max_points_per_cloud: 5_000_000, ..Limits::default() };
    let _ = read_cloud_file(bytes, NAMES[usize::from(*pick) % NAMES.len()], &limits);
});

/// libfuzzer-sys aborts on every panic, even one the reader catches and reports as a corrupt file
/// (the `laz` decoder's, say). A silent hook keeps those from ending the run; a panic that escapes
/// the reader still reaches libfuzzer-sys's own `catch_unwind`, which aborts: that is a crash.
fn contained_panics_are_not_crashes() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| std::panic::set_hook(Box::new(|_| {})));
}
