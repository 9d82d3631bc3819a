//! The long-step ratio test's breakpoints (`long_step`) and their selection:
//! the breakpoints a dual step passes, in expected O(k) for k candidates, by a
//! histogram of their weights on wide rows and a quickselect within a bin.

/// One eligible column of the ratio test: its breakpoint t = num / key, the slope
/// it takes away when flipped (`weight` = key (u - l), infinite when it cannot
/// flip), its index and `num`, `key` as in `Work::dual_ratio`
/// (the long-step ratio test, `long_step`).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Breakpoint {
    pub(super) t: f64,
    pub(super) weight: f64,
    pub(super) num: f64,
    pub(super) key: f64,
    pub(super) j: usize,
}

/// Below this many candidates in the active range the selection sorts them.
const SORT_BELOW: usize = 24;

/// Octaves of t the histogram resolves (t in [2^-OCTAVES/2, 2^OCTAVES/2), 4 bins
/// each; smaller t share the first bin, larger the last).
const OCTAVES: usize = 80;
/// Bins of the histogram.
const BINS: usize = 4 * OCTAVES + 2;
/// Up to this many candidates `select` goes straight to `select_breakpoint`
/// (and `long_step` bins none).
pub(super) const HISTOGRAM_ABOVE: usize = 96;

/// The candidates' weights summed by bins of their breakpoint t, monotone in t
/// (the float's exponent and two leading mantissa bits), built over the kept
/// candidates: the bin where the slope turns non-positive is found from
/// the sums alone, so only its few candidates are selected among.
#[derive(Debug, Default)]
pub(super) struct Histogram(Vec<[f64; 4]>);

impl Histogram {
    /// Every bin emptied, to add weights to.
    pub(super) fn cleared(&mut self) -> &mut [[f64; 4]; BINS] {
        self.0.clear();
        self.0.resize(BINS, [0.0; 4]);
        (&mut self.0[..]).try_into().expect("BINS bins")
    }

    /// The bin of t (0 for t <= 0 and NaN; +inf in the last).
    #[inline(always)]
    pub(super) fn bin(t: f64) -> usize {
        // Positive floats order as their bits; >> 50 keeps the exponent and
        // two mantissa bits, the offset puts 2^-OCTAVES/2 at bin 1.
        let first = (1023 - OCTAVES as u64 / 2) << 2;
        let bits = if t > 0.0 { t.to_bits() } else { 0 };
        ((bits >> 50).saturating_sub(first - 1) as usize).min(BINS - 1)
    }

    /// `select_breakpoint`'s result on `cand` (whose weights this histogram
    /// holds) for the initial slope `slope`: the bins wholly passed go first
    /// without being ordered, then the crossing bin's candidates are selected
    /// among, then the rest.
    pub(super) fn select(&self, cand: &mut [Breakpoint], slope: f64) -> (usize, f64) {
        if cand.len() <= HISTOGRAM_ABOVE {
            return select_breakpoint(cand, slope);
        }
        let (mut left, mut cross) = (slope, BINS);
        for (b, w) in self.0.iter().enumerate() {
            let w = (w[0] + w[1]) + (w[2] + w[3]);
            if left - w <= 0.0 {
                cross = b;
                break;
            }
            left -= w;
        }
        if cross == BINS {
            return (cand.len(), left);
        }
        // Three-way partition by bin: below `cross`, in it, above it.
        let (mut lt, mut i, mut gt) = (0, 0, cand.len());
        while i < gt {
            let b = Self::bin(cand[i].t);
            if b < cross {
                cand.swap(lt, i);
                lt += 1;
                i += 1;
            } else if b > cross {
                gt -= 1;
                cand.swap(i, gt);
            } else {
                i += 1;
            }
        }
        // The passed bins' weights again in this order, so `left` is the
        // slope the selection in the crossing bin starts from.
        let passed: f64 = cand[..lt].iter().map(|c| c.weight).sum();
        let (f, left) = select_breakpoint(&mut cand[lt..gt], slope - passed);
        let f = lt + f;
        if f == gt && gt < cand.len() {
            // Round-off passed the whole bin: the next breakpoint is the
            // smallest t above it.
            let rest = &mut cand[gt..];
            let k = (0..rest.len())
                .min_by(|&x, &y| rest[x].t.total_cmp(&rest[y].t))
                .unwrap_or(0);
            rest.swap(0, k);
        }
        (f, left)
    }
}

