-- The PostgreSQL schema: the SQLite one (migrations/sqlite) in PostgreSQL types.
-- Times in lease and heartbeat columns are Unix milliseconds of the database's
-- clock (mf_now_ms), so hosts with skewed clocks agree on who holds a lease.

CREATE FUNCTION mf_now_ms() RETURNS BIGINT LANGUAGE SQL VOLATILE AS
$$ SELECT (EXTRACT(EPOCH FROM clock_timestamp()) * 1000)::BIGINT $$;

-- Inputs (limb models and motions), content-addressed: id = hash of canonical JSON.
CREATE TABLE documents (
    id          TEXT PRIMARY KEY,
    kind        TEXT NOT NULL CHECK (kind IN ('model', 'motion')),
    name        TEXT NOT NULL,
    summary     TEXT NOT NULL,  -- JSON: what list routes show
    body        BYTEA NOT NULL, -- canonical JSON
    created_at  TEXT NOT NULL
);
CREATE INDEX documents_kind ON documents (kind, created_at);

-- Jobs: a durable queue. id = hash of kind + canonical parameters.
CREATE TABLE jobs (
    seq         BIGSERIAL PRIMARY KEY,  -- FIFO order
    id          TEXT NOT NULL UNIQUE,
    kind        TEXT NOT NULL,
    params      TEXT NOT NULL,  -- canonical JSON
    status      TEXT NOT NULL CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    done        BIGINT NOT NULL DEFAULT 0,
    total       BIGINT NOT NULL DEFAULT 0,
    error       TEXT,
    attempts    BIGINT NOT NULL DEFAULT 0,
    created_at  TEXT NOT NULL,
    started_at  TEXT,
    finished_at TEXT,
    -- The holder of a running job (whole, or merging its chunks) and its lease;
    -- NULL lease while the job's chunks are being computed.
    worker_id   TEXT,
    lease_until BIGINT,
    n_chunks    BIGINT NOT NULL DEFAULT 0
);
CREATE INDEX jobs_status ON jobs (status, seq);

-- Chunks of a split job: direction ranges [start_dir, end_dir) made of whole
-- sweep chunks, each computed by one worker; `result` is the partial result.
CREATE TABLE job_chunks (
    job_id      TEXT NOT NULL REFERENCES jobs (id),
    idx         BIGINT NOT NULL,
    start_dir   BIGINT NOT NULL,
    end_dir     BIGINT NOT NULL,
    units       BIGINT NOT NULL,
    status      TEXT NOT NULL CHECK (status IN ('queued', 'running', 'done')),
    done        BIGINT NOT NULL DEFAULT 0,
    attempts    BIGINT NOT NULL DEFAULT 0,
    worker_id   TEXT,
    lease_until BIGINT,
    result      BYTEA,
    PRIMARY KEY (job_id, idx)
);
CREATE INDEX job_chunks_status ON job_chunks (status, job_id, idx);

-- Results, compressed binary (see store::codec), one per succeeded job.
CREATE TABLE results (
    job_id      TEXT PRIMARY KEY REFERENCES jobs (id),
    encoding    TEXT NOT NULL,
    body        BYTEA NOT NULL,
    created_at  TEXT NOT NULL
);

-- Worker processes, for GET /v1/workers. `current` is JSON: [{"job", "chunk"}].
CREATE TABLE workers (
    id             TEXT PRIMARY KEY,
    host           TEXT NOT NULL,
    pid            BIGINT NOT NULL,
    started_at     BIGINT NOT NULL,
    last_heartbeat BIGINT NOT NULL,
    current        TEXT NOT NULL DEFAULT '[]'
);
