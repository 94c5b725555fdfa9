//! Splitting a scene's cycles into the fixed-length segments of one training stage.

/// Half-open index ranges `[start, end)` into a scene's cycle list: consecutive segments of
/// `segment_s` seconds measured from the first cycle (`timestamps_us` must be non-decreasing).
/// The last, shorter remainder is kept as a segment of its own when it holds any cycle.
pub fn segment_ranges(timestamps_us: &[i64], segment_s: f64) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let Some(&t0) = timestamps_us.first() else {
        return out;
    };
    let seg_us = (segment_s * 1e6).round().max(1.0) as i64;
    let mut start = 0;
    let mut boundary = t0.saturating_add(seg_us);
    for (i, &t) in timestamps_us.iter().enumerate() {
        if t >= boundary {
            if i > start {
                out.push(start..i);
            }
            start = i;
            while t >= boundary {
                boundary = boundary.saturating_add(seg_us);
            }
        }
    }
    if start < timestamps_us.len() {
        out.push(start..timestamps_us.len());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_20_s_at_13_hz_into_ten_2_s_segments() {
        let ts: Vec<i64> = (0..260).map(|i| i * 76_923).collect(); // 13 Hz for 20 s
        let segs = segment_ranges(&ts, 2.0);
        assert_eq!(segs.len(), 10);
        assert_eq!(segs[0], 0..27); // ceil(2 s / 76.923 ms) = 27 cycles
        assert_eq!(segs.iter().map(|r| r.len()).sum::<usize>(), 260);
        assert!(segs.windows(2).all(|w| w[0].end == w[1].start));
    }

    #[test]
    fn one_long_segment_covers_the_scene() {
        let ts: Vec<i64> = (0..260).map(|i| i * 76_923).collect();
        assert_eq!(segment_ranges(&ts, 20.0), vec![0..260]);
        assert!(segment_ranges(&[], 2.0).is_empty());
    }

    #[test]
    fn huge_segments_do_not_overflow() {
        // `seg_us` saturates at i64::MAX; the boundary must not wrap around.
        let ts = [i64::MAX - 10, i64::MAX - 5, i64::MAX - 1];
        assert_eq!(segment_ranges(&ts, 1e13), vec![0..3]);
        assert_eq!(segment_ranges(&[0, 1, 2], 1e300), vec![0..3]);
    }
}
