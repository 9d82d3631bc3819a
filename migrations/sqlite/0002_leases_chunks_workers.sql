-- Leases, chunked jobs and the workers table (same shape as migrations/postgres).
-- Times in these columns are Unix milliseconds.

-- The holder of a running job (whole, or merging its chunks) and until when its
-- lease runs. NULL lease while the job's chunks are being computed.
ALTER TABLE jobs ADD COLUMN worker_id TEXT;
ALTER TABLE jobs ADD COLUMN lease_until INTEGER;
-- Number of chunks the job was split into (0: runs whole).
ALTER TABLE jobs ADD COLUMN n_chunks INTEGER NOT NULL DEFAULT 0;

-- Chunks of a split job: direction ranges [start_dir, end_dir) made of whole
-- sweep chunks, each computed by one worker; `result` is the partial result.
CREATE TABLE job_chunks (
    job_id      TEXT NOT NULL REFERENCES jobs (id),
    idx         INTEGER NOT NULL,
    start_dir   INTEGER NOT NULL,
    end_dir     INTEGER NOT NULL,
    units       INTEGER NOT NULL,   -- progress units when done
    status      TEXT NOT NULL CHECK (status IN ('queued', 'running', 'done')),
    done        INTEGER NOT NULL DEFAULT 0,
    attempts    INTEGER NOT NULL DEFAULT 0,
    worker_id   TEXT,
    lease_until INTEGER,
    result      BLOB,
    PRIMARY KEY (job_id, idx)
);
CREATE INDEX job_chunks_status ON job_chunks (status, job_id, idx);

-- Worker processes, for GET /v1/workers. `current` is JSON: [{"job", "chunk"}].
CREATE TABLE workers (
    id             TEXT PRIMARY KEY,
    host           TEXT NOT NULL,
    pid            INTEGER NOT NULL,
    started_at     INTEGER NOT NULL,
    last_heartbeat INTEGER NOT NULL,
    current        TEXT NOT NULL DEFAULT '[]'
);
