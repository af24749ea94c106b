//! E57 compressed vectors (ASTM E2807 §9.7–9.9), decoded a whole field at a time: the section
//! header, then packets; each data packet carries one buffer per prototype field, and a field's
//! buffers laid end to end are its values, bit-packed little-endian (floats as 32 or 64 bits,
//! integers as `ilog2(max − min) + 1` bits above `min`).
//!
//! Written by hand because the `e57` crate decodes point by point (a `Vec` and a `VecDeque` entry
//! per value), which measured 0.5–0.75× the speed of libE57Format through pye57 on the real files;
//! decoding columns turns that into a few tight loops. The crate still parses the XML, and its
//! point reader is the oracle this decoder is tested against (`tests/e57_columns.rs`).

use super::paged::{Cursor, Pages, corrupt};
use crate::FormatError;
use e57::{PointCloud, RecordDataType};

const SECTION_HEADER_BYTES: usize = 32;
const DATA_PACKET: u8 = 1;
const INDEX_PACKET: u8 = 0;
const EMPTY_PACKET: u8 = 2;
/// Bytes read past a value by the unaligned bit reader.
const READ_AHEAD: usize = 16;

/// One decoded prototype field: `values[i]` is point `i`'s value, scaled integers already scaled.
pub type Column = Vec<f64>;

/// Every field of `pc`'s prototype as a column of `pc.records` values, in prototype order.
pub fn decode(pages: &mut Pages, pc: &PointCloud) -> Result<Vec<Column>, FormatError> {
    let records = usize::try_from(pc.records).map_err(|_| corrupt("the point count does not fit in memory"))?;
    let widths = pc.prototype.iter().map(|r| bit_width(&r.data_type)).collect::<Result<Vec<_>, _>>()?;
    let streams = read_streams(pages, pc, records, &widths)?;
    use rayon::prelude::*;
    Ok(pc
        .prototype
        .par_iter()
        .zip(streams.into_par_iter())
        .zip(widths.par_iter())
        .map(|((record, stream), &width)| unpack(&stream, width, records, &record.data_type))
        .collect())
}

/// Bits per value of a field (0 for an integer whose minimum equals its maximum: every value is
/// the minimum and nothing is stored).
fn bit_width(data_type: &RecordDataType) -> Result<usize, FormatError> {
    match *data_type {
        RecordDataType::Single { .. } => Ok(32),
        RecordDataType::Double { .. } => Ok(64),
        RecordDataType::ScaledInteger { min, max, .. } | RecordDataType::Integer { min, max } => {
            let range = i128::from(max) - i128::from(min);
            match range {
                r if r < 0 => Err(corrupt(format!("a field's minimum {min} is above its maximum {max}"))),
                0 => Ok(0),
                r => Ok(r.ilog2() as usize + 1),
            }
        }
    }
}

