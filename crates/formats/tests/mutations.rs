//! Mutation fuzzing of the readers over real files from `shared/data/`: seeded bit flips, byte
//! overwrites, truncations and splices. Every mutant must come back as a cloud or as an error,
//! never a panic, and quickly. (Seeds are fixed, so a failure reproduces; a found crasher
//! becomes a case here.)

use scanforge_formats::{Limits, read_cloud_file};
use std::path::Path;
use std::time::{Duration, Instant};

fn data(rel: &str) -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data").join(rel)).expect(rel)
}

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn mutate(seed: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut bytes = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        match rng.below(5) {
            0 => {
                let i = rng.below(bytes.len());
                bytes[i] ^= 1 << rng.below(8);
            }
            1 => {
                let i = rng.below(bytes.len());
                bytes[i] = [0, 0xff, 0x7f, 0x80, b'9', b'-'][rng.below(6)];
            }
            2 => bytes.truncate(rng.below(bytes.len())),
            3 => {
                // Splice a run of the file elsewhere (duplicated headers, shifted sections).
                let (a, len) = (rng.below(bytes.len()), 1 + rng.below(64));
                let run: Vec<u8> = bytes[a..(a + len).min(bytes.len())].to_vec();
                let at = rng.below(bytes.len());
                bytes.splice(at..at, run);
            }
            _ => {
                // Large numbers where counts and sizes live (near the start).
                let i = rng.below(bytes.len().min(2048));
                let n = 4.min(bytes.len() - i);
                bytes[i..i + n].fill(0xff);
            }
        }
        if bytes.is_empty() {
            break;
        }
    }
    bytes
}

fn survive(name: &str, seed: &[u8], runs: usize) {
    let limits = Limits { max_points_per_cloud: 5_000_000, ..Limits::default() };
    let mut rng = Rng(0x5eed ^ seed.len() as u64);
    let (mut ok, mut refused) = (0, 0);
    for run in 0..runs {
        let mutant = mutate(seed, &mut rng);
        let started = Instant::now();
        let outcome = std::panic::catch_unwind(|| read_cloud_file(&mutant, name, &limits).map(|(c, _)| c.len()));
        let took = started.elapsed();
        match outcome {
            Ok(Ok(_)) => ok += 1,
            Ok(Err(e)) => {
                assert!(!e.to_string().is_empty());
                refused += 1;
            }
            Err(_) => panic!("{name}: mutant {run} made a reader panic"),
        }
        assert!(took < Duration::from_secs(5), "{name}: mutant {run} took {took:?}");
    }
    eprintln!("{name}: {runs} mutants, {ok} read, {refused} refused with an error");
}

#[test]
fn ply_ascii_and_binary_mutants() {
    let ascii = data("bunny/bun090.ply");
    survive("bun090.ply", &ascii[..ascii.len().min(200_000)], 300);
    let (cloud, _) = read_cloud_file(&ascii, "bun090.ply", &Limits::default()).expect("real file");
    let mut binary = Vec::new();
    scanforge_formats::ply::write_cloud(&cloud, &mut binary).expect("write");
    survive("binary.ply", &binary[..binary.len().min(100_000)], 300);
}

