//! A fixed-size latency histogram that the loop can fill without
//! allocating: 1 µs buckets to 100 µs, 10 µs to 1 ms, 100 µs to 10 ms, then
//! one overflow bucket; plus the exact maximum.

use serde::Serialize;

const FINE: usize = 100; // 0..100 µs by 1
const MID: usize = 90; // 100..1000 µs by 10
const COARSE: usize = 90; // 1000..10000 µs by 100
/// Number of buckets, overflow included.
pub const BUCKETS: usize = FINE + MID + COARSE + 1;

/// Latency histogram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatencyHistogram {
    counts: [u32; BUCKETS],
    total: u64,
    sum_ns: u64,
    max_ns: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        LatencyHistogram {
            counts: [0; BUCKETS],
            total: 0,
            sum_ns: 0,
            max_ns: 0,
        }
    }
}

/// Percentiles of a histogram (µs, upper bucket edges).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct LatencySummary {
    /// Samples.
    pub count: u64,
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// 99.9th percentile.
    pub p999_us: f64,
    /// Maximum (exact).
    pub max_us: f64,
}

fn bucket(us: u64) -> usize {
    let us = us as usize;
    if us < FINE {
        us
    } else if us < 1000 {
        FINE + (us - 100) / 10
    } else if us < 10_000 {
        FINE + MID + (us - 1000) / 100
    } else {
        BUCKETS - 1
    }
}

fn upper_edge_us(b: usize) -> f64 {
    if b < FINE {
        (b + 1) as f64
    } else if b < FINE + MID {
        (100 + (b - FINE + 1) * 10) as f64
    } else if b < BUCKETS - 1 {
        (1000 + (b - FINE - MID + 1) * 100) as f64
    } else {
        f64::INFINITY
    }
}

impl LatencyHistogram {
    /// Count one latency.
    pub fn record(&mut self, latency_ns: u64) {
        let b = bucket(latency_ns / 1000);
        self.counts[b] = self.counts[b].saturating_add(1);
        self.total += 1;
        self.sum_ns = self.sum_ns.saturating_add(latency_ns);
        self.max_ns = self.max_ns.max(latency_ns);
    }

    /// Sum of all latencies (s).
    pub fn sum_s(&self) -> f64 {
        self.sum_ns as f64 * 1e-9
    }

    /// Bucket counts with their upper edges (µs), for Prometheus-style export.
    pub fn buckets(&self) -> impl Iterator<Item = (f64, u32)> + '_ {
        self.counts.iter().enumerate().map(|(i, &c)| (upper_edge_us(i), c))
    }

    /// The percentile `q` in [0, 1] (µs, bucket upper edge, capped at the
    /// maximum).
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.total == 0 {
            return 0.0;
        }
        let target = ((q * self.total as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        let max_us = self.max_ns as f64 / 1000.0;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += c as u64;
            if seen >= target {
                return upper_edge_us(i).min(max_us);
            }
        }
        max_us
    }

    /// Percentile summary.
    pub fn summary(&self) -> LatencySummary {
        LatencySummary {
            count: self.total,
            p50_us: self.quantile_us(0.5),
            p99_us: self.quantile_us(0.99),
            p999_us: self.quantile_us(0.999),
            max_us: self.max_ns as f64 / 1000.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_a_known_distribution() {
        let mut h = LatencyHistogram::default();
        for us in 0..1000u64 {
            h.record(us * 1000 + 500);
        }
        let s = h.summary();
        assert_eq!(s.count, 1000);
        assert!((s.p50_us - 500.0).abs() <= 10.0, "{s:?}");
        assert!((s.p99_us - 990.0).abs() <= 10.0, "{s:?}");
        assert!((s.max_us - 999.5).abs() < 1e-9);
    }

    #[test]
    fn buckets_cover_every_value() {
        for us in [0u64, 99, 100, 999, 1000, 9999, 10_000, 1_000_000] {
            let b = bucket(us);
            assert!(b < BUCKETS);
            assert!(upper_edge_us(b) > us as f64, "{us} in bucket {b}");
        }
    }
}
