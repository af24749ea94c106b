/// Caps on what an upload may make us decompress and allocate. The defaults fit a 24 GiB machine
/// and a large building survey while stopping zip bombs and lying headers.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Limits {
    /// Entries in one archive.
    pub max_entries: usize,
    /// Bytes one entry may decompress to.
    pub max_entry_bytes: u64,
    /// Bytes all entries together may decompress to.
    pub max_total_bytes: u64,
    /// Decompressed-to-compressed ratio beyond which an entry of more than `ratio_floor_bytes` is
    /// refused as a bomb (real scan data compresses 2–10×).
    pub max_ratio: f64,
    pub ratio_floor_bytes: u64,
    /// Points one cloud may declare.
    pub max_points_per_cloud: u64,
    /// Bytes of a PLY header (before `end_header`).
    pub max_header_bytes: usize,
    /// Bytes of `manifest.json`.
    pub max_manifest_bytes: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_entries: 10_000,
            max_entry_bytes: 4 << 30,
            max_total_bytes: 12 << 30,
            max_ratio: 200.0,
            ratio_floor_bytes: 1 << 20,
            max_points_per_cloud: 400_000_000,
            max_header_bytes: 64 << 10,
            max_manifest_bytes: 4 << 20,
        }
    }
}
