//! Axes: the values one key takes across a sweep — a list, a linear or logarithmic range
//! with a count, or a uniform random or Latin-hypercube sample with a seed.

use serde::Deserialize;

/// How a range or a sample spreads between its ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scale {
    /// Evenly in the value.
    #[default]
    Linear,
    /// Evenly in log10 of the value (both ends > 0).
    Log,
}

/// How an axis makes its values.
#[derive(Debug, Clone, PartialEq)]
pub enum Spread {
    /// The values as listed.
    List(Vec<toml::Value>),
    /// `count` values from `from` to `to`, both included.
    Range {
        /// First value.
        from: f64,
        /// Last value.
        to: f64,
        /// How many (1: `from` alone).
        count: u64,
        /// Even in the value or in its logarithm.
        scale: Scale,
    },
    /// `count` independent uniform draws in `[from, to)`.
    Random {
        /// Lower end.
        from: f64,
        /// Upper end.
        to: f64,
        /// How many.
        count: u64,
        /// Seed of the generator.
        seed: u64,
        /// Uniform in the value or in its logarithm.
        scale: Scale,
    },
    /// A Latin-hypercube sample: `[from, to)` cut into `count` equal strata, one uniform draw
    /// in each, in a random order. Zipped axes of one count with their own streams form a
    /// Latin hypercube over all of them.
    LatinHypercube {
        /// Lower end.
        from: f64,
        /// Upper end.
        to: f64,
        /// How many (and how many strata).
        count: u64,
        /// Seed of the generator.
        seed: u64,
        /// Strata even in the value or in its logarithm.
        scale: Scale,
    },
}

impl Spread {
    /// How many values.
    pub fn count(&self) -> u64 {
        match self {
            Spread::List(v) => v.len() as u64,
            Spread::Range { count, .. }
            | Spread::Random { count, .. }
            | Spread::LatinHypercube { count, .. } => *count,
        }
    }

    /// The ends of a numeric spread (`None` for a list).
    pub fn ends(&self) -> Option<(f64, f64)> {
        match *self {
            Spread::List(_) => None,
            Spread::Range { from, to, .. }
            | Spread::Random { from, to, .. }
            | Spread::LatinHypercube { from, to, .. } => Some((from, to)),
        }
    }

    /// The values. `stream` tells the random stream of one axis from another's, so that two
    /// sampled axes with one seed are not the same sample.
    pub fn values(&self, stream: u64) -> Vec<toml::Value> {
        match self {
            Spread::List(v) => v.clone(),
            &Spread::Range {
                from,
                to,
                count,
                scale,
            } => (0..count)
                .map(|k| {
                    if k == 0 {
                        from
                    } else if k + 1 == count {
                        to
                    } else {
                        scale.between(from, to, k as f64 / (count - 1) as f64)
                    }
                })
                .map(toml::Value::Float)
                .collect(),
            &Spread::Random {
                from,
                to,
                count,
                seed,
                scale,
            } => {
                let mut rng = SplitMix64::new(seed ^ stream);
                (0..count)
                    .map(|_| toml::Value::Float(scale.between(from, to, rng.next_f64())))
                    .collect()
            }
            &Spread::LatinHypercube {
                from,
                to,
                count,
                seed,
                scale,
            } => {
                let mut rng = SplitMix64::new(seed ^ stream);
                let mut strata: Vec<u64> = (0..count).collect();
                // Fisher–Yates: a uniform random order of the strata.
                for i in (1..strata.len()).rev() {
                    let j = rng.below(i as u64 + 1) as usize;
                    strata.swap(i, j);
                }
                let n = count as f64;
                strata
                    .into_iter()
                    .map(|s| {
                        let u = (s as f64 + rng.next_f64()) / n;
                        toml::Value::Float(scale.between(from, to, u))
                    })
                    .collect()
            }
        }
    }
}

impl Scale {
    /// The point a fraction `u` of the way from `from` to `to`.
    fn between(self, from: f64, to: f64, u: f64) -> f64 {
        match self {
            Scale::Linear => from + (to - from) * u,
            Scale::Log => {
                let (a, b) = (from.log10(), to.log10());
                10f64.powf(a + (b - a) * u)
            }
        }
    }
}

