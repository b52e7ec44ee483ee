//! Images for prompts: the latest BEV crop and a bounded ring of recent camera frames by sequence
//! number (a candidate's birth view is looked up by its `birth_frame_seq`), each turned into a PNG
//! data URI once, on first use, and cached.
//!
//! Camera frames are reduced on arrival to fit the 224×224 ego-image resolution of IntentNav
//! (Table C.2; nearest-neighbour), which keeps the ring small and the encoding cheap.

use std::collections::VecDeque;
use std::sync::{Arc, OnceLock};

use base64::Engine as _;

/// Largest side of a stored camera frame (Table C.2 ego image resolution).
pub const EGO_SIDE_PX: u32 = 224;

/// Why an image was not stored.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ImageError {
    /// Zero width or height, or a stride shorter than a row.
    #[error("bad geometry {width}x{height}, stride {stride}")]
    Geometry {
        width: u32,
        height: u32,
        stride: u32,
    },
    /// Fewer bytes than the geometry promises.
    #[error("payload of {got} bytes, expected {expected}")]
    Short { got: usize, expected: usize },
}

/// A packed RGB image with its PNG data URI made on first use.
#[derive(Debug)]
pub struct Image {
    pub seq: u64,
    pub width: u32,
    pub height: u32,
    /// `width · height · 3` bytes, row 0 at the top.
    pub rgb: Vec<u8>,
    uri: OnceLock<Arc<str>>,
}

impl Image {
    /// Copies (and, when `max_side` is smaller than the image, shrinks) a strided RGB payload.
    pub fn from_strided(
        seq: u64,
        width: u32,
        height: u32,
        stride: u32,
        data: &[u8],
        max_side: u32,
    ) -> Result<Self, ImageError> {
        if width == 0 || height == 0 || (stride as u64) < width as u64 * 3 {
            return Err(ImageError::Geometry {
                width,
                height,
                stride,
            });
        }
        let expected = stride as usize * height as usize;
        if data.len() < expected {
            return Err(ImageError::Short {
                got: data.len(),
                expected,
            });
        }
        let scale = (width.max(height) as f32 / max_side.max(1) as f32).max(1.0);
        let (w, h) = (
            ((width as f32 / scale).round() as u32).max(1),
            ((height as f32 / scale).round() as u32).max(1),
        );
        let mut rgb = Vec::with_capacity(w as usize * h as usize * 3);
        for y in 0..h {
            let sy = ((y as f32 * scale) as u32).min(height - 1) as usize;
            let row = &data[sy * stride as usize..];
            for x in 0..w {
                let sx = ((x as f32 * scale) as u32).min(width - 1) as usize * 3;
                rgb.extend_from_slice(&row[sx..sx + 3]);
            }
        }
        Ok(Self {
            seq,
            width: w,
            height: h,
            rgb,
            uri: OnceLock::new(),
        })
    }

    /// `data:image/png;base64,…`, encoded once.
    pub fn data_uri(&self) -> Arc<str> {
        self.uri
            .get_or_init(|| {
                let png = encode_png(self.width, self.height, &self.rgb);
                let mut s = String::with_capacity(22 + png.len() * 4 / 3 + 4);
                s.push_str("data:image/png;base64,");
                base64::engine::general_purpose::STANDARD.encode_string(&png, &mut s);
                Arc::from(s)
            })
            .clone()
    }
}

/// PNG of a packed RGB image, fast compression (flat simulator colours still compress well).
pub fn encode_png(width: u32, height: u32, rgb: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Fast);
    // Writing into a Vec cannot fail, and the geometry was checked when the image was made.
    if let Ok(mut w) = enc.write_header() {
        let _ = w.write_image_data(rgb);
    }
    out
}

/// The most recent camera frames, oldest dropped first.
#[derive(Debug)]
pub struct FrameRing {
    capacity: usize,
    frames: VecDeque<Arc<Image>>,
}

