//! The soak test's judgement (issue 6), apart from running it: memory by role and
//! throughput over equal windows after a warm-up, and the verdict. `coordinator soak`
//! runs a job on two cores with faults injected and samples it; this module decides
//! whether what it sampled passes.
//!
//! The job fails if any role's resident memory grows more than [`MAX_RSS_GROWTH`] from
//! the first window to the last, throughput falls more than [`MAX_THROUGHPUT_DROP`] from
//! one window to the next, or any transition is unaccounted.

use std::collections::{BTreeMap, BTreeSet};

use glidepath_proto::v1::Accounting;

/// Most growth of a role's resident memory, first window to last.
pub const MAX_RSS_GROWTH: f64 = 0.10;
/// Most fall of throughput from one window to the next.
pub const MAX_THROUGHPUT_DROP: f64 = 0.20;

/// One sample of one process.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// Seconds since the soak started.
    pub t: f64,
    pub role: String,
    pub pid: i32,
    pub rss_kib: u64,
}

/// `count` windows of equal length between `warmup_s` and `duration_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Windows {
    pub warmup_s: f64,
    pub duration_s: f64,
    pub count: usize,
}

impl Windows {
    pub fn span_s(&self) -> f64 {
        (self.duration_s - self.warmup_s) / self.count.max(1) as f64
    }

    /// The window holding time `t`; `None` during the warm-up.
    pub fn of(&self, t: f64) -> Option<usize> {
        (t >= self.warmup_s && self.count > 0).then(|| (((t - self.warmup_s) / self.span_s()) as usize).min(self.count - 1))
    }
}

/// One role's resident memory by window.
#[derive(Clone, Debug, PartialEq)]
pub struct RoleMemory {
    pub role: String,
    /// Mean MiB in each window (`None`: no sample there).
    pub mean_mib: Vec<Option<f64>>,
    /// Growth from the first window with samples to the last.
    pub growth: Option<f64>,
}

/// Per role, the mean over each window of the role's summed RSS in each sample — for
/// actors, per actor process, since a killed actor comes back fresh and their number
/// varies.
pub fn memory_by_window(samples: &[Sample], windows: &Windows) -> Vec<RoleMemory> {
    let roles: BTreeSet<&str> = samples.iter().map(|s| s.role.as_str()).collect();
    roles
        .into_iter()
        .map(|role| {
            let mut per_window = vec![Vec::new(); windows.count];
            // Samples taken together (to a tenth of a second) are one reading of the role.
            let mut by_time: BTreeMap<u64, (u64, usize)> = BTreeMap::new();
            for s in samples.iter().filter(|s| s.role == role) {
                let e = by_time.entry((s.t * 10.0) as u64).or_default();
                e.0 += s.rss_kib;
                e.1 += 1;
            }
            for (t10, (sum, n)) in by_time {
                if let Some(w) = windows.of(t10 as f64 / 10.0) {
                    let kib = if role == "actor" { sum as f64 / n as f64 } else { sum as f64 };
                    per_window[w].push(kib / 1024.0);
                }
            }
            let mean_mib: Vec<Option<f64>> = per_window.iter().map(|v| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)).collect();
            let growth = match (mean_mib.iter().flatten().next(), mean_mib.iter().flatten().last()) {
                (Some(f), Some(l)) if *f > 0.0 => Some(l / f - 1.0),
                _ => None,
            };
            RoleMemory { role: role.to_owned(), mean_mib, growth }
        })
        .collect()
}

/// Environment steps per second in each window: between its first and last reading of
/// `(time, total steps)`.
pub fn throughput_by_window(readings: &[(f64, u64)], windows: &Windows) -> Vec<Option<f64>> {
    (0..windows.count)
        .map(|w| {
            let inside: Vec<&(f64, u64)> = readings.iter().filter(|(t, _)| windows.of(*t) == Some(w)).collect();
            match (inside.first(), inside.last()) {
                (Some(f), Some(l)) if l.0 > f.0 => Some(l.1.saturating_sub(f.1) as f64 / (l.0 - f.0)),
                _ => None,
            }
        })
        .collect()
}

