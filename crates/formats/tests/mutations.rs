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
