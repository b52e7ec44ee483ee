//! ROS map_server maps: a `.yaml` naming an image (PGM P2/P5 or PNG) and how to read its greys.
//!
//! The YAML keys are `image` (relative to the YAML), `resolution` (m/px), `origin [x, y, yaw]`
//! (pose of the image's lower-left pixel), `negate`, `occupied_thresh`, `free_thresh` and an
//! optional `mode` (`trinary`, `scale`, `raw`). A pixel of grey `v` out of `max` has occupancy
//! probability `p = (max − v)/max` (`p = v/max` with `negate: 1`); it is occupied if
//! `p > occupied_thresh`, free if `p < free_thresh`, else unknown. `scale` mode's in-between
//! probabilities are unknown here too (a [`Cell`] is trinary); `raw` mode reads the grey itself as
//! an occupancy percentage (0–100, anything above unknown) and applies the same thresholds.
//!
//! Colour images are reduced to luminance (Rec. 601 weights) and alpha is ignored, as map_server
//! does in trinary mode. Rotated maps (non-zero origin yaw) are refused: a [`FloorPlan`] is
//! axis-aligned and resampling would blur walls.
//!
//! The YAML is read by a small parser for the subset map files use (`key: value` lines, flow
//! `[a, b]` and block `- a` sequences, quotes, `#` comments), not a YAML crate: the format is tiny
//! and fixed, and errors can name the key.

use std::collections::HashMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use super::floorplan::{Cell, FloorPlan, MapError};

/// Loads a ROS map_server map from its YAML file.
pub fn load(yaml: &Path) -> Result<FloorPlan, MapError> {
    let text = std::fs::read_to_string(yaml).map_err(|source| MapError::Io {
        path: yaml.display().to_string(),
        source,
    })?;
    let meta = MapMeta::parse(yaml, &text)?;
    let image_path = resolve_image(yaml, &meta.image);
    let image = read_grey(&image_path)?;
    let lut = meta.classifier(image.maxval);
    let mut plan = FloorPlan::new(image.width, image.height, meta.resolution_m, Cell::Unknown);
    plan.origin_x_m = meta.origin_x_m;
    plan.origin_y_m = meta.origin_y_m;
    for (img_row, src) in image.pixels.chunks_exact(image.width).enumerate() {
        // The image's first row is the plan's top (maximum-y) row.
        let row = image.height - 1 - img_row;
        let dst = &mut plan.cells[row * image.width..(row + 1) * image.width];
        for (d, &v) in dst.iter_mut().zip(src) {
            *d = lut[v as usize];
        }
    }
    tracing::debug!(
        yaml = %yaml.display(),
        width = plan.width,
        height = plan.height,
        "loaded ROS map"
    );
    Ok(plan)
}

/// How grey values become occupancy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    Trinary,
    Scale,
    Raw,
}

/// The parsed map YAML.
#[derive(Debug, Clone, PartialEq)]
struct MapMeta {
    image: String,
    resolution_m: f64,
    origin_x_m: f64,
    origin_y_m: f64,
    negate: bool,
    occupied_thresh: f64,
    free_thresh: f64,
    mode: Mode,
}

impl MapMeta {
    fn parse(path: &Path, text: &str) -> Result<Self, MapError> {
        let doc = parse_yaml(path, text)?;
        let err = |key: &str, message: String| MapError::Yaml {
            path: path.display().to_string(),
            key: key.to_string(),
            message,
        };
        let scalar = |key: &str| -> Result<&str, MapError> {
            match doc.get(key) {
                Some(Value::Scalar(s)) => Ok(s.as_str()),
                Some(Value::Seq(_)) => Err(err(key, "expected a scalar, found a sequence".into())),
                None => Err(err(key, "missing".into())),
            }
        };
        let number = |key: &str| -> Result<f64, MapError> {
            let s = scalar(key)?;
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| err(key, format!("`{s}` is not a number")))
        };
        let fraction = |key: &str| -> Result<f64, MapError> {
            let v = number(key)?;
            if (0.0..=1.0).contains(&v) {
                Ok(v)
            } else {
                Err(err(key, format!("{v} is outside [0, 1]")))
            }
        };