/// Reorders `cand` so that its first `f` entries are the breakpoints a long step
/// passes (all with t no larger than any other entry's, and delta minus their
/// weights > 0) and entry f, if any, is the breakpoint where the slope would turn
/// non-positive; returns (f, delta minus the passed weights). Expected O(len):
/// quickselect on t with the weights summed per side.
pub(super) fn select_breakpoint(cand: &mut [Breakpoint], mut slope: f64) -> (usize, f64) {
    let (mut lo, mut hi) = (0, cand.len());
    while hi - lo > SORT_BELOW {
        let mid = lo + (hi - lo) / 2;
        let (a, b, c) = (cand[lo].t, cand[mid].t, cand[hi - 1].t);
        let pivot = a.max(b.min(c)).min(b.max(c));
        // Three-way partition of [lo, hi): t < pivot, t == pivot, t > pivot.
        let (mut lt, mut i, mut gt) = (lo, lo, hi);
        while i < gt {
            if cand[i].t < pivot {
                cand.swap(lt, i);
                lt += 1;
                i += 1;
            } else if cand[i].t > pivot {
                gt -= 1;
                cand.swap(i, gt);
            } else {
                i += 1;
            }
        }
        let below: f64 = cand[lo..lt].iter().map(|c| c.weight).sum();
        if slope - below <= 0.0 {
            hi = lt;
            continue;
        }
        let equal: f64 = cand[lt..gt].iter().map(|c| c.weight).sum();
        if slope - below - equal <= 0.0 {
            // The breakpoint is among the ties at `pivot`: pass those below.
            slope -= below;
            lo = lt;
            hi = gt;
            break;
        }
        slope -= below + equal;
        lo = gt;
    }
    cand[lo..hi].sort_unstable_by(|x, y| x.t.total_cmp(&y.t));
    while lo < hi && slope - cand[lo].weight > 0.0 {
        slope -= cand[lo].weight;
        lo += 1;
    }
    if lo == hi && hi < cand.len() {
        // Only after the tie case: every tie passed (round-off in the sums).
        let rest = &mut cand[hi..];
        let k = (0..rest.len())
            .min_by(|&x, &y| rest[x].t.total_cmp(&rest[y].t))
            .unwrap_or(0);
        rest.swap(0, k);
    }
    (lo, slope)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random breakpoint sets: lengths up to `max_len`, t from a few values (ties),
    /// uniform, or spread over 60 octaves (with zeros); 2 % infinite weights.
    fn instances(max_len: usize) -> impl Iterator<Item = (usize, Vec<Breakpoint>, f64)> {
        let mut state = 12345u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..2000).map(move |trial| {
            let len = 1 + (next() * max_len as f64) as usize;
            let cand: Vec<Breakpoint> = (0..len)
                .map(|j| Breakpoint {
                    t: match trial % 3 {
                        0 => (next() * 5.0).floor(),
                        1 => next(),
                        _ if next() < 0.05 => 0.0,
                        _ => (2f64).powf(60.0 * next() - 30.0),
                    },
                    weight: if next() < 0.02 { f64::INFINITY } else { next() },
                    num: 0.0,
                    key: 1.0,
                    j,
                })
                .collect();
            (trial, cand, next() * len as f64 * 0.6)
        })
    }

    /// `select`'s result on `cand` against a sort of all breakpoints.
    fn check(
        trial: usize,
        mut cand: Vec<Breakpoint>,
        slope: f64,
        select: impl Fn(&mut [Breakpoint], f64) -> (usize, f64),
    ) {
        let len = cand.len();
        let mut sorted = cand.clone();
        sorted.sort_by(|x, y| x.t.total_cmp(&y.t));
        let (f, left) = select(&mut cand, slope);
        // The passed prefix: t no larger than the rest, weights within slope.
        let passed: f64 = cand[..f].iter().map(|c| c.weight).sum();
        assert!(
            (slope - passed - left).abs() <= 1e-9 * (1.0 + slope),
            "trial {trial}"
        );
        assert!(left > 0.0 || f == 0 && left == slope, "trial {trial}");
        let tmax = cand[..f]
            .iter()
            .map(|c| c.t)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(cand[f..].iter().all(|c| c.t >= tmax), "trial {trial}");
        if f < len {
            assert!(left - cand[f].weight <= 0.0, "trial {trial}");
            assert!(cand[f..].iter().all(|c| c.t >= cand[f].t), "trial {trial}");
            // The sorted walk passes as many breakpoints' worth of t.
            let mut s = slope;
            let mut k = 0;
            while k < len && s - sorted[k].weight > 0.0 {
                s -= sorted[k].weight;
                k += 1;
            }
            assert_eq!(sorted[k].t, cand[f].t, "trial {trial}");
        } else {
            assert!(passed < slope, "trial {trial}");
        }
    }

    /// The quickselect against a sort of all breakpoints, on random instances
    /// with ties and infinite weights.
    #[test]
    fn selection_matches_a_full_sort() {
        for (trial, cand, slope) in instances(300) {
            check(trial, cand, slope, select_breakpoint);
        }
    }

    /// The histogram's selection (binned while the candidates are built) against
    /// a sort of all breakpoints, on instances mostly past `HISTOGRAM_ABOVE`.
    #[test]
    fn histogram_selection_matches_a_full_sort() {
        for (trial, cand, slope) in instances(3000) {
            let mut hist = Histogram::default();
            let bins = hist.cleared();
            for c in &cand {
                bins[Histogram::bin(c.t)][c.j % 4] += c.weight;
            }
            check(trial, cand, slope, |c, s| hist.select(c, s));
        }
    }

    /// Bins are monotone in t, from 0 through tiny and huge t.
    #[test]
    fn bins_are_monotone_in_t() {
        let mut t = 0.0f64;
        let mut last = Histogram::bin(t);
        assert_eq!(last, 0);
        assert_eq!(Histogram::bin(-0.0), 0);
        assert_eq!(Histogram::bin(f64::INFINITY), BINS - 1);
        t = f64::MIN_POSITIVE;
        while t < 1e300 {
            let b = Histogram::bin(t);
            assert!(b >= last && b < BINS, "t {t}");
            last = b;
            t *= 1.01;
        }
        assert_eq!(last, BINS - 1);
        assert_eq!(Histogram::bin(1.0), Histogram::bin(1.2));
        assert!(Histogram::bin(1.0) < Histogram::bin(1.3));
    }
}