/// Crashers that `scripts/fuzz` found, kept as cases: what each did, and its fuzz input in hex
/// (the first byte picked the file name, as in `fuzz/fuzz_targets/cloud.rs`; both were `a.laz`).
#[test]
fn fuzz_crashers_are_refused_with_an_error() {
    let crashers: [(&str, &[&str], &str); 4] = [
        (
            "a pine.laz mutant whose chunk table claims a chunk of 2^63 points: laz's parallel decoder \
             panicked with a capacity overflow while the reader was being opened",
            &[
                "024c415346000000003222bd161b2ce91117a36317dd3dd8700102080000000000000000000000000000000000000000",
                "0000000000000000000000725d61732052207061636b6167650000000000000000000000000000000000000000e307e3",
                "0041010000010000008014007b2001007b20010000000000000000000000000000000043002deb1ce2361a3f2d431ceb",
                "e23e1a3f2d431cebe2361a3f020030ff21fdf3bfeaff3f3d0ad7f3bf07b07dc85bccae320000003ee8d9f33f020021fd",
                "ff38f3bfc447a13d0ad7f33feaff3f3d0ad7f3bfc960fe0a99ef334007b07dc85baeccbfbbaa6c61737a697020656e63",
                "6f6465640000bc5628006279206c61737a6970206f667453204c416f6f6c732028313930343034290000020000000100",
                "00000000003d000000000000000000000000000000000000000000000000000000000002000000000000800000000000",
                "000000000000000000000000000000000000000000000000800000000000000000000000000000000000000000000000",
                "000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000",
                "000000000000100000000000000000000000000000000000000000000000000000000000000000000000000000000000",
                "00000000000000000000000000000000667453204c416f6f6c7320283139303430342900000200000003041100000000",
                "00003d0000000000000000000000000000030000000000000000000000000000000e00",
            ],
            "(corrupt LAZ)",
        ),
        (
            "a pine.laz mutant whose laszip VLR describes 0-byte points: laz's parallel decoder \
             divided by zero",
            &[
                "024c415346000000003222bd161b2ce91117a36317dd3dd8700102080000000000000000000000000000000000000000",
                "0000000000000000000000725d61732052207061636b6167650000000000000000000000000000000000000000e307e3",
                "0041010000010000008014007b0000000000010000000000000000000000000000000043002deb1ce2361a3f2d431ceb",
                "e23e1a3f2d431cebe2361a3f020030ff21fdf3bfeaff3f3d0ad7f3bf07b07dc85bccae320000003ee8d9f33f020021fd",
                "ff38f3bfc447a13d0ad7f33feaff3f3d0ad7f3bfc960fe0a99ef334007b07dc85baeccbfbbaa6c61737a697020656e63",
                "6f6465640000bc5628006279206c61737a6970206f667453204c416f6f6c732028313930343034290000020000000304",
                "010000000000000000000000000000000000000000000000000000000000000000000002000000000000800000000000",
                "000000000000000000000000000000000000000000000000800000000000000000000000000000000000000000000000",
                "0000000000000000000000000000de0000000000000000000000000000000000706978656c5769647468000000000000",
                "000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000",
                "00410000006f6c73202831393034303429000002000000030401000000000000000000000000000000000000e8000000",
                "000000000000000000000000020000000000008000000000000000000000000000000000000000000000000000000000",
                "008000000000000000000000000000000000000000000000000000000000000000000080000000000000000000000000",
                "0000000000000000000000000000000000000000001704000000000000000e00",
            ],
            "describes 0-byte points",
        ),
        (
            "a pine.laz mutant with a corrupt compressed stream: laz's arithmetic decoder indexes out of \
             bounds; contained (no check can see this before decoding), reported as a corrupt stream",
            &[
                "024c415346000008003222bd161b2ce91117a36317dd3dd8700102040200000000000000000000000000000000000000",
                "0000000000000000000000726c61732052207061636b6167650000000000000000000000000000000000000000e307e3",
                "0041010000010000008014007b2001007b200100000000000000000000000000000000002d431cebe2361a3f2d437a4d",
                "696e696d756d1cebe2361a3f020030ff21fdf3bfeabf3f3d0ad7f3bf07b05dc85baeccbfd6a3403ee8d9f33f020030ff",
                "21fdf3bfc447a13d0ad7f33feaff3f3d0ad7f3bfc960fe0a99ef364007b07dc85baeccbfbbaa6c61737a697020656e63",
                "6f6465640000bc5628006279206c61737a6970206f66204c4153746f6f6c7320283a3830383038290000020000000304",
                "0100008000000000000000ffffffffffffffffffffffffffffff01000600140002009c01000000000000002ca58fc664",
                "c47799fedb244d8dde3693cd7a69877f7a56a887a180b2e952310d18010c000000000000000000000040000000000000",
                "00000000000000000000000000000000000000000000000000000000000000000108000000ffffffffffffffffffffff",
                "ffffff01000600140002009c01000000000000002c800a656c656d656e742076657274657820330d0d73400000000065",
                "002a00000000000000616f20",
            ],
            "LAZ",
        ),
        (
            "a 460-byte LAZ whose chunk table claims gigabytes of compressed chunks: laz's parallel \
             decoder zeroed a buffer that size until memory ran out (libFuzzer: out-of-memory)",
            &[
                "024c415346000000003222bd161b2ce91117a36317dd3dd8700102040200000000000000000000040000000100000000",
                "0000000000410000000000726c61732052207061636b6167650000000000000000000000000000000000000000e307e3",
                "004101000001000000801400b900000000000000000000000000000000000000000000002d431cebe2391a3f2d437a4d",
                "696e696d756d1cebe2361a3f020030ff21fdf3bfeabf3f3d0ad7f3bf07b05dc85baeccbfd6a3403ee8d9f33f020030ff",
                "21fdf3bfc447a13d0ad7f33feaff3f3d0ad7f3bfc960fe0a99ef364007b07dc85baeccbfbbaa6c61737a697020656e63",
                "6f6465640000bc5628006279206c61737a6970206f66204c4153746f6f6c7320283a3830383038290000020000000304",
                "01001b8000000500000000ffffffffffffffffffffffffffffff01000600140002009c01000000000000002ca58fc664",
                "c47799fedb244d7a8d8735cd9369de7f7a56a887a180b2e952310d18010c000000000000000000000000000000000000",
                "0a00000000000000000000000000000000000000000000000000000000000000011100000000000000fd7f0022000009",
                "7b002000200100007800000000000020000000000000000000616f20",
            ],
            "more than this 459-byte file",
        ),
    ];
    for (what, hex, expected) in crashers {
        let hex = hex.concat();
        let bytes: Vec<u8> =
            (0..hex.len() / 2).map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).expect("hex")).collect();
        let outcome = std::panic::catch_unwind(|| read_cloud_file(&bytes[1..], "a.laz", &Limits::default()));
        let error = outcome.unwrap_or_else(|_| panic!("panicked: {what}")).expect_err(what).to_string();
        assert!(error.contains(expected), "{what}: {error}");
    }
}

