//! Link faults for tests and studies: message loss, delay and the
//! reordering that jittered delay makes, applied where messages are
//! received (docs/fleet.md).
//!
//! A message is dropped with probability `loss`; one that is kept is
//! released `delay + U(0, jitter)` after it arrived, so two messages less
//! than `jitter` apart can swap places. The coin and the jitter come from
//! a seeded stream, so a faulty link drops the same messages of the same
//! sequence every time.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::time::{Duration, Instant};

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// What a faulty link does to each message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Faults {
    /// Probability that a message is lost, in [0, 1).
    pub loss: f64,
    /// Least added delay.
    pub delay: Duration,
    /// Largest extra delay on top of `delay` (uniform), which reorders
    /// messages closer together than it.
    pub jitter: Duration,
}

impl Faults {
    /// No faults.
    pub const NONE: Faults = Faults {
        loss: 0.0,
        delay: Duration::ZERO,
        jitter: Duration::ZERO,
    };

    /// `loss` (a probability) and `delay_ms` of delay, jittered by half the
    /// delay; errors name the bad value.
    pub fn new(loss: f64, delay_ms: f64) -> Result<Self, String> {
        if !(loss.is_finite() && (0.0..1.0).contains(&loss)) {
            return Err(format!("--loss {loss}: must be a probability in [0, 1)"));
        }
        if !(delay_ms.is_finite() && (0.0..=60_000.0).contains(&delay_ms)) {
            return Err(format!("--delay {delay_ms}: must be milliseconds in [0, 60000]"));
        }
        let delay = Duration::from_secs_f64(delay_ms / 1000.0);
        Ok(Faults {
            loss,
            delay,
            jitter: delay / 2,
        })
    }

    /// Whether the link is perfect.
    pub fn is_none(&self) -> bool {
        self.loss == 0.0 && self.delay.is_zero() && self.jitter.is_zero()
    }
}

/// Messages held back by a faulty link until their release time.
pub struct DelayLine<T> {
    faults: Faults,
    rng: Pcg64Mcg,
    held: BinaryHeap<Reverse<(Instant, u64, Held<T>)>>,
    seq: u64,
    lost: u64,
    passed: u64,
}

/// A held message (ordered by release time and arrival only).
struct Held<T>(T);

impl<T> PartialEq for Held<T> {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}
impl<T> Eq for Held<T> {}
impl<T> PartialOrd for Held<T> {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl<T> Ord for Held<T> {
    fn cmp(&self, _: &Self) -> std::cmp::Ordering {
        std::cmp::Ordering::Equal
    }
}

impl<T> DelayLine<T> {
    /// A line with `faults`, its coin seeded by `seed`.
    pub fn new(faults: Faults, seed: u64) -> Self {
        DelayLine {
            faults,
            rng: Pcg64Mcg::seed_from_u64(seed),
            held: BinaryHeap::new(),
            seq: 0,
            lost: 0,
            passed: 0,
        }
    }

    /// A message arrived at `now`: dropped, or held until its release.
    pub fn push(&mut self, now: Instant, message: T) {
        if self.faults.loss > 0.0 && self.rng.random::<f64>() < self.faults.loss {
            self.lost += 1;
            return;
        }
        let extra = if self.faults.jitter.is_zero() {
            Duration::ZERO
        } else {
            self.faults.jitter.mul_f64(self.rng.random::<f64>())
        };
        self.seq += 1;
        self.held.push(Reverse((
            now + self.faults.delay + extra,
            self.seq,
            Held(message),
        )));
    }

    /// The next message released by `now`, if any.
    pub fn pop(&mut self, now: Instant) -> Option<T> {
        self.pop_released(now).map(|(_, m)| m)
    }

    /// The next message released by `now`, with its release time: the
    /// moment the faulty link delivered it, which is what its receiver
    /// may know of its arrival.
    pub fn pop_released(&mut self, now: Instant) -> Option<(Instant, T)> {
        match self.held.peek() {
            Some(Reverse((at, _, _))) if *at <= now => {
                self.passed += 1;
                self.held.pop().map(|Reverse((at, _, Held(m)))| (at, m))
            }
            _ => None,
        }
    }

    /// When the next held message is due.
    pub fn next_release(&self) -> Option<Instant> {
        self.held.peek().map(|Reverse((at, _, _))| *at)
    }

    /// Messages dropped so far.
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// Messages released so far.
    pub fn passed(&self) -> u64 {
        self.passed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_perfect_line_passes_everything_at_once_and_in_order() {
        let mut l = DelayLine::new(Faults::NONE, 1);
        let t0 = Instant::now();
        for k in 0..100 {
            l.push(t0, k);
        }
        let got: Vec<i32> = std::iter::from_fn(|| l.pop(t0)).collect();
        assert_eq!(got, (0..100).collect::<Vec<_>>());
        assert_eq!(l.lost(), 0);
    }

    #[test]
    fn a_lossy_line_drops_about_its_share_and_the_same_ones_for_a_seed() {
        let run = |seed| {
            let mut l = DelayLine::new(Faults::new(0.2, 0.0).unwrap(), seed);
            let t0 = Instant::now();
            (0..10_000).for_each(|k| l.push(t0, k));
            let kept: Vec<i32> = std::iter::from_fn(|| l.pop(t0)).collect();
            (l.lost(), kept)
        };
        let (lost, kept) = run(7);
        // 2000 expected, standard deviation 40.
        assert!((1800..2200).contains(&lost), "lost {lost}");
        assert_eq!(kept.len() as u64 + lost, 10_000);
        assert_eq!(run(7).1, kept);
        assert_ne!(run(8).1, kept);
    }

    #[test]
    fn a_delayed_line_holds_messages_for_the_delay_and_reorders_close_ones() {
        let f = Faults::new(0.0, 200.0).unwrap();
        let mut l = DelayLine::new(f, 3);
        let t0 = Instant::now();
        for k in 0..50u32 {
            l.push(t0 + Duration::from_millis(k as u64), k);
        }
        assert_eq!(l.pop(t0 + Duration::from_millis(199)), None);
        let end = t0 + Duration::from_millis(400);
        let got: Vec<u32> = std::iter::from_fn(|| l.pop(end)).collect();
        assert_eq!(got.len(), 50);
        assert!(got.windows(2).any(|w| w[0] > w[1]), "no reordering: {got:?}");
        for bad in [(-0.1, 0.0), (1.0, 0.0), (0.1, -5.0), (f64::NAN, 1.0)] {
            assert!(Faults::new(bad.0, bad.1).is_err());
        }
    }
}
