//! Photos of a station: JPEG and PNG through the `image` crate (only those two codecs), decoded to
//! 8-bit RGB. Uploads are checked cheaply (the header's size, against the camera's declared size).

use crate::{FormatError, Problem};
pub use scanforge_geom::RgbImage;

/// Pixels above which an image is refused (a 2 GiB decode).
const MAX_PIXELS: u64 = 700_000_000;

fn reader(bytes: &[u8]) -> Result<image::ImageReader<std::io::Cursor<&[u8]>>, FormatError> {
    let r = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| FormatError::io("reading an image", e))?;
    match r.format() {
        Some(image::ImageFormat::Jpeg | image::ImageFormat::Png) => Ok(r),
        other => {
            Err(FormatError::invalid(Problem::new(format!("not a JPEG or PNG image (found {other:?})")).at("byte 0")))
        }
    }
}

/// Width and height from the header, without decoding the pixels.
pub fn image_size(bytes: &[u8]) -> Result<(u32, u32), FormatError> {
    reader(bytes)?
        .into_dimensions()
        .map_err(|e| FormatError::invalid(Problem::new(format!("unreadable image header: {e}"))))
}

/// The whole picture as RGB.
pub fn decode_rgb(bytes: &[u8]) -> Result<RgbImage, FormatError> {
    let (w, h) = image_size(bytes)?;
    if w as u64 * h as u64 > MAX_PIXELS {
        return Err(FormatError::TooLarge(Problem::new(format!("{w} × {h} pixels; the limit is {MAX_PIXELS}"))));
    }
    let img = reader(bytes)?
        .decode()
        .map_err(|e| FormatError::invalid(Problem::new(format!("the image does not decode: {e}"))))?
        .into_rgb8();
    let (width, height) = img.dimensions();
    Ok(RgbImage { width, height, pixels: img.pixels().map(|p| p.0).collect() })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(rel: &str) -> Vec<u8> {
        std::fs::read(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data").join(rel))
            .expect(rel)
    }

    #[test]
    fn the_kitti_camera_image_decodes_at_its_calibrated_size() {
        let png = data("kitti/000000/image_2.png");
        assert_eq!(image_size(&png).expect("header"), (1224, 370));
        let img = decode_rgb(&png).expect("decode");
        assert_eq!(img.pixels.len(), 1224 * 370);
        // A real street photo: many distinct colours, not a blank frame.
        let mut seen: Vec<[u8; 3]> = img.pixels.iter().step_by(97).copied().collect();
        seen.sort();
        seen.dedup();
        assert!(seen.len() > 1000, "{} distinct colours", seen.len());
    }

    #[test]
    fn the_pump_room_photo_inside_the_e57_decodes_at_its_declared_size() {
        let bytes = data("e57/pumpAVisualReferenceImage.e57");
        let mut reader = e57::E57Reader::new(std::io::Cursor::new(&bytes[..])).expect("e57");
        let images = reader.images();
        let visual = images[0].visual_reference.as_ref().expect("a visual reference image");
        let mut jpeg = Vec::new();
        reader.blob(&visual.blob.data, &mut jpeg).expect("blob");
        let img = decode_rgb(&jpeg).expect("decode");
        assert_eq!((img.width, img.height), (visual.properties.width, visual.properties.height));
        // A header cut short has no size (the JPEG decoder itself is lenient with cut bodies).
        assert!(image_size(&jpeg[..100]).is_err());
        assert!(decode_rgb(b"GIF89a....").expect_err("not jpeg/png").to_string().contains("not a JPEG or PNG"));
    }
}
