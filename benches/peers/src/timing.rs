//! Interleaved timing: every solver of a group is timed once per round, in alternating order,
//! each time over a batch of repetitions long enough to read the clock well.

use std::hint::black_box;
use std::time::Instant;

/// One timed contender.
pub struct Contender<'a> {
    run: Box<dyn FnMut() + 'a>,
    reps: u32,
    /// Seconds per drive, one entry per round.
    pub times: Vec<f64>,
}

impl<'a> Contender<'a> {
    /// A contender that runs `f` once per repetition.
    pub fn new<R>(mut f: impl FnMut() -> R + 'a) -> Self {
        Contender {
            run: Box::new(move || {
                black_box(f());
            }),
            reps: 1,
            times: Vec::new(),
        }
    }

    fn per_drive(&mut self) -> f64 {
        let start = Instant::now();
        for _ in 0..self.reps {
            (self.run)();
        }
        start.elapsed().as_secs_f64() / f64::from(self.reps)
    }

    /// Repetitions per batch.
    pub fn reps(&self) -> u32 {
        self.reps
    }
}

/// Summary of one contender's rounds.
#[derive(Debug, Clone, Copy)]
pub struct Summary {
    /// Median seconds per drive.
    pub median: f64,
    /// Fastest round.
    pub min: f64,
    /// Slowest round.
    pub max: f64,
}

/// The median of `v` (the upper middle for an even count).
pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

impl Summary {
    /// Of a list of per-round times.
    pub fn of(times: &[f64]) -> Summary {
        Summary {
            median: median(times),
            min: times.iter().copied().fold(f64::INFINITY, f64::min),
            max: times.iter().copied().fold(0.0, f64::max),
        }
    }
}

/// Time `contenders` in `rounds` rounds: a warm-up run each, a batch size from a probe so that
/// a batch lasts about `batch_seconds`, then every round runs each contender's batch once,
/// forwards on even rounds and backwards on odd ones.
pub fn interleave(contenders: &mut [Contender<'_>], rounds: usize, batch_seconds: f64) {
    for c in contenders.iter_mut() {
        c.reps = 1;
        c.per_drive();
        let probe = c.per_drive();
        c.reps = ((batch_seconds / probe.max(1e-9)).ceil() as u32).clamp(1, 100_000);
        c.times.clear();
    }
    let n = contenders.len();
    for r in 0..rounds {
        for j in 0..n {
            let i = if r % 2 == 0 { j } else { n - 1 - j };
            let t = contenders[i].per_drive();
            contenders[i].times.push(t);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_and_range() {
        let s = Summary::of(&[3.0, 1.0, 2.0, 10.0, 0.5]);
        assert_eq!((s.median, s.min, s.max), (2.0, 0.5, 10.0));
    }

    /// Rounds alternate their order: with a shared log, round 0 runs a then b, round 1 b then a.
    #[test]
    fn rounds_alternate() {
        let log = std::cell::RefCell::new(Vec::new());
        let mut cs = vec![
            Contender::new(|| log.borrow_mut().push('a')),
            Contender::new(|| log.borrow_mut().push('b')),
        ];
        interleave(&mut cs, 2, 0.0);
        assert_eq!(cs[0].times.len(), 2);
        drop(cs);
        // Two probe runs each, then one repetition per batch.
        assert_eq!(log.into_inner().iter().collect::<String>(), "aabbabba");
    }
}