/// SplitMix64 (Steele, Lea and Flood, 2014; Vigna's reference `splitmix64.c`): a tiny
/// generator whose output is fixed by its seed on every platform and in every release, which
/// a sweep's run table must be.
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64 { state: seed }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`: the top 53 bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `0..n` (`n` ≥ 1), without modulo bias (Lemire's rejection).
    pub fn below(&mut self, n: u64) -> u64 {
        let threshold = n.wrapping_neg() % n;
        loop {
            let m = u128::from(self.next_u64()) * u128::from(n);
            if (m as u64) >= threshold {
                return (m >> 64) as u64;
            }
        }
    }
}

/// FNV-1a, 64 bits: a hash fixed by its definition (unlike std's `DefaultHasher`), for the
/// spec's fingerprint and the axes' random streams.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn floats(v: &[toml::Value]) -> Vec<f64> {
        v.iter().map(|x| x.as_float().unwrap()).collect()
    }

    #[test]
    fn splitmix64_matches_the_reference_sequence() {
        // Rosetta Code, "Pseudo-random numbers/Splitmix64", from Vigna's splitmix64.c.
        let mut rng = SplitMix64::new(1_234_567);
        let first: Vec<u64> = (0..5).map(|_| rng.next_u64()).collect();
        assert_eq!(
            first,
            [
                6_457_827_717_110_365_317,
                3_203_168_211_198_807_973,
                9_817_491_932_198_370_423,
                4_593_380_528_125_082_431,
                16_408_922_859_458_223_821,
            ]
        );
        // The same page's float check: floor(5 u) over 100 000 draws from seed 987654321.
        let mut rng = SplitMix64::new(987_654_321);
        let mut counts = [0u32; 5];
        for _ in 0..100_000 {
            counts[(rng.next_f64() * 5.0) as usize] += 1;
        }
        assert_eq!(counts, [20_027, 19_892, 20_073, 19_978, 20_030]);
    }

    #[test]
    fn fnv1a_matches_published_vectors() {
        // Fowler, Noll and Vo's test suite: "" and "a".
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a(b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn ranges_hit_their_ends_and_space_evenly() {
        let lin = Spread::Range {
            from: 1.0,
            to: 2.0,
            count: 5,
            scale: Scale::Linear,
        };
        assert_eq!(floats(&lin.values(0)), [1.0, 1.25, 1.5, 1.75, 2.0]);
        let log = Spread::Range {
            from: 1e-4,
            to: 1e-1,
            count: 4,
            scale: Scale::Log,
        };
        let v = floats(&log.values(0));
        assert_eq!((v[0], v[3]), (1e-4, 1e-1));
        for w in v.windows(2) {
            assert!((w[1] / w[0] - 10.0).abs() < 1e-12, "{v:?}");
        }
        let one = Spread::Range {
            from: 3.0,
            to: 4.0,
            count: 1,
            scale: Scale::Linear,
        };
        assert_eq!(floats(&one.values(0)), [3.0]);
    }

    #[test]
    fn latin_hypercube_puts_one_value_in_each_stratum() {
        for (scale, from, to) in [(Scale::Linear, 10.0, 20.0), (Scale::Log, 1e-3, 1e1)] {
            let n = 1000;
            let lhs = Spread::LatinHypercube {
                from,
                to,
                count: n,
                seed: 42,
                scale,
            };
            let mut seen = vec![false; n as usize];
            for v in floats(&lhs.values(7)) {
                let u = match scale {
                    Scale::Linear => (v - from) / (to - from),
                    Scale::Log => (v.log10() - from.log10()) / (to.log10() - from.log10()),
                };
                let stratum = (u * n as f64).floor() as usize;
                assert!(!seen[stratum], "two values in stratum {stratum}");
                seen[stratum] = true;
            }
            assert!(seen.iter().all(|s| *s));
        }
    }

    #[test]
    fn samples_are_fixed_by_seed_and_stream() {
        let s = |seed| Spread::Random {
            from: 0.0,
            to: 1.0,
            count: 50,
            seed,
            scale: Scale::Linear,
        };
        assert_eq!(s(1).values(5), s(1).values(5));
        assert_ne!(s(1).values(5), s(2).values(5));
        assert_ne!(s(1).values(5), s(1).values(6));
        // Uniform: the mean of 50 000 draws within 4 standard errors of 1/2.
        let big = Spread::Random {
            from: 0.0,
            to: 1.0,
            count: 50_000,
            seed: 3,
            scale: Scale::Linear,
        };
        let v = floats(&big.values(0));
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        assert!(
            (mean - 0.5).abs() < 4.0 * (1.0 / 12.0f64 / 50_000.0).sqrt(),
            "{mean}"
        );
        assert!(v.iter().all(|x| (0.0..1.0).contains(x)));
    }

    #[test]
    fn below_is_in_range_and_unbiased() {
        let mut rng = SplitMix64::new(9);
        let mut counts = [0u32; 3];
        for _ in 0..30_000 {
            counts[rng.below(3) as usize] += 1;
        }
        // Each within 5 standard deviations of 10 000.
        let sd = (30_000.0 * (1.0 / 3.0) * (2.0 / 3.0f64)).sqrt();
        for c in counts {
            assert!((f64::from(c) - 10_000.0).abs() < 5.0 * sd, "{counts:?}");
        }
    }
}
