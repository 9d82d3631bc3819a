-- Tasks (the joint moments a motion analysis asks for) are stored as documents.
ALTER TABLE documents
    DROP CONSTRAINT documents_kind_check,
    ADD CONSTRAINT documents_kind_check CHECK (kind IN ('model', 'motion', 'task'));
