//! Depth images (`16UC1`, millimetres, little-endian, 0 = no reading).

use deixis_runtime::Incoming;
use deixis_schemas::{streams, CameraImage, CompressedImage};

/// The depth image of a `camera/<id>/depth` message (raw `16UC1`) or a
/// `camera/<id>/compressed_depth` one (RVL, decoded to the same `16UC1` image), with the
/// reason when it does not decode.
pub fn depth_image(input: &Incoming) -> Result<CameraImage, String> {
    if streams::CAMERA_COMPRESSED_DEPTH
        .id_of(&input.stream)
        .is_some()
    {
        let frame: CompressedImage = input.decode().map_err(|e| e.to_string())?;
        deixis_video::rvl::decompress(&frame).map_err(|e| e.to_string())
    } else {
        input.decode().map_err(|e| e.to_string())
    }
}

/// A borrowed view of a depth image.
#[derive(Clone, Copy, Debug)]
pub struct DepthView<'a> {
    data: &'a [u8],
    width: usize,
    height: usize,
}

impl<'a> DepthView<'a> {
    /// A view of `image`, if it is a well-formed `16UC1` image.
    pub fn new(image: &'a CameraImage) -> Result<Self, String> {
        if image.encoding != "16UC1" {
            return Err(format!(
                "depth image {} has encoding {}, not 16UC1",
                image.frame_id, image.encoding
            ));
        }
        let (width, height) = (image.width as usize, image.height as usize);
        if image.step as usize != width * 2 || image.data.len() != width * height * 2 {
            return Err(format!(
                "depth image {} is {} bytes, not {width} x {height} x 2",
                image.frame_id,
                image.data.len()
            ));
        }
        Ok(Self {
            data: &image.data,
            width,
            height,
        })
    }

    /// Width and height in pixels.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Depth at a pixel in metres (None: no reading or outside).
    pub fn at(&self, x: usize, y: usize) -> Option<f64> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = (y * self.width + x) * 2;
        let mm = u16::from_le_bytes([self.data[i], self.data[i + 1]]);
        (mm > 0).then(|| f64::from(mm) / 1000.0)
    }

    /// The nearest reading within `radius` pixels of (u, v): a landmark's pixel may fall just
    /// off a thin finger, onto what lies behind it.
    pub fn nearest_around(&self, u: f64, v: f64, radius: i64) -> Option<f64> {
        let (cx, cy) = (u.floor() as i64, v.floor() as i64);
        let mut best: Option<f64> = None;
        for y in cy - radius..=cy + radius {
            for x in cx - radius..=cx + radius {
                if x < 0 || y < 0 {
                    continue;
                }
                if let Some(d) = self.at(x as usize, y as usize) {
                    if best.is_none_or(|b| d < b) {
                        best = Some(d);
                    }
                }
            }
        }
        best
    }
}