        let image = scalar("image")?.to_string();
        if image.is_empty() {
            return Err(err("image", "empty".into()));
        }
        let resolution_m = number("resolution")?;
        if resolution_m <= 0.0 {
            return Err(err("resolution", format!("{resolution_m} is not positive")));
        }
        let origin = match doc.get("origin") {
            Some(Value::Seq(items)) => items,
            Some(Value::Scalar(_)) => {
                return Err(err("origin", "expected a sequence [x, y, yaw]".into()));
            }
            None => return Err(err("origin", "missing".into())),
        };
        if origin.len() != 3 {
            return Err(err(
                "origin",
                format!("expected 3 values [x, y, yaw], found {}", origin.len()),
            ));
        }
        let mut xyz = [0.0; 3];
        for (v, s) in xyz.iter_mut().zip(origin) {
            *v = s
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| err("origin", format!("`{s}` is not a number")))?;
        }
        if xyz[2].abs() > 1e-9 {
            return Err(err(
                "origin",
                format!(
                    "yaw {} rad: rotated maps are not supported (rotate the image instead)",
                    xyz[2]
                ),
            ));
        }
        let negate = match scalar("negate")? {
            "0" | "false" | "False" => false,
            "1" | "true" | "True" => true,
            other => return Err(err("negate", format!("`{other}` is not 0 or 1"))),
        };
        let occupied_thresh = fraction("occupied_thresh")?;
        let free_thresh = fraction("free_thresh")?;
        if free_thresh > occupied_thresh {
            return Err(err(
                "free_thresh",
                format!("{free_thresh} exceeds occupied_thresh {occupied_thresh}"),
            ));
        }
        let mode = match doc.get("mode") {
            None => Mode::Trinary,
            Some(Value::Scalar(s)) => match s.as_str() {
                "trinary" => Mode::Trinary,
                "scale" => Mode::Scale,
                "raw" => Mode::Raw,
                other => {
                    return Err(err(
                        "mode",
                        format!("`{other}` is not trinary, scale or raw"),
                    ));
                }
            },
            Some(Value::Seq(_)) => {
                return Err(err("mode", "expected a scalar, found a sequence".into()));
            }
        };
        Ok(Self {
            image,
            resolution_m,
            origin_x_m: xyz[0],
            origin_y_m: xyz[1],
            negate,
            occupied_thresh,
            free_thresh,
            mode,
        })
    }

    /// The cell for every grey value `0..=maxval`.
    fn classifier(&self, maxval: u16) -> Vec<Cell> {
        let max = f64::from(maxval);
        (0..=maxval)
            .map(|v| {
                let mut v = f64::from(v);
                if self.negate {
                    v = max - v;
                }
                let p = match self.mode {
                    Mode::Trinary | Mode::Scale => (max - v) / max,
                    Mode::Raw => {
                        // Raw greys are occupancy percentages; above 100 is map_server's unknown.
                        let percent = v * 255.0 / max;
                        if percent > 100.0 {
                            return Cell::Unknown;
                        }
                        percent / 100.0
                    }
                };
                if p > self.occupied_thresh {
                    Cell::Occupied
                } else if p < self.free_thresh {
                    Cell::Free
                } else {
                    Cell::Unknown
                }
            })
            .collect()
    }
}

/// The image path a YAML names: relative to the YAML's folder. An absolute path that does not
/// exist (maps copied off the robot that saved them) falls back to the same file name beside the
/// YAML.
fn resolve_image(yaml: &Path, image: &str) -> PathBuf {
    let dir = yaml.parent().unwrap_or(Path::new(""));
    let named = Path::new(image);
    if named.is_absolute() {
        if !named.exists()
            && let Some(name) = named.file_name()
        {
            let beside = dir.join(name);
            if beside.exists() {
                tracing::warn!(
                    yaml = %yaml.display(),
                    image,
                    "absolute image path does not exist; using the file of that name beside the yaml"
                );
                return beside;
            }
        }
        return named.to_path_buf();
    }
    dir.join(named)
}

/// A value of the YAML subset.
#[derive(Debug, Clone, PartialEq)]
enum Value {
    Scalar(String),
    Seq(Vec<String>),
}