#[test]
fn laz_mutants() {
    survive("pine.laz", &data("laz/pine.laz"), 150);
}

#[test]
fn e57_mutants() {
    for file in [
        "e57/cryinc_tiny_pc_and_images.e57",
        "e57/cryinc_tinyCartesianFloatRgb.e57",
        "e57/cryinc_tiny_spherical.e57",
        "e57/testWithNormals.e57",
    ] {
        survive(file, &data(file), 150);
    }
}

/// Mutants with their page checksums recomputed, so they get past the first page and reach the
/// XML parser and the compressed-vector decoder.
#[test]
fn resealed_e57_mutants_reach_the_decoder() {
    let limits = Limits { max_points_per_cloud: 5_000_000, ..Limits::default() };
    for file in ["e57/cryinc_tiny_pc_and_images.e57", "e57/cryinc_tiny_spherical.e57", "e57/cryinc_bunnyInt19.e57"] {
        let seed = data(file);
        let mut rng = Rng(0xe57 ^ seed.len() as u64);
        let (mut read, mut refused) = (0, 0);
        for run in 0..200 {
            let mut mutant = seed.clone();
            for _ in 0..1 + rng.below(3) {
                // In-place changes only, so the pages stay whole: bit flips and overwrites, biased
                // to the binary sections' headers and the XML at the end.
                let i = rng.below(mutant.len());
                match rng.below(3) {
                    0 => mutant[i] ^= 1 << rng.below(8),
                    1 => mutant[i] = [0, 0xff, 0x7f, 0x80, b'9', b'-'][rng.below(6)],
                    _ => {
                        let n = 4.min(mutant.len() - i);
                        mutant[i..i + n].fill(0xff);
                    }
                }
            }
            scanforge_formats::e57::reseal(&mut mutant, 1024);
            let started = Instant::now();
            let outcome = std::panic::catch_unwind(|| scanforge_formats::e57::read_e57(&mutant, &limits).map(|_| ()));
            match outcome {
                Ok(Ok(())) => read += 1,
                Ok(Err(e)) => {
                    assert!(!e.to_string().is_empty());
                    refused += 1;
                }
                Err(_) => panic!("{file}: resealed mutant {run} made the reader panic"),
            }
            assert!(started.elapsed() < Duration::from_secs(5), "{file}: resealed mutant {run} was slow");
        }
        eprintln!("{file}: 200 resealed mutants, {read} read, {refused} refused");
        // Most in-place changes land in point data and still read; some must be refused.
        assert!(read > 0 && refused > 0, "{file}: {read} read, {refused} refused");
    }
}

#[test]
fn kitti_and_xyz_mutants() {
    let kitti = data("kitti/000000/velodyne.bin");
    survive("000000.bin", &kitti[..16 * 4000], 300);
    survive("points.xyz", b"# x y z r g b\n1.0 2.0 3.0 255 0 0\n4.5 -6 7e2 0 255 0\n-1 -2 -3 0 0 255\n", 300);
}

#[test]
fn pcd_mutants() {
    // No PCD ships in shared/data: a binary PCD of the real bun090 points, with VIEWPOINT.
    let (cloud, _) = read_cloud_file(&data("bunny/bun090.ply"), "bun090.ply", &Limits::default()).expect("real file");
    let n = cloud.len().min(3000);
    let mut pcd = format!("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n").into_bytes();
    for p in &cloud.positions[..n] {
        for v in p {
            pcd.extend_from_slice(&(*v as f32).to_le_bytes());
        }
    }
    let (back, _) = read_cloud_file(&pcd, "bun090.pcd", &Limits::default()).expect("the unmutated PCD reads");
    assert_eq!(back.len(), n);
    survive("bun090.pcd", &pcd, 300);
}
