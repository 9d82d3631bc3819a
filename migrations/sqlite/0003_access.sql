-- Access: bearer tokens (only their SHA-256 is kept) and who owns which inputs and
-- jobs (same shape as migrations/postgres/0002_access.sql).

-- A token names a user; the user owns data. Revoked tokens stay listed.
CREATE TABLE tokens (
    id          TEXT PRIMARY KEY,       -- public id, tok_<12 hex>
    name        TEXT NOT NULL,          -- the user
    role        TEXT NOT NULL CHECK (role IN ('read', 'submit', 'admin')),
    hash        TEXT NOT NULL UNIQUE,   -- hex SHA-256 of the secret
    created_at  TEXT NOT NULL,
    revoked_at  TEXT
);

-- Inputs are content-addressed and stored once; each user who posted one owns it.
CREATE TABLE document_owners (
    owner       TEXT NOT NULL,
    doc_id      TEXT NOT NULL REFERENCES documents (id),
    posted_at   TEXT NOT NULL,
    PRIMARY KEY (owner, doc_id)
);

-- Jobs are content-addressed and computed once; each user who submitted one owns
-- it. A user's cancel marks only their own link; the job itself is cancelled
-- when no owner wants it any more.
CREATE TABLE job_owners (
    owner        TEXT NOT NULL,
    job_id       TEXT NOT NULL REFERENCES jobs (id),
    submitted_at TEXT NOT NULL,
    cancelled_at TEXT,
    PRIMARY KEY (owner, job_id)
);
CREATE INDEX job_owners_job ON job_owners (job_id);

-- The user a job's compute is charged to by the fair scheduler (its submitter,
-- or whoever queued it again after it failed or was cancelled).
ALTER TABLE jobs ADD COLUMN owner TEXT NOT NULL DEFAULT '';
CREATE INDEX jobs_owner_status ON jobs (owner, status);
