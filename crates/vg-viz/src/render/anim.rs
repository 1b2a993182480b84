//! GIF encoding for rendered episodes: one global palette for every frame, and each frame after
//! the first stored as the rectangle that changed, unchanged pixels transparent. The camera
//! does not move, so most of a frame is the same ground and backdrop as the one before: this
//! keeps a 90-frame 640x480 episode to a small fraction of a per-frame-palette GIF's size and
//! encoding time.

use std::collections::HashMap;
use std::io::Write;

use anyhow::{Context, Result};

use super::Image;

/// Palette index of "unchanged since the previous frame".
const TRANSPARENT: u8 = 255;

/// Colours NeuQuant learns; the rest of the 255 go to colours it serves badly.
const LEARNT: usize = 240;
/// A colour is served badly when its nearest palette entry is farther than this (squared,
/// 8-bit RGB units).
const BAD: u32 = 20 * 20;

fn dist2(a: [u8; 3], b: [u8; 3]) -> u32 {
    a.iter()
        .zip(&b)
        .map(|(x, y)| u32::from(x.abs_diff(*y)).pow(2))
        .sum()
}

/// The entry of `palette` nearest to `c` and its squared distance.
fn nearest(palette: &[[u8; 3]], c: [u8; 3]) -> (usize, u32) {
    palette
        .iter()
        .enumerate()
        .map(|(i, p)| (i, dist2(*p, c)))
        .min_by_key(|&(_, d)| d)
        .expect("a palette")
}

/// At most 255 colours for `rgba`: NeuQuant's, then the colours it serves worst (a small
/// marker's few pixels, which NeuQuant's sampling can miss), most frequent first.
fn palette(rgba: &[u8]) -> Vec<[u8; 3]> {
    // sample factor 10 is NeuQuant's usual trade-off
    let quant = color_quant::NeuQuant::new(10, LEARNT, rgba);
    let mut palette: Vec<[u8; 3]> = quant
        .color_map_rgb()
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    let mut counts: HashMap<[u8; 3], u32> = HashMap::new();
    for p in rgba.chunks_exact(4) {
        *counts.entry([p[0], p[1], p[2]]).or_default() += 1;
    }
    let mut bad: Vec<([u8; 3], u32, u32)> = counts
        .into_iter()
        .map(|(c, n)| (c, n, nearest(&palette, c).1))
        .filter(|&(_, _, d)| d > BAD)
        .collect();
    while palette.len() < usize::from(TRANSPARENT) && !bad.is_empty() {
        // the worst served, weighted by how often it occurs (ties broken by colour, so the
        // palette does not depend on the hash order)
        let (at, _) = bad
            .iter()
            .enumerate()
            .max_by_key(|(_, (c, n, d))| (u64::from(*n) * u64::from(d.isqrt()), *c))
            .expect("not empty");
        let c = bad.swap_remove(at).0;
        palette.push(c);
        for e in &mut bad {
            e.2 = e.2.min(dist2(e.0, c));
        }
        bad.retain(|e| e.2 > BAD);
    }
    palette
}

/// A GIF being written, frame by frame.
pub struct GifWriter<W: Write> {
    enc: gif::Encoder<W>,
    palette: Vec<[u8; 3]>,
    cache: HashMap<[u8; 3], u8>,
    prev: Option<Vec<u8>>,
    width: u16,
    height: u16,
}

impl<W: Write> GifWriter<W> {
    /// A looping GIF whose palette is learnt from `samples` (e.g. an episode's first and last
    /// frames, which between them hold every colour the episode shows), all of its size.
    pub fn new(out: W, samples: &[&Image]) -> Result<Self> {
        let first = samples.first().context("a GIF needs a sample frame")?;
        let (width, height) = (first.width as u16, first.height as u16);
        let pixels: Vec<u8> = samples
            .iter()
            .flat_map(|i| i.rgba.iter().copied())
            .collect();
        let palette = palette(&pixels);
        let mut flat: Vec<u8> = palette.iter().flatten().copied().collect();
        flat.resize(256 * 3, 0);
        let mut enc = gif::Encoder::new(out, width, height, &flat).context("GIF encoder")?;
        enc.set_repeat(gif::Repeat::Infinite)
            .context("GIF encoder")?;
        Ok(GifWriter {
            enc,
            palette,
            cache: HashMap::new(),
            prev: None,
            width,
            height,
        })
    }

