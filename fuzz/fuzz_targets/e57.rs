//! The E57 reader past its page checksums: each input is cut to whole 1024-byte pages and resealed,
//! so mutations reach the XML parser and the compressed-vector decoder.
#![no_main]
use libfuzzer_sys::fuzz_target;
use scanforge_formats::Limits;
use scanforge_formats::e57::{read_e57, reseal};

fuzz_target!(|data: &[u8]| {
    contained_panics_are_not_crashes();
    let mut bytes = data[..data.len() / 1024 * 1024].to_vec();
    reseal(&mut bytes, 1024);
    let limits = Limits { max_points_per_cloud: 5_000_000, ..Limits::default() };
    let _ = read_e57(&bytes, &limits);
});

/// libfuzzer-sys aborts on every panic, even one the reader catches and reports as a corrupt file
/// (the `laz` decoder's, say). A silent hook keeps those from ending the run; a panic that escapes
/// the reader still reaches libfuzzer-sys's own `catch_unwind`, which aborts: that is a crash.
fn contained_panics_are_not_crashes() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| std::panic::set_hook(Box::new(|_| {})));
}