/// Parses top-level `key: value` pairs; values are scalars or flat sequences.
fn parse_yaml(path: &Path, text: &str) -> Result<HashMap<String, Value>, MapError> {
    let err = |key: String, message: String| MapError::Yaml {
        path: path.display().to_string(),
        key,
        message,
    };
    let mut doc: HashMap<String, Value> = HashMap::new();
    // The key whose value is an empty scalar so far: indented `- item` lines extend it.
    let mut open_key: Option<String> = None;
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = strip_comment(raw).trim_end();
        if line.trim().is_empty() || line == "---" || line == "..." {
            continue;
        }
        let indented = line.starts_with([' ', '\t']);
        let body = line.trim_start();
        if let Some(item) = body
            .strip_prefix('-')
            .filter(|r| r.is_empty() || r.starts_with(' '))
        {
            let Some(key) = open_key.clone() else {
                return Err(err(
                    format!("line {line_no}"),
                    "sequence item outside a key".into(),
                ));
            };
            let item = unquote(item.trim());
            match doc.get_mut(&key) {
                Some(Value::Seq(items)) => items.push(item),
                _ => {
                    doc.insert(key, Value::Seq(vec![item]));
                }
            }
            continue;
        }
        if indented {
            return Err(err(
                format!("line {line_no}"),
                "nested mappings are not supported".into(),
            ));
        }
        let Some((key, value)) = split_key(body) else {
            return Err(err(
                format!("line {line_no}"),
                "expected `key: value`".into(),
            ));
        };
        let key = unquote(key.trim());
        if doc.contains_key(&key) {
            return Err(err(key, format!("duplicate key (line {line_no})")));
        }
        let value = value.trim();
        open_key = None;
        let parsed = if let Some(inner) = value.strip_prefix('[') {
            let Some(inner) = inner.strip_suffix(']') else {
                return Err(err(key, format!("unclosed `[` (line {line_no})")));
            };
            let items: Vec<String> = if inner.trim().is_empty() {
                Vec::new()
            } else {
                inner.split(',').map(|s| unquote(s.trim())).collect()
            };
            Value::Seq(items)
        } else {
            if value.is_empty() {
                open_key = Some(key.clone());
            }
            Value::Scalar(unquote(value))
        };
        doc.insert(key, parsed);
    }
    Ok(doc)
}

/// The line without a trailing `# comment` (a `#` at the start or after whitespace, outside quotes).
fn strip_comment(line: &str) -> &str {
    let mut quote: Option<char> = None;
    let mut prev_space = true;
    for (i, c) in line.char_indices() {
        match quote {
            Some(q) if c == q => quote = None,
            Some(_) => {}
            None if c == '\'' || c == '"' => quote = Some(c),
            None if c == '#' && prev_space => return &line[..i],
            None => {}
        }
        prev_space = c.is_whitespace();
    }
    line
}

/// Splits `key: value` at the first `:` followed by a space or the end of the line.
fn split_key(body: &str) -> Option<(&str, &str)> {
    let bytes = body.as_bytes();
    (0..bytes.len())
        .find(|&i| bytes[i] == b':' && (i + 1 == bytes.len() || bytes[i + 1] == b' '))
        .filter(|&i| i > 0)
        .map(|i| (&body[..i], &body[i + 1..]))
}

/// The scalar without surrounding single or double quotes.
fn unquote(s: &str) -> String {
    for q in ['"', '\''] {
        if s.len() >= 2 && s.starts_with(q) && s.ends_with(q) {
            return s[1..s.len() - 1].to_string();
        }
    }
    s.to_string()
}

/// A greyscale image, first row at the top, values in `0..=maxval`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct GreyImage {
    pub width: usize,
    pub height: usize,
    pub maxval: u16,
    pub pixels: Vec<u16>,
}

impl GreyImage {
    /// The grey of pixel `idx` (row-major from the top) rescaled to 0–255.
    pub(crate) fn grey8(&self, idx: usize) -> u8 {
        if self.maxval == 255 {
            self.pixels[idx] as u8
        } else {
            ((u32::from(self.pixels[idx]) * 255 + u32::from(self.maxval) / 2)
                / u32::from(self.maxval)) as u8
        }
    }
}