    fn index(&mut self, rgba: &[u8]) -> Vec<u8> {
        rgba.chunks_exact(4)
            .map(|p| {
                let key = [p[0], p[1], p[2]];
                *self
                    .cache
                    .entry(key)
                    .or_insert_with(|| nearest(&self.palette, key).0 as u8)
            })
            .collect()
    }

    /// Appends `img`, shown for `delay` hundredths of a second.
    pub fn frame(&mut self, img: &Image, delay: u16) -> Result<()> {
        let (w, h) = (usize::from(self.width), usize::from(self.height));
        anyhow::ensure!(
            img.width as usize == w && img.height as usize == h,
            "GIF frames must all be {w}x{h}, got {}x{}",
            img.width,
            img.height
        );
        let idx = self.index(&img.rgba);
        let mut frame = gif::Frame {
            delay,
            dispose: gif::DisposalMethod::Keep,
            ..gif::Frame::default()
        };
        match &self.prev {
            None => {
                frame.width = self.width;
                frame.height = self.height;
                frame.buffer = idx.as_slice().into();
            }
            Some(prev) => {
                // the rectangle that changed (a 1x1 transparent one when nothing did)
                let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
                for y in 0..h {
                    let row = y * w;
                    for x in 0..w {
                        if idx[row + x] != prev[row + x] {
                            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
                        }
                    }
                }
                if x0 >= x1 {
                    (x0, y0, x1, y1) = (0, 0, 1, 1);
                }
                let mut buf = Vec::with_capacity((x1 - x0) * (y1 - y0));
                for y in y0..y1 {
                    for x in x0..x1 {
                        let i = y * w + x;
                        buf.push(if idx[i] == prev[i] {
                            TRANSPARENT
                        } else {
                            idx[i]
                        });
                    }
                }
                frame.left = x0 as u16;
                frame.top = y0 as u16;
                frame.width = (x1 - x0) as u16;
                frame.height = (y1 - y0) as u16;
                frame.transparent = Some(TRANSPARENT);
                frame.buffer = buf.into();
            }
        }
        self.enc.write_frame(&frame).context("GIF encoder")?;
        self.prev = Some(idx);
        Ok(())
    }

    /// Finishes the file and returns the writer.
    pub fn finish(self) -> Result<W> {
        self.enc.into_inner().context("GIF encoder")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solid(w: u32, h: u32, c: [u8; 4]) -> Image {
        Image {
            width: w,
            height: h,
            rgba: c.repeat((w * h) as usize),
        }
    }

    #[test]
    fn frames_decode_back_to_what_was_written() {
        let a = solid(8, 6, [200, 30, 30, 255]);
        let mut b = a.clone();
        // one changed pixel at (5, 2)
        b.rgba[(2 * 8 + 5) * 4..(2 * 8 + 6) * 4].copy_from_slice(&[20, 40, 220, 255]);
        let mut out = Vec::new();
        let mut g = GifWriter::new(&mut out, &[&a, &b]).unwrap();
        for (img, delay) in [(&a, 3), (&b, 3), (&b, 3)] {
            g.frame(img, delay).unwrap();
        }
        g.finish().unwrap();
        let mut opts = gif::DecodeOptions::new();
        opts.set_color_output(gif::ColorOutput::RGBA);
        let mut d = opts.read_info(out.as_slice()).unwrap();
        let mut screen = [0u8; 8 * 6 * 4];
        let mut n = 0;
        while let Some(f) = d.read_next_frame().unwrap() {
            // compose onto the screen, transparent pixels keeping what was there
            for y in 0..f.height as usize {
                for x in 0..f.width as usize {
                    let s = &f.buffer[(y * f.width as usize + x) * 4..][..4];
                    if s[3] != 0 {
                        let (sx, sy) = (x + f.left as usize, y + f.top as usize);
                        screen[(sy * 8 + sx) * 4..][..4].copy_from_slice(s);
                    }
                }
            }
            let want = if n == 0 { &a } else { &b };
            let close = screen
                .iter()
                .zip(&want.rgba)
                .all(|(x, y)| (i32::from(*x) - i32::from(*y)).abs() <= 12);
            assert!(close, "frame {n}");
            n += 1;
        }
        assert_eq!(n, 3);
    }
}