/// Change of each window's rate from the last window before it that had one.
pub fn throughput_changes(rates: &[Option<f64>]) -> Vec<Option<f64>> {
    let mut previous: Option<f64> = None;
    rates
        .iter()
        .map(|rate| {
            let change = match (previous, rate) {
                (Some(p), Some(r)) if p > 0.0 => Some(r / p - 1.0),
                _ => None,
            };
            if rate.is_some() {
                previous = *rate;
            }
            change
        })
        .collect()
}

/// What the samples break of the limits, each in words; empty: passed.
pub fn failures(memory: &[RoleMemory], rates: &[Option<f64>], accounting: &Accounting) -> Vec<String> {
    let mut failures = Vec::new();
    for m in memory {
        if let Some(g) = m.growth.filter(|g| *g > MAX_RSS_GROWTH) {
            failures.push(format!("{} RSS grew {:.1} % (limit {:.0} %)", m.role, 100.0 * g, 100.0 * MAX_RSS_GROWTH));
        }
    }
    for (w, change) in throughput_changes(rates).iter().enumerate() {
        if let Some(c) = change.filter(|c| -c > MAX_THROUGHPUT_DROP) {
            failures.push(format!("throughput fell {:.1} % into window {w} (limit {:.0} %)", -100.0 * c, 100.0 * MAX_THROUGHPUT_DROP));
        }
    }
    if accounting.in_flight() != 0 {
        failures.push(format!("{} transitions unaccounted (produced {}, accounted {})", accounting.in_flight(), accounting.produced, accounting.accounted()));
    }
    failures
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: Windows = Windows { warmup_s: 10.0, duration_s: 40.0, count: 3 };

    fn sample(t: f64, role: &str, pid: i32, mib: u64) -> Sample {
        Sample { t, role: role.into(), pid, rss_kib: mib * 1024 }
    }

    #[test]
    fn windows_start_after_the_warm_up_and_the_last_holds_the_end() {
        assert_eq!((W.of(5.0), W.of(10.0), W.of(19.9), W.of(20.0), W.of(40.0), W.of(99.0)), (None, Some(0), Some(0), Some(1), Some(2), Some(2)));
    }

    #[test]
    fn memory_sums_a_roles_processes_but_averages_actors() {
        let samples = [sample(12.0, "learner", 1, 100), sample(12.0, "actor", 2, 50), sample(12.0, "actor", 3, 70), sample(35.0, "learner", 1, 105), sample(35.0, "actor", 4, 60)];
        let m = memory_by_window(&samples, &W);
        let actor = m.iter().find(|r| r.role == "actor").expect("actors");
        assert_eq!(actor.mean_mib, [Some(60.0), None, Some(60.0)], "two actors of 50 and 70 MiB read as one of 60");
        let learner = m.iter().find(|r| r.role == "learner").expect("learner");
        assert!((learner.growth.expect("growth") - 0.05).abs() < 1e-9);
        assert!(failures(&m, &[], &Accounting::default()).is_empty(), "5 % is within the limit");
        let leaking = [sample(12.0, "replay", 5, 100), sample(35.0, "replay", 5, 115)];
        let f = failures(&memory_by_window(&leaking, &W), &[], &Accounting::default());
        assert_eq!(f, ["replay RSS grew 15.0 % (limit 10 %)"]);
    }

    #[test]
    fn a_throughput_fall_past_the_limit_fails_measured_from_the_last_window_with_a_rate() {
        let readings = [(11.0, 1_000), (19.0, 9_000), (21.0, 11_000), (29.0, 19_000), (31.0, 21_000), (39.0, 26_000)];
        let rates = throughput_by_window(&readings, &W);
        assert_eq!(rates, [Some(1_000.0), Some(1_000.0), Some(625.0)]);
        assert_eq!(failures(&[], &rates, &Accounting::default()), ["throughput fell 37.5 % into window 2 (limit 20 %)"]);
        // A window without readings is skipped, not read as a fall to zero.
        assert_eq!(throughput_changes(&[Some(100.0), None, Some(90.0)]), [None, None, Some(90.0 / 100.0 - 1.0)]);
    }

    #[test]
    fn unaccounted_transitions_fail() {
        let accounting = Accounting { produced: 10, consumed: 7, ..Accounting::default() };
        let f = failures(&[], &[], &accounting);
        assert_eq!(f.len(), 1);
        assert!(f[0].starts_with("3 transitions unaccounted"), "{f:?}");
    }
}
