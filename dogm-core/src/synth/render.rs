//! Images of the synthetic world: the per-location map raster written as the `map` record's
//! file, and a bird's-eye-view debug image of one keyframe (world + detections).
//!
//! The few drawing primitives (pixel, line, convex polygon, disc) are written here because the
//! `image` crate has none and they are a handful of lines each; PNG encoding is `image`'s.
//!
//! Map raster: 1 px per metre (the devkit's semantic-prior masks use 10 px/m; a 1.5 km city at
//! that resolution would be a 225-megapixel file), value 255 = drivable (curb to curb), 0
//! elsewhere, row 0 = largest y, origin at the city's lower-left road intersection minus 100 m.

use image::{GrayImage, Luma, Rgb, RgbImage};

use super::city::{City, SegmentKind};
use super::geometry::{OrientedBox, V2};
use super::radar::Source;
use super::scene::DebugFrame;
use super::traffic::Class;
use crate::dataset::PointFilter;

/// Margin of the map raster around the city's outer roads (m).
pub const MAP_MARGIN_M: f64 = 100.0;

/// Drivable-area raster of a city (see the module docs for the layout).
pub fn map_raster(city: &City) -> GrayImage {
    let (lo, hi) = city.bounds();
    let x0 = lo.x - MAP_MARGIN_M;
    let y0 = lo.y - MAP_MARGIN_M;
    let w = (hi.x - lo.x + 2.0 * MAP_MARGIN_M).ceil() as u32;
    let h = (hi.y - lo.y + 2.0 * MAP_MARGIN_M).ceil() as u32;
    let mut img = GrayImage::new(w, h);
    let row_of = |y: f64| -> i64 { (h as f64 - 1.0 - (y - y0)).round() as i64 };
    for r in &city.ew {
        let (ya, yb) = (r.coord - r.curb(), r.coord + r.curb());
        for row in row_of(yb).max(0)..=row_of(ya).min(h as i64 - 1) {
            for col in 0..w {
                img.put_pixel(col, row as u32, Luma([255]));
            }
        }
    }
    for r in &city.ns {
        let (xa, xb) = (
            (r.coord - r.curb() - x0).round(),
            (r.coord + r.curb() - x0).round(),
        );
        for col in (xa.max(0.0) as u32)..=(xb.min(w as f64 - 1.0) as u32) {
            for row in 0..h {
                img.put_pixel(col, row, Luma([255]));
            }
        }
    }
    img
}

/// A metric view onto an image: `px_per_m`, centred on `center`.
struct View {
    center: V2,
    px_per_m: f64,
    w: u32,
    h: u32,
}

impl View {
    fn px(&self, p: V2) -> (f64, f64) {
        (
            self.w as f64 / 2.0 + (p.x - self.center.x) * self.px_per_m,
            self.h as f64 / 2.0 - (p.y - self.center.y) * self.px_per_m,
        )
    }
}

fn put(img: &mut RgbImage, x: f64, y: f64, c: [u8; 3]) {
    if x >= 0.0 && y >= 0.0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, Rgb(c));
    }
}

fn line(img: &mut RgbImage, v: &View, a: V2, b: V2, c: [u8; 3]) {
    let (ax, ay) = v.px(a);
    let (bx, by) = v.px(b);
    let n = ((bx - ax).abs().max((by - ay).abs()).ceil() as usize).clamp(1, 20_000);
    for k in 0..=n {
        let u = k as f64 / n as f64;
        put(img, ax + (bx - ax) * u, ay + (by - ay) * u, c);
    }
}

