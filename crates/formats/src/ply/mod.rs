//! PLY (Turk's polygon file format): ascii and binary of both endiannesses, any numeric property
//! types, extra elements and properties skipped (the Stanford scans' `range_grid`, `obj_info`).
//!
//! Written by hand rather than on `ply-rs-bw`: that crate decodes every vertex into a map of
//! properties, allocates what the header claims before it has seen the bytes, and reports no
//! position on errors. Here each vertex property is decoded straight into its column, counts are
//! checked against the bytes actually present before anything is reserved, and every error names
//! the line or byte offset.

mod header;
mod read;
mod write;

pub use header::{Encoding, Header, ScalarType, parse_header};
pub use read::{PlyData, read_ply};
pub use write::{write_cloud, write_mesh};
