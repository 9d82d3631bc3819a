//! Partial results of chunks this process computed and stored, kept in memory
//! until their job merges, so that the merge reads from the database only the
//! chunks that other processes computed (reading the four parts of a
//! 100,000-direction sweep back from SQLite took 0.1-0.15 s). The bytes are the
//! ones stored, so the merge sees the same input either way.

use std::collections::VecDeque;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use crate::store::ChunkRecord;

/// Most bytes kept: three 100,000-direction paper sweeps' parts. Beyond it the
/// oldest go first (their job's merge reads them from the database).
pub(crate) const PART_CACHE_BYTES: usize = 256 << 20;
/// Parts kept longer are dropped, at an insert or at the runner's next
/// heartbeat (`drop_expired`). The runner frees the parts of a job that has
/// ended (another process merged it, or it failed or was cancelled) sooner.
pub const PART_CACHE_AGE: Duration = Duration::from_secs(600);

#[derive(Default)]
pub(crate) struct PartCache {
    parts: Mutex<Parts>,
}

#[derive(Default)]
struct Parts {
    /// Oldest first: (job, index, start, end), the stored bytes, and when.
    entries: VecDeque<(Key, Vec<u8>, Instant)>,
    bytes: usize,
}

type Key = (String, u32, u64, u64);

fn key(c: &ChunkRecord) -> Key {
    (c.job_id.clone(), c.index, c.start, c.end)
}

impl PartCache {
    fn lock(&self) -> std::sync::MutexGuard<'_, Parts> {
        // A panic while holding the lock leaves at worst a part missing.
        self.parts.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Keeps the stored partial result of `chunk` (an identical chunk's replaces it).
    pub fn insert(&self, chunk: &ChunkRecord, bytes: Vec<u8>) {
        let mut p = self.lock();
        let k = key(chunk);
        if let Some(at) = p.entries.iter().position(|(e, _, _)| *e == k) {
            let (_, old, _) = p.entries.remove(at).expect("position is in range");
            p.bytes -= old.len();
        }
        p.bytes += bytes.len();
        p.entries.push_back((k, bytes, Instant::now()));
        p.shrink(PART_CACHE_AGE);
    }

    /// Drops the parts kept longer than `PART_CACHE_AGE`.
    pub(crate) fn drop_expired(&self) {
        self.lock().shrink(PART_CACHE_AGE);
    }

    /// The jobs that have parts kept, each once.
    pub fn jobs(&self) -> Vec<String> {
        let mut ids: Vec<String> = self
            .lock()
            .entries
            .iter()
            .map(|(k, _, _)| k.0.clone())
            .collect();
        ids.sort_unstable();
        ids.dedup();
        ids
    }

    /// Removes and returns every kept part of `job`: ((index, start, end), bytes).
    /// Taken at once, so no insert can evict one between the caller's look and
    /// its use.
    pub(crate) fn take_job(&self, job: &str) -> Vec<((u32, u64, u64), Vec<u8>)> {
        let mut p = self.lock();
        let (mine, rest): (VecDeque<_>, VecDeque<_>) =
            p.entries.drain(..).partition(|(k, _, _)| k.0 == job);
        p.entries = rest;
        p.bytes -= mine.iter().map(|(_, b, _)| b.len()).sum::<usize>();
        mine.into_iter()
            .map(|(k, bytes, _)| ((k.1, k.2, k.3), bytes))
            .collect()
    }

    /// Forgets every kept part of `job` (it ended, here or elsewhere); returns
    /// the bytes freed.
    pub(crate) fn forget(&self, job: &str) -> usize {
        self.take_job(job).iter().map(|(_, b)| b.len()).sum()
    }

    /// Bytes kept.
    #[cfg(test)]
    fn bytes(&self) -> usize {
        self.lock().bytes
    }
}

impl Parts {
    /// Drops the oldest parts while the budget is exceeded or they are older than `age`.
    fn shrink(&mut self, age: Duration) {
        let old = |p: &Parts| {
            p.entries
                .front()
                .is_some_and(|(_, _, at)| at.elapsed() > age)
        };
        while self.bytes > PART_CACHE_BYTES || old(self) {
            let Some((_, bytes, _)) = self.entries.pop_front() else {
                break;
            };
            self.bytes -= bytes.len();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chunk(job: &str, index: u32, start: u64, end: u64) -> ChunkRecord {
        ChunkRecord {
            job_id: job.into(),
            index,
            start,
            end,
        }
    }

    #[test]
    fn parts_are_taken_by_job_and_the_oldest_go_beyond_the_budget() {
        let cache = PartCache::default();
        let a0 = chunk("a", 0, 0, 256);
        cache.insert(&a0, vec![1; 10]);
        cache.insert(&chunk("a", 1, 256, 512), vec![2; 20]);
        cache.insert(&chunk("b", 0, 0, 256), vec![3; 30]);
        assert_eq!(cache.bytes(), 60);
        let a = cache.take_job("a");
        assert_eq!(
            a,
            [((0, 0, 256), vec![1; 10]), ((1, 256, 512), vec![2; 20])]
        );
        assert_eq!((cache.bytes(), cache.take_job("a").len()), (30, 0));
        cache.insert(&a0, vec![1; 10]);
        cache.forget("a");
        assert_eq!(cache.bytes(), 30);
        // Replacing an identical chunk's part counts its bytes once.
        cache.insert(&chunk("b", 0, 0, 256), vec![4; 40]);
        assert_eq!(cache.bytes(), 40);
        // Past the budget the oldest part goes.
        let big = PART_CACHE_BYTES - 10;
        cache.insert(&chunk("c", 0, 0, 256), vec![0; big]);
        assert_eq!(cache.take_job("b").len(), 0);
        assert_eq!(cache.bytes(), big);
    }

    #[test]
    fn jobs_are_listed_once_and_forgetting_frees_their_bytes() {
        let cache = PartCache::default();
        cache.insert(&chunk("b", 0, 0, 256), vec![1; 10]);
        cache.insert(&chunk("a", 0, 0, 256), vec![2; 20]);
        cache.insert(&chunk("b", 1, 256, 512), vec![3; 30]);
        assert_eq!(cache.jobs(), ["a", "b"]);
        assert_eq!(cache.forget("b"), 40);
        assert_eq!((cache.jobs(), cache.bytes()), (vec!["a".to_string()], 20));
        // Nothing is old yet; with a zero age everything is.
        cache.drop_expired();
        assert_eq!(cache.bytes(), 20);
        cache.lock().shrink(Duration::ZERO);
        assert_eq!((cache.jobs().len(), cache.bytes()), (0, 0));
    }
}
