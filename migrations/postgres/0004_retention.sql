-- Retention (docs/operations.md): a succeeded job whose result the result TTL
-- deleted is `expired` (its row stays; submitting it again recomputes it).
-- Space of deleted rows is reused after autovacuum (docs/operations.md).
ALTER TABLE jobs
    DROP CONSTRAINT jobs_status_check,
    ADD CONSTRAINT jobs_status_check
        CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled', 'expired'));
-- The result TTL's sweep finds old results by their time.
CREATE INDEX results_created ON results (created_at);
