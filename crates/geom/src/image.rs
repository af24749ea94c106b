/// An 8-bit RGB picture, row-major: pixel `(col, row)` is `pixels[row * width + col]`.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[u8; 3]>,
}

impl RgbImage {
    /// The pixel at integer coordinates, `None` outside the picture.
    pub fn get(&self, col: i64, row: i64) -> Option<[u8; 3]> {
        if col < 0 || row < 0 || col >= self.width as i64 || row >= self.height as i64 {
            return None;
        }
        self.pixels.get(row as usize * self.width as usize + col as usize).copied()
    }
}
