-- no-transaction
-- Tasks (the joint moments a motion analysis asks for) are stored as documents.
-- SQLite cannot change a CHECK constraint in place, so the table is rebuilt
-- (SQLite's documented procedure for schema changes): foreign keys off, so
-- that document_owners' references to `documents` survive the swap, and the
-- copy in one transaction.
PRAGMA foreign_keys = OFF;
BEGIN IMMEDIATE;
CREATE TABLE documents_new (
    id          TEXT PRIMARY KEY,
    kind        TEXT NOT NULL CHECK (kind IN ('model', 'motion', 'task')),
    name        TEXT NOT NULL,
    summary     TEXT NOT NULL,  -- JSON: what list routes show
    body        BLOB NOT NULL,  -- canonical JSON
    created_at  TEXT NOT NULL
);
INSERT INTO documents_new (id, kind, name, summary, body, created_at)
    SELECT id, kind, name, summary, body, created_at FROM documents;
DROP TABLE documents;
ALTER TABLE documents_new RENAME TO documents;
CREATE INDEX documents_kind ON documents (kind, created_at);
COMMIT;
PRAGMA foreign_keys = ON;
