//! A plotted curve in bounded memory: the samples go into buckets of equal
//! count, each keeping its lowest and highest point, and when the buckets
//! are full, neighbours merge and the bucket doubles. A spike survives any
//! length of recording; the plot's bounds are the data's.
//!
//! Written here rather than taken from a crate: the decimation crates
//! (`lttb`, `minmax-lttb`) want the whole series in memory, which is what
//! this is for avoiding.

/// One bucket's extremes, each with its time.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bucket {
    low: (f64, f64),
    high: (f64, f64),
}

impl Bucket {
    fn of(point: (f64, f64)) -> Self {
        Self {
            low: point,
            high: point,
        }
    }

    fn take(&mut self, point: (f64, f64)) {
        if point.1.total_cmp(&self.low.1).is_lt() {
            self.low = point;
        }
        if point.1.total_cmp(&self.high.1).is_gt() {
            self.high = point;
        }
    }

    fn merge(self, later: Bucket) -> Self {
        let mut merged = self;
        merged.take(later.low);
        merged.take(later.high);
        merged
    }
}

/// A curve of at most `2 × buckets` points, however many samples it saw.
#[derive(Debug, Clone)]
pub struct Downsampled {
    buckets: Vec<Bucket>,
    max_buckets: usize,
    /// Samples per bucket.
    width: u64,
    filling: Option<(Bucket, u64)>,
    /// The first and the last sample, kept so the curve spans its time.
    ends: Option<((f64, f64), (f64, f64))>,
    pub samples: u64,
}

/// Buckets per curve: four per pixel column of the 1200-pixel figures.
pub const BUCKETS: usize = 4096;

impl Default for Downsampled {
    fn default() -> Self {
        Self::new(BUCKETS)
    }
}

impl Downsampled {
    pub fn new(max_buckets: usize) -> Self {
        Self {
            buckets: Vec::new(),
            max_buckets: max_buckets.max(2),
            width: 1,
            filling: None,
            ends: None,
            samples: 0,
        }
    }

    pub fn push(&mut self, t: f64, value: f64) {
        self.samples += 1;
        let first = self.ends.map_or((t, value), |(first, _)| first);
        self.ends = Some((first, (t, value)));
        match &mut self.filling {
            Some((bucket, count)) => {
                bucket.take((t, value));
                *count += 1;
            }
            None => self.filling = Some((Bucket::of((t, value)), 1)),
        }
        if let Some((bucket, count)) = self.filling
            && count == self.width
        {
            self.buckets.push(bucket);
            self.filling = None;
            if self.buckets.len() == self.max_buckets {
                self.halve();
            }
        }
    }

    /// Neighbouring buckets merge: half as many, twice as wide.
    fn halve(&mut self) {
        self.buckets = self
            .buckets
            .chunks(2)
            .map(|pair| match pair {
                [a, b] => a.merge(*b),
                [a] => *a,
                _ => unreachable!("chunks of two"),
            })
            .collect();
        self.width *= 2;
    }

    /// The points to draw, in time order: the first sample, each bucket's
    /// extremes, the last sample.
    pub fn points(&self) -> Vec<(f64, f64)> {
        let Some((first, last)) = self.ends else {
            return Vec::new();
        };
        let filling = self.filling.map(|(bucket, _)| bucket);
        let mut out = Vec::with_capacity(2 * (self.buckets.len() + 2));
        let mut put = |point: (f64, f64)| {
            if out.last() != Some(&point) {
                out.push(point);
            }
        };
        put(first);
        for bucket in self.buckets.iter().chain(filling.iter()) {
            let (earlier, later) = if bucket.low.0 <= bucket.high.0 {
                (bucket.low, bucket.high)
            } else {
                (bucket.high, bucket.low)
            };
            put(earlier);
            put(later);
        }
        put(last);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_curve_is_kept_whole() {
        let mut curve = Downsampled::new(8);
        for k in 0..7 {
            curve.push(k as f64, (k * k) as f64);
        }
        let points: Vec<(f64, f64)> = (0..7).map(|k| (k as f64, (k * k) as f64)).collect();
        assert_eq!(curve.points(), points);
    }

    #[test]
    fn a_long_curve_stays_bounded_and_keeps_its_spike_and_its_bounds() {
        let mut curve = Downsampled::new(64);
        let n = 1_000_003u64;
        for k in 0..n {
            let value = if k == 777_777 {
                50.0
            } else {
                (k as f64 * 1e-3).sin()
            };
            curve.push(k as f64, value);
        }
        let points = curve.points();
        assert!(points.len() <= 2 * 64 + 4, "{} points", points.len());
        assert!(points.contains(&(777_777.0, 50.0)), "the spike is kept");
        assert!(points.windows(2).all(|w| w[0].0 < w[1].0), "in time order");
        let low = points.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        assert!(low < -0.999_999, "the lowest point too: {low}");
        assert_eq!(points.last().unwrap().0, (n - 1) as f64, "the last sample");
        assert_eq!(curve.samples, n);
    }
}
