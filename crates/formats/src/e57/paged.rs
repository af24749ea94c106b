//! The E57 physical layer (ASTM E2807 §8.2): the file is a run of pages of `page_size` bytes, each
//! ending in a CRC-32C of the rest of the page (stored big-endian). The logical byte stream is the
//! pages with their checksums cut out; binary sections are addressed by physical offset.
//!
//! Written here rather than taken from the `e57` crate because its paged reader is private and reads
//! a page at a time through `Read + Seek`; over bytes already in memory, a cursor that checks each
//! page once and copies whole runs is what the columnar decoder (`columns.rs`) needs.

use crate::{FormatError, Problem};

const CHECKSUM_BYTES: usize = 4;

/// The pages of an E57 file held in memory.
pub struct Pages<'a> {
    bytes: &'a [u8],
    page_size: usize,
    verified: Vec<bool>,
}

impl<'a> Pages<'a> {
    /// `page_size` as the file header gives it (1024 in every file seen).
    pub fn new(bytes: &'a [u8], page_size: u64) -> Result<Self, FormatError> {
        let page_size = usize::try_from(page_size).unwrap_or(0);
        if page_size <= CHECKSUM_BYTES || page_size > 1 << 20 {
            return Err(corrupt(format!("the page size {page_size} is not a valid E57 page size")));
        }
        if !bytes.len().is_multiple_of(page_size) {
            return Err(corrupt(format!(
                "the file is truncated: {} bytes is not a whole number of {page_size}-byte pages",
                bytes.len()
            )));
        }
        Ok(Pages { bytes, page_size, verified: vec![false; bytes.len() / page_size] })
    }

    fn payload(&self) -> usize {
        self.page_size - CHECKSUM_BYTES
    }

    /// The logical offset of a physical one (which must not point into a checksum).
    pub fn logical(&self, physical: u64) -> Result<u64, FormatError> {
        let page_size = self.page_size as u64;
        if physical >= self.bytes.len() as u64 || physical % page_size >= self.payload() as u64 {
            return Err(corrupt(format!("the binary offset {physical} lies outside the file's pages")));
        }
        Ok(physical - (physical / page_size) * CHECKSUM_BYTES as u64)
    }

    /// The payload of page `index`, its checksum checked the first time it is read.
    fn page(&mut self, index: usize) -> Result<&'a [u8], FormatError> {
        let start = index.saturating_mul(self.page_size);
        let Some(page) = self.bytes.get(start..start.saturating_add(self.page_size)) else {
            return Err(corrupt(format!("the file ends before page {index}")));
        };
        let (payload, stored) = page.split_at(self.payload());
        if !self.verified[index] {
            let computed = crc32c::crc32c(payload).to_be_bytes();
            if stored != computed {
                return Err(corrupt(format!("page {index} fails its checksum (at byte {start})")));
            }
            self.verified[index] = true;
        }
        Ok(payload)
    }
}

/// A read position in the logical stream.
pub struct Cursor<'p, 'a> {
    pages: &'p mut Pages<'a>,
    position: u64,
}

impl<'p, 'a> Cursor<'p, 'a> {
    pub fn at_physical(pages: &'p mut Pages<'a>, physical: u64) -> Result<Self, FormatError> {
        let position = pages.logical(physical)?;
        Ok(Cursor { pages, position })
    }

    pub fn position(&self) -> u64 {
        self.position
    }

    /// The logical offset of a physical one in the same file.
    pub fn logical_of(&self, physical: u64) -> Result<u64, FormatError> {
        self.pages.logical(physical)
    }

    pub fn seek(&mut self, logical: u64) {
        self.position = logical;
    }

    /// Appends the next `n` logical bytes to `out`.
    pub fn read_into(&mut self, n: usize, out: &mut Vec<u8>) -> Result<(), FormatError> {
        let payload = self.pages.payload() as u64;
        let mut left = n;
        while left > 0 {
            let index = usize::try_from(self.position / payload).unwrap_or(usize::MAX);
            let within = (self.position % payload) as usize;
            let page = self.pages.page(index)?;
            let run = left.min(page.len() - within);
            out.extend_from_slice(&page[within..within + run]);
            self.position += run as u64;
            left -= run;
        }
        Ok(())
    }

    pub fn read_array<const N: usize>(&mut self) -> Result<[u8; N], FormatError> {
        let mut out = Vec::with_capacity(N);
        self.read_into(N, &mut out)?;
        let mut array = [0; N];
        array.copy_from_slice(&out);
        Ok(array)
    }
}

/// Recomputes the checksum of every whole page of `bytes`. Only for fuzzing: it lets a mutated
/// file reach the decoder instead of stopping at the first page's checksum.
#[doc(hidden)]
pub fn reseal(bytes: &mut [u8], page_size: usize) {
    if page_size <= CHECKSUM_BYTES {
        return;
    }
    for page in bytes.chunks_exact_mut(page_size) {
        let (payload, stored) = page.split_at_mut(page_size - CHECKSUM_BYTES);
        stored.copy_from_slice(&crc32c::crc32c(payload).to_be_bytes());
    }
}

pub fn corrupt(message: impl Into<String>) -> FormatError {
    FormatError::invalid(Problem::new(format!("the E57 file is corrupt: {}", message.into())))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two 8-byte pages (4 payload bytes each) with correct checksums.
    fn two_pages(payload: [[u8; 4]; 2]) -> Vec<u8> {
        payload.iter().flat_map(|p| p.iter().copied().chain(crc32c::crc32c(p).to_be_bytes())).collect()
    }

    #[test]
    fn logical_reads_skip_the_checksums() {
        let bytes = two_pages([[1, 2, 3, 4], [5, 6, 7, 8]]);
        let mut pages = Pages::new(&bytes, 8).unwrap();
        let mut cursor = Cursor::at_physical(&mut pages, 2).unwrap();
        let mut out = Vec::new();
        cursor.read_into(4, &mut out).unwrap();
        assert_eq!(out, [3, 4, 5, 6]);
        assert_eq!(cursor.position(), 6);
    }

    #[test]
    fn a_bad_checksum_names_the_page_and_a_read_past_the_end_fails() {
        let mut bytes = two_pages([[1, 2, 3, 4], [5, 6, 7, 8]]);
        bytes[9] ^= 1;
        let mut pages = Pages::new(&bytes, 8).unwrap();
        let mut cursor = Cursor::at_physical(&mut pages, 0).unwrap();
        let error = cursor.read_into(6, &mut Vec::new()).unwrap_err().to_string();
        assert!(error.contains("page 1 fails its checksum"), "{error}");
        let good = two_pages([[1, 2, 3, 4], [5, 6, 7, 8]]);
        let mut pages = Pages::new(&good, 8).unwrap();
        let mut cursor = Cursor::at_physical(&mut pages, 4 + 4).unwrap();
        assert!(cursor.read_into(5, &mut Vec::new()).is_err());
        assert!(Pages::new(&good[..12], 8).is_err());
        assert!(Pages::new(&good, 8).unwrap().logical(5).is_err());
    }
}