/// Reads a PGM (P2/P5) or PNG image as grey, whatever its extension.
pub(crate) fn read_grey(path: &Path) -> Result<GreyImage, MapError> {
    let bytes = std::fs::read(path).map_err(|source| MapError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let image_err = |message: String| MapError::Image {
        path: path.display().to_string(),
        message,
    };
    let image = if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        decode_png(&bytes).map_err(image_err)?
    } else if bytes.starts_with(b"P5") || bytes.starts_with(b"P2") {
        decode_pgm(&bytes).map_err(image_err)?
    } else {
        return Err(image_err(
            "not a PGM (P2/P5) or PNG file (unrecognised signature)".into(),
        ));
    };
    if image.width == 0 || image.height == 0 {
        return Err(MapError::Invalid {
            path: path.display().to_string(),
            message: format!("empty image ({} × {})", image.width, image.height),
        });
    }
    Ok(image)
}

/// Decodes a binary (P5) or ASCII (P2) PGM with `#` comments and maxval up to 65535.
fn decode_pgm(bytes: &[u8]) -> Result<GreyImage, String> {
    let ascii = bytes[1] == b'2';
    let mut pos = 2;
    let mut header = [0usize; 3];
    for (field, name) in header.iter_mut().zip(["width", "height", "maxval"]) {
        *field = next_number(bytes, &mut pos).map_err(|e| format!("header {name}: {e}"))?;
    }
    let [width, height, maxval] = header;
    if !(1..=65535).contains(&maxval) {
        return Err(format!("maxval {maxval} is outside 1..=65535"));
    }
    let maxval = maxval as u16;
    let count = width
        .checked_mul(height)
        .ok_or_else(|| format!("size {width} × {height} overflows"))?;
    let mut pixels = Vec::new();
    if ascii {
        // Every ASCII sample takes at least two bytes (digit and separator): refuse impossible
        // sizes before allocating.
        if count > bytes.len() {
            return Err(format!(
                "truncated: {count} samples cannot fit in {} bytes",
                bytes.len()
            ));
        }
        pixels.reserve(count);
        for i in 0..count {
            let v = next_number(bytes, &mut pos).map_err(|e| {
                format!("truncated or malformed pixel data at sample {i} of {count}: {e}")
            })?;
            if v > usize::from(maxval) {
                return Err(format!("sample {i} is {v}, above maxval {maxval}"));
            }
            pixels.push(v as u16);
        }
    } else {
        // Exactly one whitespace byte separates maxval from the binary samples.
        if pos >= bytes.len() || !bytes[pos].is_ascii_whitespace() {
            return Err("truncated: no pixel data after the header".into());
        }
        pos += 1;
        let sample_bytes = if maxval > 255 { 2 } else { 1 };
        let need = count
            .checked_mul(sample_bytes)
            .ok_or_else(|| format!("size {width} × {height} overflows"))?;
        let data = &bytes[pos..];
        if data.len() < need {
            return Err(format!(
                "truncated: {} of {need} pixel data bytes present",
                data.len()
            ));
        }
        pixels = if sample_bytes == 1 {
            data[..need].iter().map(|&b| u16::from(b)).collect()
        } else {
            data[..need]
                .chunks_exact(2)
                .map(|c| u16::from_be_bytes([c[0], c[1]]))
                .collect()
        };
        if let Some(i) = pixels.iter().position(|&v| v > maxval) {
            return Err(format!(
                "sample {i} is {}, above maxval {maxval}",
                pixels[i]
            ));
        }
    }
    Ok(GreyImage {
        width,
        height,
        maxval,
        pixels,
    })
}

/// The next decimal number in a PGM header or ASCII body, skipping whitespace and `#` comments.
fn next_number(bytes: &[u8], pos: &mut usize) -> Result<usize, String> {
    loop {
        match bytes.get(*pos) {
            None => return Err("unexpected end of file".into()),
            Some(b) if b.is_ascii_whitespace() => *pos += 1,
            Some(b'#') => {
                while let Some(&b) = bytes.get(*pos) {
                    *pos += 1;
                    if b == b'\n' || b == b'\r' {
                        break;
                    }
                }
            }
            Some(_) => break,
        }
    }
    let start = *pos;
    while bytes.get(*pos).is_some_and(u8::is_ascii_digit) {
        *pos += 1;
    }
    if start == *pos {
        return Err(format!(
            "expected a number, found byte 0x{:02x}",
            bytes[start]
        ));
    }
    std::str::from_utf8(&bytes[start..*pos])
        .ok()
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| "number too large".into())
}

