-- Inputs (limb models and motions), content-addressed: id = hash of canonical JSON.
CREATE TABLE documents (
    id          TEXT PRIMARY KEY,
    kind        TEXT NOT NULL CHECK (kind IN ('model', 'motion')),
    name        TEXT NOT NULL,
    summary     TEXT NOT NULL,  -- JSON: what list routes show
    body        BLOB NOT NULL,  -- canonical JSON
    created_at  TEXT NOT NULL
);
CREATE INDEX documents_kind ON documents (kind, created_at);

-- Jobs: a durable queue. id = hash of kind + canonical parameters.
CREATE TABLE jobs (
    seq         INTEGER PRIMARY KEY AUTOINCREMENT,  -- FIFO order
    id          TEXT NOT NULL UNIQUE,
    kind        TEXT NOT NULL,
    params      TEXT NOT NULL,  -- canonical JSON
    status      TEXT NOT NULL CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    done        INTEGER NOT NULL DEFAULT 0,
    total       INTEGER NOT NULL DEFAULT 0,
    error       TEXT,
    attempts    INTEGER NOT NULL DEFAULT 0,
    created_at  TEXT NOT NULL,
    started_at  TEXT,
    finished_at TEXT
);
CREATE INDEX jobs_status ON jobs (status, seq);

-- Results, compressed binary (see store::codec), one per succeeded job.
CREATE TABLE results (
    job_id      TEXT PRIMARY KEY REFERENCES jobs (id),
    encoding    TEXT NOT NULL,
    body        BLOB NOT NULL,
    created_at  TEXT NOT NULL
);
