//! The E57 reader past its page checksums: each input is cut to whole 1024-byte pages and resealed,
//! so mutations reach the XML parser and the compressed-vector decoder.
#![no_main]
use libfuzzer_sys::fuzz_target;
use scanforge_formats::Limits;
use scanforge_formats::e57::{read_e57, reseal};

fuzz_target!(|data: &[u8]| {
    let mut bytes = data[..data.len() / 1024 * 1024].to_vec();
    reseal(&mut bytes, 1024);
    let limits = Limits { max_points_per_cloud: 5_000_000, ..Limits::default() };
    let _ = read_e57(&bytes, &limits);
});