/// Decodes a PNG of any colour type and depth into grey (luminance for colour, alpha dropped).
fn decode_png(bytes: &[u8]) -> Result<GreyImage, String> {
    let mut decoder = png::Decoder::new(Cursor::new(bytes));
    // Palettes and sub-byte greys become 8-bit; 16-bit samples stay 16-bit.
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().map_err(|e| e.to_string())?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| "image too large".to_string())?;
    let mut buf = vec![0; size];
    let info = reader.next_frame(&mut buf).map_err(|e| e.to_string())?;
    let (width, height) = (info.width as usize, info.height as usize);
    let wide = info.bit_depth == png::BitDepth::Sixteen;
    let channels = info.color_type.samples();
    let sample_bytes = if wide { 2 } else { 1 };
    let maxval: u16 = if wide { 65535 } else { 255 };
    let sample = |row: &[u8], i: usize| -> u32 {
        if wide {
            u32::from(u16::from_be_bytes([row[2 * i], row[2 * i + 1]]))
        } else {
            u32::from(row[i])
        }
    };
    let mut pixels = Vec::with_capacity(width * height);
    for row in buf.chunks(info.line_size).take(height) {
        if row.len() < width * channels * sample_bytes {
            return Err("truncated pixel rows".into());
        }
        for x in 0..width {
            let base = x * channels;
            let v = match info.color_type {
                png::ColorType::Grayscale | png::ColorType::GrayscaleAlpha => sample(row, base),
                png::ColorType::Rgb | png::ColorType::Rgba => {
                    let (r, g, b) = (
                        sample(row, base),
                        sample(row, base + 1),
                        sample(row, base + 2),
                    );
                    // Rec. 601 luma, rounded, in thousandths.
                    ((299 * u64::from(r) + 587 * u64::from(g) + 114 * u64::from(b) + 500) / 1000)
                        as u32
                }
                png::ColorType::Indexed => {
                    return Err("palette was not expanded".into());
                }
            };
            pixels.push(v as u16);
        }
    }
    Ok(GreyImage {
        width,
        height,
        maxval,
        pixels,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta(text: &str) -> Result<MapMeta, MapError> {
        MapMeta::parse(Path::new("test.yaml"), text)
    }

    const BASE: &str = "image: map.pgm\nresolution: 0.05\norigin: [-1.5, 2.0, 0.0]\nnegate: 0\n\
                        occupied_thresh: 0.65\nfree_thresh: 0.196\n";

    #[test]
    fn a_plain_map_yaml_parses_every_key() {
        let m = meta(BASE).unwrap();
        assert_eq!(m.image, "map.pgm");
        assert_eq!(m.resolution_m, 0.05);
        assert_eq!((m.origin_x_m, m.origin_y_m), (-1.5, 2.0));
        assert!(!m.negate);
        assert_eq!((m.occupied_thresh, m.free_thresh), (0.65, 0.196));
        assert_eq!(m.mode, Mode::Trinary);
    }

    #[test]
    fn comments_quotes_and_block_sequences_are_understood() {
        let text = "# saved by hand\nimage: \"my map.png\"   # quoted\nresolution: 0.1\norigin:\n  - 3\n  \
                    - -4.5\n  - 0\nnegate: 1\noccupied_thresh: 0.7\nfree_thresh: 0.2\nmode: scale\n";
        let m = meta(text).unwrap();
        assert_eq!(m.image, "my map.png");
        assert_eq!((m.origin_x_m, m.origin_y_m), (3.0, -4.5));
        assert!(m.negate);
        assert_eq!(m.mode, Mode::Scale);
    }

    #[test]
    fn a_missing_key_is_named() {
        let text = BASE.replace("free_thresh: 0.196\n", "");
        let e = meta(&text).unwrap_err().to_string();
        assert!(e.contains("free_thresh") && e.contains("missing"), "{e}");
    }

    #[test]
    fn a_rotated_origin_is_refused() {
        let text = BASE.replace("0.0]", "0.5]");
        let e = meta(&text).unwrap_err().to_string();
        assert!(e.contains("origin") && e.contains("rotated"), "{e}");
    }

    #[test]
    fn bad_numbers_and_thresholds_are_refused() {
        assert!(meta(&BASE.replace("0.05", "fast")).is_err());
        assert!(meta(&BASE.replace("0.05", "-0.05")).is_err());
        assert!(meta(&BASE.replace("0.65", "1.5")).is_err());
        assert!(meta(&BASE.replace("0.196", "0.9")).is_err());
        assert!(meta(&BASE.replace("[-1.5, 2.0, 0.0]", "[1, 2]")).is_err());
        assert!(meta(&format!("{BASE}mode: fuzzy\n")).is_err());
        assert!(meta(&format!("{BASE}negate: 2\n")).is_err());
    }

    #[test]
    fn thresholds_classify_greys_like_map_server() {
        let m = meta(BASE).unwrap();
        let lut = m.classifier(255);
        assert_eq!(lut[0], Cell::Occupied);
        assert_eq!(lut[205], Cell::Unknown);
        assert_eq!(lut[254], Cell::Free);
        assert_eq!(lut[255], Cell::Free);
        let neg = MapMeta { negate: true, ..m };
        let lut = neg.classifier(255);
        assert_eq!((lut[0], lut[255]), (Cell::Free, Cell::Occupied));
    }

    #[test]
    fn raw_mode_reads_greys_as_percentages() {
        let m = MapMeta {
            mode: Mode::Raw,
            ..meta(BASE).unwrap()
        };
        let lut = m.classifier(255);
        assert_eq!(lut[0], Cell::Free);
        assert_eq!(lut[100], Cell::Occupied);
        assert_eq!(lut[50], Cell::Unknown);
        assert_eq!(lut[255], Cell::Unknown);
    }

    #[test]
    fn pgm_headers_with_comments_and_wide_samples_decode() {
        let mut p5 = b"P5\n# made by hand\n2 1 # size\n65535\n".to_vec();
        p5.extend_from_slice(&[0x12, 0x34, 0xff, 0xff]);
        let img = decode_pgm(&p5).unwrap();
        assert_eq!((img.width, img.height, img.maxval), (2, 1, 65535));
        assert_eq!(img.pixels, vec![0x1234, 0xffff]);
        let p2 = b"P2 3 1 15\n# a row\n0 7\n15\n";
        assert_eq!(decode_pgm(p2).unwrap().pixels, vec![0, 7, 15]);
    }

    #[test]
    fn malformed_pgms_say_why() {
        let e = decode_pgm(b"P5 4 4 255\n\x00\x00").unwrap_err();
        assert!(e.contains("truncated"), "{e}");
        let e = decode_pgm(b"P2 2 2 255\n1 2 3").unwrap_err();
        assert!(e.contains("truncated"), "{e}");
        let e = decode_pgm(b"P2 1 1 15\n16\n").unwrap_err();
        assert!(e.contains("above maxval"), "{e}");
        let e = decode_pgm(b"P5 x 1 255\n").unwrap_err();
        assert!(e.contains("width"), "{e}");
        let e = decode_pgm(b"P5 1 1 0\n\x00").unwrap_err();
        assert!(e.contains("maxval"), "{e}");
    }

    fn encode_png(color: png::ColorType, depth: png::BitDepth, w: u32, data: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        let mut enc = png::Encoder::new(&mut out, w, 1);
        enc.set_color(color);
        enc.set_depth(depth);
        enc.write_header().unwrap().write_image_data(data).unwrap();
        out
    }

    #[test]
    fn pngs_of_every_colour_type_become_grey() {
        use png::{BitDepth, ColorType};
        let grey = encode_png(ColorType::Grayscale, BitDepth::Eight, 2, &[0, 254]);
        assert_eq!(decode_png(&grey).unwrap().pixels, vec![0, 254]);
        let grey16 = encode_png(ColorType::Grayscale, BitDepth::Sixteen, 1, &[0xab, 0xcd]);
        let img = decode_png(&grey16).unwrap();
        assert_eq!((img.maxval, img.pixels[0]), (65535, 0xabcd));
        let ga = encode_png(ColorType::GrayscaleAlpha, BitDepth::Eight, 1, &[205, 0]);
        assert_eq!(decode_png(&ga).unwrap().pixels, vec![205]);
        let rgb = encode_png(
            ColorType::Rgb,
            BitDepth::Eight,
            2,
            &[255, 255, 255, 255, 0, 0],
        );
        assert_eq!(decode_png(&rgb).unwrap().pixels, vec![255, 76]);
        let rgba = encode_png(ColorType::Rgba, BitDepth::Eight, 1, &[10, 10, 10, 0]);
        assert_eq!(decode_png(&rgba).unwrap().pixels, vec![10]);
    }
}
