//! Segment trees over priorities: sums for proportional sampling, minima for exact
//! importance-weight normalisation. Leaves are transition slots; O(log n) update and find.

#[derive(Debug, Clone)]
pub struct SumTree {
    size: usize,
    sum: Vec<f64>,
    min: Vec<f64>,
}

impl SumTree {
    pub fn new(capacity: usize) -> Self {
        let size = capacity.max(1).next_power_of_two();
        SumTree {
            size,
            sum: vec![0.0; 2 * size],
            min: vec![f64::INFINITY; 2 * size],
        }
    }

    pub fn capacity(&self) -> usize {
        self.size
    }

    pub fn total(&self) -> f64 {
        self.sum[1]
    }

    /// Smallest priority of a filled slot (infinity when empty).
    pub fn min(&self) -> f64 {
        self.min[1]
    }

    pub fn get(&self, i: usize) -> f64 {
        self.sum[self.size + i]
    }

    pub fn set(&mut self, i: usize, p: f64) {
        debug_assert!(p >= 0.0 && p.is_finite());
        let mut n = self.size + i;
        self.sum[n] = p;
        self.min[n] = p;
        while n > 1 {
            n /= 2;
            self.sum[n] = self.sum[2 * n] + self.sum[2 * n + 1];
            self.min[n] = self.min[2 * n].min(self.min[2 * n + 1]);
        }
    }

    /// The slot whose cumulative-priority interval holds `u` (0 <= u < total).
    pub fn find(&self, mut u: f64) -> usize {
        let mut n = 1;
        while n < self.size {
            let left = self.sum[2 * n];
            if u < left || self.sum[2 * n + 1] <= 0.0 {
                n *= 2;
            } else {
                u -= left;
                n = 2 * n + 1;
            }
        }
        n - self.size
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};

    proptest! {
        #[test]
        fn totals_and_minima_follow_updates(ps in proptest::collection::vec((0usize..37, 0.0f64..10.0), 1..200)) {
            let mut t = SumTree::new(37);
            let mut shadow = vec![0.0f64; 37];
            let mut filled = vec![false; 37];
            for (i, p) in ps {
                t.set(i, p);
                shadow[i] = p;
                filled[i] = true;
            }
            let total: f64 = shadow.iter().sum();
            prop_assert!((t.total() - total).abs() < 1e-9 * total.max(1.0));
            let min = shadow.iter().zip(&filled).filter(|(_, f)| **f).map(|(p, _)| *p).fold(f64::INFINITY, f64::min);
            prop_assert_eq!(t.min(), min);
        }

        #[test]
        fn find_returns_the_slot_whose_interval_holds_u(ps in proptest::collection::vec(0.01f64..5.0, 1..64), frac in 0.0f64..1.0) {
            let mut t = SumTree::new(ps.len());
            for (i, p) in ps.iter().enumerate() { t.set(i, *p); }
            let u = frac * t.total();
            let i = t.find(u);
            let before: f64 = ps[..i].iter().sum();
            prop_assert!(i < ps.len());
            prop_assert!(before <= u + 1e-9 && u < before + ps[i] + 1e-9);
        }
    }

    #[test]
    fn sampling_frequencies_are_proportional_to_priority() {
        let ps = [1.0, 2.0, 3.0, 0.0, 4.0];
        let mut t = SumTree::new(ps.len());
        for (i, p) in ps.iter().enumerate() {
            t.set(i, *p);
        }
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let mut counts = [0usize; 5];
        let n = 200_000;
        for _ in 0..n {
            counts[t.find(rng.random_range(0.0..t.total()))] += 1;
        }
        assert_eq!(counts[3], 0, "zero priority is never drawn");
        for (i, p) in ps.iter().enumerate() {
            let f = counts[i] as f64 / n as f64;
            assert!((f - p / 10.0).abs() < 0.005, "slot {i}: {f}");
        }
    }
}
