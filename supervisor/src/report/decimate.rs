//! Min/max decimation of long series for the figures: a run of any length is drawn from a
//! bounded number of points that keeps its envelope (peaks and chattering bands stay visible).

/// Buckets per series: a figure gets at most twice as many points.
pub const BUCKETS: usize = 2000;

/// A series decimated while it is read: every `bucket` consecutive points become the two that
/// hold the bucket's smallest and largest finite y, in x order. With `bucket = 1` every point is
/// kept as it is.
#[derive(Debug, Clone)]
pub struct Decimated {
    bucket: usize,
    filled: usize,
    min: Option<(f64, f64)>,
    max: Option<(f64, f64)>,
    points: Vec<(f64, f64)>,
}

impl Decimated {
    /// A series of `total` points kept to about `2 * buckets` points.
    pub fn new(total: usize, buckets: usize) -> Decimated {
        let bucket = total.div_ceil(buckets.max(1)).max(1);
        Decimated { bucket, filled: 0, min: None, max: None, points: Vec::with_capacity(2 * total.min(buckets.max(1)) + 2) }
    }

    /// Appends the point `(x, y)`.
    pub fn push(&mut self, x: f64, y: f64) {
        if self.bucket == 1 {
            self.points.push((x, y));
            return;
        }
        if y.is_finite() {
            if self.min.is_none_or(|m| y < m.1) {
                self.min = Some((x, y));
            }
            if self.max.is_none_or(|m| y > m.1) {
                self.max = Some((x, y));
            }
        }
        self.filled += 1;
        if self.filled == self.bucket {
            self.flush();
        }
    }

    fn flush(&mut self) {
        match (self.min.take(), self.max.take()) {
            (Some(a), Some(b)) if a.0 == b.0 => self.points.push(a),
            (Some(a), Some(b)) => {
                let (first, second) = if a.0 < b.0 { (a, b) } else { (b, a) };
                self.points.push(first);
                self.points.push(second);
            }
            _ => {}
        }
        self.filled = 0;
    }

    /// The decimated points.
    pub fn finish(mut self) -> Vec<(f64, f64)> {
        self.flush();
        self.points
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_series_is_kept_point_for_point() {
        let mut d = Decimated::new(5, 10);
        for k in 0..5 {
            d.push(k as f64, (k * k) as f64);
        }
        assert_eq!(d.finish(), vec![(0.0, 0.0), (1.0, 1.0), (2.0, 4.0), (3.0, 9.0), (4.0, 16.0)]);
    }

    #[test]
    fn a_long_series_keeps_each_buckets_extremes_in_time_order() {
        // 1000 points in 10 buckets of 100: a spike of +5 at 250 and a dip of -3 at 720 survive.
        let mut d = Decimated::new(1000, 10);
        for k in 0..1000 {
            let y = match k {
                250 => 5.0,
                720 => -3.0,
                _ => (k as f64 * 0.01).sin() * 0.1,
            };
            d.push(k as f64, y);
        }
        let p = d.finish();
        assert!(p.len() <= 20, "{}", p.len());
        assert!(p.windows(2).all(|w| w[0].0 < w[1].0), "time order");
        assert!(p.contains(&(250.0, 5.0)) && p.contains(&(720.0, -3.0)));
        let max = p.iter().map(|q| q.1).fold(f64::MIN, f64::max);
        assert_eq!(max, 5.0);
    }

    #[test]
    fn non_finite_values_do_not_hide_a_bucket() {
        let mut d = Decimated::new(6, 2);
        for (k, y) in [1.0, f64::NAN, 2.0, f64::INFINITY, f64::NAN, f64::NAN].into_iter().enumerate() {
            d.push(k as f64, y);
        }
        // Buckets of 3: {1, NaN, 2} gives two points; {inf, NaN, NaN} has no finite value.
        assert_eq!(d.finish(), vec![(0.0, 1.0), (2.0, 2.0)]);
    }
}
