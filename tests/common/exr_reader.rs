//! A minimal OpenEXR reader written from the file-format specification, independent of
//! the `exr` crate detp writes with: single-part scan-line images, uncompressed, ZIPS or
//! ZIP, HALF or FLOAT channels. Enough to check what `detp render` writes.

use std::collections::BTreeMap;

pub struct ExrImage {
    pub width: usize,
    pub height: usize,
    /// Channel name → samples, row by row from the top.
    pub channels: BTreeMap<String, Vec<f32>>,
    /// Pixel type per channel: 1 HALF, 2 FLOAT.
    pub pixel_types: BTreeMap<String, i32>,
    pub compression: u8,
}

struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> &'a [u8] {
        let s = &self.bytes[self.at..self.at + n];
        self.at += n;
        s
    }
    fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.take(4).try_into().unwrap())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take(8).try_into().unwrap())
    }
    fn text(&mut self) -> String {
        let end = self.bytes[self.at..].iter().position(|&b| b == 0).unwrap();
        let s = String::from_utf8(self.bytes[self.at..self.at + end].to_vec()).unwrap();
        self.at += end + 1;
        s
    }
}

/// IEEE 754 binary16 to f32.
pub fn half_to_f32(h: u16) -> f32 {
    let sign = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exponent = i32::from((h >> 10) & 0x1f);
    let mantissa = f32::from(h & 0x3ff);
    match exponent {
        0 => sign * mantissa * 2f32.powi(-24),
        31 => {
            if mantissa == 0.0 {
                sign * f32::INFINITY
            } else {
                f32::NAN
            }
        }
        e => sign * (1.0 + mantissa / 1024.0) * 2f32.powi(e - 15),
    }
}

/// Undoes OpenEXR's ZIP preprocessing: the byte-wise delta predictor, then the split of
/// even and odd bytes into two halves.
fn unpredict_and_interleave(mut t: Vec<u8>) -> Vec<u8> {
    for i in 1..t.len() {
        t[i] = (i32::from(t[i - 1]) + i32::from(t[i]) - 128) as u8;
    }
    let half = t.len().div_ceil(2);
    let mut out = Vec::with_capacity(t.len());
    for i in 0..t.len() {
        out.push(if i % 2 == 0 {
            t[i / 2]
        } else {
            t[half + i / 2]
        });
    }
    out
}

pub fn read(bytes: &[u8]) -> ExrImage {
    let mut c = Cursor { bytes, at: 0 };
    assert_eq!(c.take(4), [0x76, 0x2f, 0x31, 0x01], "EXR magic number");
    let version = c.i32();
    assert_eq!(version & 0xff, 2, "EXR version 2");
    assert_eq!(version & 0x200, 0, "single-part scan lines, not tiles");
    let mut channels: Vec<(String, i32)> = Vec::new();
    let mut compression = 0u8;
    let mut window = [0i32; 4];
    loop {
        let name = c.text();
        if name.is_empty() {
            break;
        }
        let kind = c.text();
        let size = c.i32() as usize;
        let value = c.take(size);
        match (name.as_str(), kind.as_str()) {
            ("channels", "chlist") => {
                let mut v = Cursor {
                    bytes: value,
                    at: 0,
                };
                loop {
                    let channel = v.text();
                    if channel.is_empty() {
                        break;
                    }
                    let pixel_type = v.i32();
                    v.take(4);
                    assert_eq!((v.i32(), v.i32()), (1, 1), "no subsampling");
                    channels.push((channel, pixel_type));
                }
            }
            ("compression", "compression") => compression = value[0],
            ("dataWindow", "box2i") => {
                for (k, w) in window.iter_mut().enumerate() {
                    *w = i32::from_le_bytes(value[4 * k..4 * k + 4].try_into().unwrap());
                }
            }
            _ => {}
        }
    }
    let width = (window[2] - window[0] + 1) as usize;
    let height = (window[3] - window[1] + 1) as usize;
    let lines_per_block = match compression {
        0 | 2 => 1,
        3 => 16,
        other => panic!("compression {other} is not read by this test reader"),
    };
    let blocks = height.div_ceil(lines_per_block);
    let offsets: Vec<u64> = (0..blocks).map(|_| c.u64()).collect();
    channels.sort_by(|a, b| a.0.cmp(&b.0));
    let mut out: BTreeMap<String, Vec<f32>> = channels
        .iter()
        .map(|(n, _)| (n.clone(), vec![0.0; width * height]))
        .collect();
    let sample_bytes = |t: i32| if t == 1 { 2 } else { 4 };
    let line_bytes: usize = channels.iter().map(|(_, t)| sample_bytes(*t) * width).sum();
    for offset in offsets {
        let mut b = Cursor {
            bytes,
            at: offset as usize,
        };
        let y0 = (b.i32() - window[1]) as usize;
        let size = b.i32() as usize;
        let data = b.take(size);
        let lines = lines_per_block.min(height - y0);
        let raw = if compression == 0 || size == lines * line_bytes {
            data.to_vec()
        } else {
            unpredict_and_interleave(
                miniz_oxide::inflate::decompress_to_vec_zlib(data).expect("zlib data"),
            )
        };
        assert_eq!(raw.len(), lines * line_bytes, "block size");
        let mut at = 0;
        for line in 0..lines {
            for (name, t) in &channels {
                let samples = out.get_mut(name).unwrap();
                for x in 0..width {
                    let v = if *t == 1 {
                        half_to_f32(u16::from_le_bytes([raw[at], raw[at + 1]]))
                    } else {
                        f32::from_le_bytes(raw[at..at + 4].try_into().unwrap())
                    };
                    at += sample_bytes(*t);
                    samples[(y0 + line) * width + x] = v;
                }
            }
        }
    }
    ExrImage {
        width,
        height,
        channels: out,
        pixel_types: channels.into_iter().collect(),
        compression,
    }
}
