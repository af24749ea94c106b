use std::sync::Arc;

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

/// Decodes a photo when a stage asks for it (`formats` reads it from the archive then, so the
/// archive must stay on disk while the survey is in use).
pub trait PixelSource: Send + Sync {
    fn decode(&self) -> Result<RgbImage, String>;
}

/// A photo's pixels: decoded already, or deferred until a stage needs them, so a survey of many
/// panoramas holds one decoded picture at a time, not all of them.
#[derive(Clone)]
pub enum Pixels {
    Decoded(Arc<RgbImage>),
    Deferred(Arc<dyn PixelSource>),
}

impl Pixels {
    /// The picture, decoding it now if it was deferred; the message says why it cannot be read.
    pub fn get(&self) -> Result<Arc<RgbImage>, String> {
        match self {
            Pixels::Decoded(image) => Ok(image.clone()),
            Pixels::Deferred(source) => source.decode().map(Arc::new),
        }
    }
}

impl std::fmt::Debug for Pixels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Pixels::Decoded(image) => write!(f, "Decoded({} × {})", image.width, image.height),
            Pixels::Deferred(_) => write!(f, "Deferred"),
        }
    }
}

impl PartialEq for Pixels {
    /// The same picture: the same decoded pixels, or the same deferred source.
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (Pixels::Decoded(a), Pixels::Decoded(b)) => a == b,
            (Pixels::Deferred(a), Pixels::Deferred(b)) => Arc::ptr_eq(a, b),
            _ => false,
        }
    }
}
