-- no-transaction
-- Retention (docs/operations.md): a succeeded job whose result the result TTL
-- deleted is `expired` (its row stays; submitting it again recomputes it), and
-- the space of deleted rows goes back to the file system.
--
-- SQLite cannot change a CHECK constraint in place, so `jobs` is rebuilt as in
-- 0004 (foreign keys off, so that results, job_chunks and job_owners keep
-- their references through the swap; the copy in one transaction).
PRAGMA foreign_keys = OFF;
BEGIN IMMEDIATE;
CREATE TABLE jobs_new (
    seq         INTEGER PRIMARY KEY AUTOINCREMENT,  -- FIFO order
    id          TEXT NOT NULL UNIQUE,
    kind        TEXT NOT NULL,
    params      TEXT NOT NULL,  -- canonical JSON
    status      TEXT NOT NULL CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled', 'expired')),
    done        INTEGER NOT NULL DEFAULT 0,
    total       INTEGER NOT NULL DEFAULT 0,
    error       TEXT,
    attempts    INTEGER NOT NULL DEFAULT 0,
    created_at  TEXT NOT NULL,
    started_at  TEXT,
    finished_at TEXT,
    worker_id   TEXT,
    lease_until INTEGER,
    n_chunks    INTEGER NOT NULL DEFAULT 0,
    owner       TEXT NOT NULL DEFAULT ''
);
INSERT INTO jobs_new (seq, id, kind, params, status, done, total, error, attempts, created_at,
                      started_at, finished_at, worker_id, lease_until, n_chunks, owner)
    SELECT seq, id, kind, params, status, done, total, error, attempts, created_at,
           started_at, finished_at, worker_id, lease_until, n_chunks, owner FROM jobs;
DROP TABLE jobs;
ALTER TABLE jobs_new RENAME TO jobs;
CREATE INDEX jobs_status ON jobs (status, seq);
CREATE INDEX jobs_owner_status ON jobs (owner, status);
-- The result TTL's sweep finds old results by their time.
CREATE INDEX results_created ON results (created_at);
COMMIT;
PRAGMA foreign_keys = ON;
-- Pages freed by deletes are handed back by `PRAGMA incremental_vacuum`
-- (store::keep). Switching an existing file to incremental auto-vacuum takes
-- one VACUUM, a full rewrite of the file, once, at this upgrade.
PRAGMA auto_vacuum = INCREMENTAL;
VACUUM;