/// Each field's bytestream, gathered from the data packets until every field holds `records`
/// values. The allocation is bounded by the section's own length, never by the declared count alone.
fn read_streams(
    pages: &mut Pages,
    pc: &PointCloud,
    records: usize,
    widths: &[usize],
) -> Result<Vec<Vec<u8>>, FormatError> {
    let needed: Vec<usize> = widths.iter().map(|w| (records as u128 * *w as u128).div_ceil(8)).map(to_usize).collect();
    let mut cursor = Cursor::at_physical(pages, pc.file_offset)?;
    let section_start = cursor.position();
    let header: [u8; SECTION_HEADER_BYTES] = cursor.read_array()?;
    if header[0] != 1 {
        return Err(corrupt(format!("the compressed vector at byte {} has no section header", pc.file_offset)));
    }
    let section_length = u64::from_le_bytes(header[8..16].try_into().unwrap_or_default());
    let data_offset = u64::from_le_bytes(header[16..24].try_into().unwrap_or_default());
    let section_end = section_start.saturating_add(section_length);
    let total_needed = needed.iter().fold(0u128, |sum, n| sum + *n as u128);
    if total_needed > u128::from(section_length) {
        return Err(corrupt(format!(
            "a scan declares {records} points, {total_needed} bytes of values, but its section holds {section_length} bytes"
        )));
    }
    let data_start = cursor.logical_of(data_offset)?;
    cursor.seek(data_start);
    let mut streams: Vec<Vec<u8>> = needed.iter().map(|n| Vec::with_capacity(n + READ_AHEAD)).collect();
    let mut sizes = vec![0usize; widths.len()];
    while streams.iter().zip(&needed).any(|(s, n)| s.len() < *n) {
        let start = cursor.position();
        if start + 4 > section_end {
            return Err(corrupt(format!(
                "a scan's data ends after {} of its {records} points",
                complete(&streams, widths)
            )));
        }
        let [kind, _flags, l0, l1] = cursor.read_array()?;
        let length = u64::from(u16::from_le_bytes([l0, l1])) + 1;
        if !length.is_multiple_of(4) || start + length > section_end {
            return Err(corrupt(format!("a packet at logical byte {start} has a bad length {length}")));
        }
        match kind {
            DATA_PACKET => {
                let count = usize::from(u16::from_le_bytes(cursor.read_array()?));
                if count != widths.len() {
                    return Err(corrupt(format!("a data packet has {count} bytestreams for {} fields", widths.len())));
                }
                for size in sizes.iter_mut() {
                    *size = usize::from(u16::from_le_bytes(cursor.read_array()?));
                }
                let body = 6 + 2 * count as u64 + sizes.iter().sum::<usize>() as u64;
                if body > length {
                    return Err(corrupt(format!("a data packet at logical byte {start} overruns its length")));
                }
                for (stream, size) in streams.iter_mut().zip(&sizes) {
                    cursor.read_into(*size, stream)?;
                }
            }
            INDEX_PACKET | EMPTY_PACKET => {}
            other => return Err(corrupt(format!("unknown packet type {other} at logical byte {start}"))),
        }
        cursor.seek(start + length);
    }
    for stream in &mut streams {
        stream.extend_from_slice(&[0; READ_AHEAD]);
    }
    Ok(streams)
}

fn to_usize(n: u128) -> usize {
    usize::try_from(n).unwrap_or(usize::MAX)
}

/// Points every stream already covers (for the truncation message).
fn complete(streams: &[Vec<u8>], widths: &[usize]) -> usize {
    streams.iter().zip(widths).filter(|(_, w)| **w > 0).map(|(s, w)| s.len() * 8 / w).min().unwrap_or(0)
}

/// Decodes `records` values of `width` bits each from `stream`.
fn unpack(stream: &[u8], width: usize, records: usize, data_type: &RecordDataType) -> Column {
    match *data_type {
        RecordDataType::Double { .. } => {
            stream.chunks_exact(8).take(records).map(|b| f64::from_le_bytes(b.try_into().unwrap_or_default())).collect()
        }
        RecordDataType::Single { .. } => stream
            .chunks_exact(4)
            .take(records)
            .map(|b| f64::from(f32::from_le_bytes(b.try_into().unwrap_or_default())))
            .collect(),
        RecordDataType::ScaledInteger { min, scale, offset, .. } => {
            integers(stream, width, records, min).map(|i| i as f64 * scale + offset).collect()
        }
        RecordDataType::Integer { min, .. } => integers(stream, width, records, min).map(|i| i as f64).collect(),
    }
}

/// The integers `min + bits` of a bit-packed stream (E57 §9.9: least significant bit first). The
/// stream ends in `READ_AHEAD` zero bytes, so each value is one unaligned 16-byte load.
fn integers(stream: &[u8], width: usize, records: usize, min: i64) -> impl Iterator<Item = i64> + '_ {
    let mask = if width >= 64 { u64::MAX } else { (1u64 << width) - 1 };
    (0..records).map(move |i| {
        if width == 0 {
            return min;
        }
        let bit = i * width;
        let byte = bit / 8;
        let window: [u8; READ_AHEAD] =
            stream.get(byte..byte + READ_AHEAD).and_then(|w| w.try_into().ok()).unwrap_or_default();
        let raw = (u128::from_le_bytes(window) >> (bit % 8)) as u64 & mask;
        (i128::from(raw) + i128::from(min)) as i64
    })
}
