//! Errors at 1 kHz on stderr without flooding it: the first message, then every Nth with the
//! count so far. A bus that fails every cycle would otherwise write a thousand lines a
//! second, hide everything else in the journal and cost the loop its deadline in `write`.

use std::fmt::Display;

/// Counts one kind of recurring error and prints a sample of them.
#[derive(Debug, Clone)]
pub struct ErrorThrottle {
    label: &'static str,
    every: u64,
    count: u64,
}

impl ErrorThrottle {
    /// Prints the first error under `label`, then every `every`th (at least every one).
    pub const fn new(label: &'static str, every: u64) -> Self {
        ErrorThrottle {
            label,
            every: if every == 0 { 1 } else { every },
            count: 0,
        }
    }

    /// Counts `error`; returns whether it was printed.
    pub fn report(&mut self, error: &dyn Display) -> bool {
        self.count += 1;
        if self.count == 1 {
            eprintln!("{}: {error}", self.label);
            true
        } else if self.count % self.every == 0 {
            eprintln!("{}: {error} ({} so far)", self.label, self.count);
            true
        } else {
            false
        }
    }

    /// Errors counted since start.
    pub fn count(&self) -> u64 {
        self.count
    }
}

#[cfg(test)]
mod tests {
    use super::ErrorThrottle;

    #[test]
    fn prints_the_first_then_every_nth_and_counts_all() {
        let mut t = ErrorThrottle::new("bus", 1000);
        let printed: Vec<u64> = (1..=2500u64).filter(|_| t.report(&"timeout")).collect();
        assert_eq!(printed, [1, 1000, 2000]);
        assert_eq!(t.count(), 2500);
        let mut each = ErrorThrottle::new("bus", 0);
        assert!((0..3).all(|_| each.report(&"x")));
    }
}
