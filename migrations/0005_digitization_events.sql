-- The append-only log of every change to a digitization's clicks, so that work can be audited
-- and undone: one row per batch (PATCH), holding the batch as sent and the version it made.
-- Rows are never updated or deleted while the digitization exists.
CREATE TABLE digitization_event (
    digitization_event_id INTEGER PRIMARY KEY,
    digitization_id       INTEGER NOT NULL
                          REFERENCES digitization (digitization_id) ON DELETE CASCADE,
    actor_id              INTEGER REFERENCES user (user_id) ON DELETE SET NULL,
    at                    INTEGER NOT NULL,
    version               INTEGER NOT NULL,
    kind                  TEXT    NOT NULL CHECK (kind IN ('points', 'state', 'import')),
    payload_json          TEXT    NOT NULL
);
CREATE INDEX digitization_event_digitization ON digitization_event (digitization_id, version);