fn fill_box(img: &mut RgbImage, v: &View, b: &OrientedBox, c: [u8; 3]) {
    let corners = b.corners().map(|p| v.px(p));
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for (x, y) in corners {
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    let x0 = x0.floor().max(0.0) as i64;
    let y0 = y0.floor().max(0.0) as i64;
    let x1 = x1.ceil().min(img.width() as f64 - 1.0) as i64;
    let y1 = y1.ceil().min(img.height() as f64 - 1.0) as i64;
    for y in y0..=y1 {
        for x in x0..=x1 {
            let p = (x as f64 + 0.5, y as f64 + 0.5);
            // Inside a convex polygon: same side of every edge.
            let mut pos = 0;
            let mut neg = 0;
            for k in 0..4 {
                let (ax, ay) = corners[k];
                let (bx, by) = corners[(k + 1) % 4];
                let cr = (bx - ax) * (p.1 - ay) - (by - ay) * (p.0 - ax);
                if cr >= 0.0 {
                    pos += 1;
                }
                if cr <= 0.0 {
                    neg += 1;
                }
            }
            if pos == 4 || neg == 4 {
                put(img, p.0, p.1, c);
            }
        }
    }
    // Outline, so that small objects stay visible.
    let cs = b.corners();
    for k in 0..4 {
        line(img, v, cs[k], cs[(k + 1) % 4], c);
    }
}

fn disc(img: &mut RgbImage, v: &View, p: V2, r_px: f64, c: [u8; 3]) {
    let (cx, cy) = v.px(p);
    let r = r_px.ceil() as i64;
    for dy in -r..=r {
        for dx in -r..=r {
            if ((dx * dx + dy * dy) as f64) <= r_px * r_px {
                put(img, cx + dx as f64, cy + dy as f64, c);
            }
        }
    }
}

/// Bird's-eye view of one keyframe: roads dark grey, walls white, guardrails cyan, fences grey,
/// poles/trees small dots; boxes: parked/static vehicles blue, moving vehicles orange, people
/// magenta, two-wheelers green, movable objects yellow; ego red; radar points: kept by the
/// default filter with moving `dyn_prop` (0/2) red, kept stationary white, filtered out dark
/// grey; ghosts ringed orange, clutter ringed purple. `extent_m` wide, 8 px/m.
pub fn debug_image(frame: &DebugFrame, city: &City, extent_m: f64) -> RgbImage {
    let px_per_m = 8.0;
    let side = (extent_m * px_per_m) as u32;
    let v = View {
        center: frame.ego.pos,
        px_per_m,
        w: side,
        h: side,
    };
    let mut img = RgbImage::from_pixel(side, side, Rgb([18, 22, 18]));
    // Roads.
    let half = extent_m / 2.0 + 5.0;
    for r in &city.ew {
        if (r.coord - frame.ego.pos.y).abs() > half + r.curb() {
            continue;
        }
        let b = OrientedBox {
            center: V2::new(frame.ego.pos.x, r.coord),
            yaw: 0.0,
            length: extent_m * 1.5,
            width: 2.0 * r.curb(),
        };
        fill_box(&mut img, &v, &b, [48, 48, 52]);
    }
    for r in &city.ns {
        if (r.coord - frame.ego.pos.x).abs() > half + r.curb() {
            continue;
        }
        let b = OrientedBox {
            center: V2::new(r.coord, frame.ego.pos.y),
            yaw: std::f64::consts::FRAC_PI_2,
            length: extent_m * 1.5,
            width: 2.0 * r.curb(),
        };
        fill_box(&mut img, &v, &b, [48, 48, 52]);
    }
    // Static structure.
    for s in &city.statics.segments {
        let near = |p: V2| (p - frame.ego.pos).abs().max() < half + 60.0;
        if !near(s.a) && !near(s.b) {
            continue;
        }
        let c = match s.kind {
            SegmentKind::Facade => [225, 225, 225],
            SegmentKind::Wall => [170, 170, 150],
            SegmentKind::Guardrail => [60, 200, 220],
            SegmentKind::Fence => [110, 110, 110],
        };
        line(&mut img, &v, s.a, s.b, c);
    }
    for sc in &city.statics.scatterers {
        if sc.normal == V2::zeros() && (sc.pos - frame.ego.pos).abs().max() < half {
            disc(&mut img, &v, sc.pos, 1.5, [140, 160, 140]);
        }
    }
    // Planned ego path.
    for w in frame.ego_path.windows(2) {
        line(&mut img, &v, w[0], w[1], [90, 40, 40]);
    }
    // Boxes.
    for (b, class, moving) in &frame.boxes {
        let c = if class.is_pedestrian() {
            [230, 60, 230]
        } else if class.is_cycle() {
            [60, 220, 60]
        } else if class.is_vehicle() {
            if *moving {
                [255, 150, 30]
            } else {
                [60, 100, 230]
            }
        } else {
            [230, 220, 40]
        };
        if matches!(class, Class::BicycleRack) {
            let cs = b.corners();
            for k in 0..4 {
                line(&mut img, &v, cs[k], cs[(k + 1) % 4], c);
            }
        } else {
            fill_box(&mut img, &v, b, c);
        }
    }
    let ego_box = OrientedBox {
        center: frame.ego.pos + super::geometry::unit(frame.ego.yaw) * 1.37,
        yaw: frame.ego.yaw,
        length: 4.08,
        width: 1.73,
    };
    fill_box(&mut img, &v, &ego_box, [230, 30, 30]);
    // Radar points.
    for p in &frame.points {
        let kept = PointFilter::Default.keeps(&p.point);
        let c = if !kept {
            [95, 95, 95]
        } else if matches!(p.point.dyn_prop, 0 | 2) {
            [255, 40, 40]
        } else {
            [250, 250, 250]
        };
        match p.source {
            Source::Ghost(_) => disc(&mut img, &v, p.world, 4.0, [255, 140, 0]),
            Source::Clutter => disc(&mut img, &v, p.world, 4.0, [150, 60, 220]),
            _ => {}
        }
        disc(&mut img, &v, p.world, 2.5, c);
    }
    img
}

#[cfg(test)]
mod tests {
    use super::super::city::Location;
    use super::super::config::SynthConfig;
    use super::*;

    #[test]
    fn map_marks_roads_drivable() {
        let city = City::build(2, Location::Boston, &SynthConfig::default());
        let img = map_raster(&city);
        let (lo, _) = city.bounds();
        // The first EW road's centre line at x = lo.x is drivable; a block interior is not.
        let col = MAP_MARGIN_M as u32 + 5;
        let row_of = |y: f64| (img.height() as f64 - 1.0 - (y - (lo.y - MAP_MARGIN_M))) as u32;
        assert_eq!(img.get_pixel(col, row_of(city.ew[0].coord)).0[0], 255);
        let mid = (city.ew[0].coord + city.ew[1].coord) / 2.0;
        let xm = (city.ns[0].coord + city.ns[1].coord) / 2.0 - (lo.x - MAP_MARGIN_M);
        assert_eq!(img.get_pixel(xm as u32, row_of(mid)).0[0], 0);
    }
}
