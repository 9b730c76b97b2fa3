-- Export archives: one zip of a reconstruction's tables, JSON, meshes and figures, or of an
-- aggregate's tables, JSON and figures, made by an `export` job (`server/src/exports.rs`
-- describes the archives).
--
-- The zip is a content-addressed blob, like a reconstruction's result; the row links it to
-- the reconstruction (or aggregate) and names what it was made from. `inputs_key` is the canonical text of
-- the export options and of everything else the archive's bytes depend on (the
-- reconstruction's stale reasons at export time, which its README states; whether its wing
-- templates could be had; the trial's expert masks, which the accuracy files score against).
-- Requesting an export whose key matches a stored one returns that one. Rows are written
-- once, in the transaction that marks their job succeeded, and never updated.
CREATE TABLE export (
    export_id          INTEGER PRIMARY KEY,
    -- What was exported: exactly one of a reconstruction and an aggregate.
    reconstruction_id  INTEGER
                       REFERENCES reconstruction (reconstruction_id) ON DELETE CASCADE,
    aggregate_id       INTEGER REFERENCES aggregate (aggregate_id) ON DELETE CASCADE,
    -- The options (`nodus::exports::ExportOptions` as JSON, canonical).
    options_json       TEXT    NOT NULL,
    inputs_key         TEXT    NOT NULL,
    -- JSON array of the reasons the reconstruction (aggregate) was stale when exported (empty: current).
    stale_reasons_json TEXT    NOT NULL,
    job_id             INTEGER NOT NULL UNIQUE REFERENCES job (job_id) ON DELETE RESTRICT,
    zip_sha256         TEXT    NOT NULL REFERENCES blob (sha256) ON DELETE RESTRICT,
    size_bytes         INTEGER NOT NULL CHECK (size_bytes >= 0),
    -- JSON array of {"name", "size_bytes"}: the archive's files in order.
    files_json         TEXT    NOT NULL,
    created_at         INTEGER NOT NULL,
    CHECK ((reconstruction_id IS NULL) <> (aggregate_id IS NULL)),
    UNIQUE (reconstruction_id, inputs_key),
    UNIQUE (aggregate_id, inputs_key)
);
