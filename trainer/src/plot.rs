//! Training curves as PNG: loss per epoch and validation IoU per stage.
//!
//! Hand-drawn with the `image` crate on purpose: plotting crates need system fonts (fontconfig)
//! for any text, which fresh machines here do not have. The curves carry no text; the colours
//! are fixed (documented below) and the same numbers are in `metrics.csv`.

use image::{Rgb, RgbImage};

/// Colours: loss = black; IoU free = green, static = blue, dynamic = orange, mean = black.
pub const SERIES_COLOURS: [[u8; 3]; 4] = [[0, 150, 0], [30, 60, 220], [230, 140, 0], [0, 0, 0]];

const W: u32 = 640;
const H: u32 = 360;
const MARGIN: u32 = 30;

/// Draws the given series (each a list of y values over a shared x index) into a PNG image,
/// scaled to `[y_min, y_max]`, with a light grid of 10 horizontal lines.
pub fn line_chart(series: &[(&[f64], [u8; 3])], y_min: f64, y_max: f64) -> RgbImage {
    let mut img = RgbImage::from_pixel(W, H, Rgb([255, 255, 255]));
    let (x0, x1) = (MARGIN as f64, f64::from(W - MARGIN));
    let (y0, y1) = (f64::from(H - MARGIN), MARGIN as f64);
    for k in 0..=10 {
        let y = (y0 + (y1 - y0) * f64::from(k) / 10.0).round() as u32;
        for x in MARGIN..W - MARGIN {
            img.put_pixel(x, y, Rgb([225, 225, 225]));
        }
    }
    for y in MARGIN..=H - MARGIN {
        img.put_pixel(MARGIN, y, Rgb([120, 120, 120]));
    }
    let n_max = series.iter().map(|(s, _)| s.len()).max().unwrap_or(0);
    let span = (y_max - y_min).max(1e-12);
    let to_px = |i: usize, v: f64| -> (f64, f64) {
        let fx = if n_max > 1 {
            i as f64 / (n_max - 1) as f64
        } else {
            0.5
        };
        let fy = ((v - y_min) / span).clamp(0.0, 1.0);
        (x0 + (x1 - x0) * fx, y0 + (y1 - y0) * fy)
    };
    for (values, colour) in series {
        let c = Rgb(*colour);
        let pts: Vec<(f64, f64)> = values
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .map(|(i, v)| to_px(i, *v))
            .collect();
        for p in &pts {
            dot(&mut img, *p, c);
        }
        for w in pts.windows(2) {
            segment(&mut img, w[0], w[1], c);
        }
    }
    img
}

fn dot(img: &mut RgbImage, (x, y): (f64, f64), c: Rgb<u8>) {
    for dy in -2i64..=2 {
        for dx in -2i64..=2 {
            put(img, x as i64 + dx, y as i64 + dy, c);
        }
    }
}

fn segment(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), c: Rgb<u8>) {
    let steps = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
    for s in 0..=steps {
        let t = s as f64 / steps as f64;
        put(
            img,
            (a.0 + (b.0 - a.0) * t).round() as i64,
            (a.1 + (b.1 - a.1) * t).round() as i64,
            c,
        );
    }
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_series_in_their_colour() {
        let loss = [1.0, 0.5, 0.25];
        let img = line_chart(&[(&loss, [0, 0, 0])], 0.0, 1.0);
        // First point at the left margin, top (value 1.0 = y_max).
        assert_eq!(img.get_pixel(MARGIN, MARGIN), &Rgb([0, 0, 0]));
        // Last point at the right margin, a quarter up.
        let y = (f64::from(H - MARGIN) - 0.25 * f64::from(H - 2 * MARGIN)).round() as u32;
        assert_eq!(img.get_pixel(W - MARGIN, y), &Rgb([0, 0, 0]));
    }
}