impl FrameRing {
    /// A ring of at most `capacity` frames.
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity: capacity.max(1),
            frames: VecDeque::with_capacity(capacity.max(1)),
        }
    }

    /// Stores a frame; an older or repeated sequence number than the newest is ignored.
    pub fn push(&mut self, image: Image) {
        if self.frames.back().is_some_and(|f| f.seq >= image.seq) {
            return;
        }
        if self.frames.len() == self.capacity {
            self.frames.pop_front();
        }
        self.frames.push_back(Arc::new(image));
    }

    /// The frame `seq`, if still held.
    pub fn get(&self, seq: u64) -> Option<Arc<Image>> {
        self.frames
            .binary_search_by_key(&seq, |f| f.seq)
            .ok()
            .map(|i| self.frames[i].clone())
    }

    /// The newest frame.
    pub fn latest(&self) -> Option<Arc<Image>> {
        self.frames.back().cloned()
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradient(w: u32, h: u32, stride: u32) -> Vec<u8> {
        let mut v = vec![0u8; (stride * h) as usize];
        for y in 0..h {
            for x in 0..w {
                let i = (y * stride + x * 3) as usize;
                v[i] = x as u8;
                v[i + 1] = y as u8;
                v[i + 2] = 7;
            }
        }
        v
    }

    #[test]
    fn frames_shrink_to_the_ego_resolution_and_keep_their_content() {
        let data = gradient(640, 480, 640 * 3 + 8);
        let img = Image::from_strided(5, 640, 480, 640 * 3 + 8, &data, EGO_SIDE_PX).unwrap();
        assert_eq!((img.width, img.height), (224, 168));
        assert_eq!(img.rgb.len(), 224 * 168 * 3);
        assert_eq!(&img.rgb[..3], &[0, 0, 7]);
        let small = Image::from_strided(1, 4, 2, 12, &gradient(4, 2, 12), EGO_SIDE_PX).unwrap();
        assert_eq!(
            (small.width, small.height),
            (4, 2),
            "small images are not enlarged"
        );
    }

    #[test]
    fn malformed_images_are_refused() {
        assert!(matches!(
            Image::from_strided(1, 0, 4, 0, &[], 224),
            Err(ImageError::Geometry { .. })
        ));
        assert!(matches!(
            Image::from_strided(1, 4, 4, 8, &[0; 64], 224),
            Err(ImageError::Geometry { .. })
        ));
        assert!(matches!(
            Image::from_strided(1, 4, 4, 12, &[0; 40], 224),
            Err(ImageError::Short {
                got: 40,
                expected: 48
            })
        ));
    }

    #[test]
    fn a_data_uri_is_a_decodable_png_of_the_image() {
        let img = Image::from_strided(1, 8, 6, 24, &gradient(8, 6, 24), 224).unwrap();
        let uri = img.data_uri();
        let b64 = uri.strip_prefix("data:image/png;base64,").unwrap();
        let png_bytes = base64::engine::general_purpose::STANDARD
            .decode(b64)
            .unwrap();
        let dec = png::Decoder::new(std::io::Cursor::new(png_bytes));
        let mut reader = dec.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (8, 6));
        assert_eq!(&buf[..info.buffer_size()], img.rgb.as_slice());
        assert!(Arc::ptr_eq(&uri, &img.data_uri()), "encoded once");
    }

    #[test]
    fn the_ring_keeps_the_newest_frames_and_finds_them_by_seq() {
        let mut ring = FrameRing::new(3);
        for seq in [1, 2, 3, 4, 4, 2] {
            ring.push(Image::from_strided(seq, 2, 2, 6, &[0; 12], 224).unwrap());
        }
        assert_eq!(ring.len(), 3);
        assert!(ring.get(1).is_none());
        assert_eq!(ring.get(3).unwrap().seq, 3);
        assert_eq!(ring.latest().unwrap().seq, 4);
        assert!(ring.get(9).is_none());
    }
}
