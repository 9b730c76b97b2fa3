-- Accounts: users, API tokens for scripts, and browser sessions.
--
-- Tables are singular and keyed `<table>_id`. Timestamps are INTEGER milliseconds since the
-- Unix epoch (UTC): portable to PostgreSQL (BIGINT) and cheap to compare in SQL.

-- A person who logs in. Roles are ordered viewer < operator < admin; the HTTP layer checks
-- them in one extractor. `password_hash` is an argon2id PHC string, or NULL for accounts that
-- only use API tokens. Accounts are disabled, never deleted, so authorship stays resolvable.
CREATE TABLE user (
    user_id       INTEGER PRIMARY KEY,
    username      TEXT    NOT NULL UNIQUE COLLATE NOCASE
                          CHECK (length(username) BETWEEN 1 AND 64),
    display_name  TEXT    NOT NULL DEFAULT '',
    role          TEXT    NOT NULL CHECK (role IN ('admin', 'operator', 'viewer')),
    password_hash TEXT,
    disabled      INTEGER NOT NULL DEFAULT 0 CHECK (disabled IN (0, 1)),
    version       INTEGER NOT NULL DEFAULT 1,
    created_at    INTEGER NOT NULL,
    updated_at    INTEGER NOT NULL
);

-- A bearer token for scripts. Only SHA-256 of the secret is kept: a database dump must not
-- yield usable tokens, and a slow KDF buys nothing for 256-bit random secrets while costing
-- every request. `prefix` is random too, shown in listings and used as the public id, so
-- that an id seen in a URL says nothing about the secret and cannot be guessed.
CREATE TABLE api_token (
    api_token_id  INTEGER PRIMARY KEY,
    user_id       INTEGER NOT NULL REFERENCES user (user_id) ON DELETE CASCADE,
    name          TEXT    NOT NULL CHECK (length(name) BETWEEN 1 AND 100),
    prefix        TEXT    NOT NULL UNIQUE,
    token_sha256  BLOB    NOT NULL UNIQUE,
    created_at    INTEGER NOT NULL,
    expires_at    INTEGER,
    last_used_at  INTEGER,
    revoked_at    INTEGER
);
CREATE INDEX api_token_user ON api_token (user_id);

-- A browser login. The cookie holds the secret; the table holds its SHA-256 (as for tokens)
-- and the CSRF token the browser must echo in `X-CSRF-Token` on every write.
CREATE TABLE session (
    session_id    INTEGER PRIMARY KEY,
    user_id       INTEGER NOT NULL REFERENCES user (user_id) ON DELETE CASCADE,
    secret_sha256 BLOB    NOT NULL UNIQUE,
    csrf_token    TEXT    NOT NULL,
    created_at    INTEGER NOT NULL,
    expires_at    INTEGER NOT NULL
);
CREATE INDEX session_user ON session (user_id);
