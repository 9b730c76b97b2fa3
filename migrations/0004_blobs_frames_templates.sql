-- Images and wing templates.
--
-- Image bytes live in files under `<data dir>/blobs/`, named by their SHA-256 (so equal
-- images are stored once, and a name says what it holds); the database keeps what they are
-- and who refers to them.

-- A stored file, by the hex SHA-256 of its bytes.
CREATE TABLE blob (
    sha256      TEXT    PRIMARY KEY CHECK (length(sha256) = 64),
    size_bytes  INTEGER NOT NULL CHECK (size_bytes >= 0),
    media_type  TEXT    NOT NULL,
    created_at  INTEGER NOT NULL
) WITHOUT ROWID;

-- One camera frame (0-based index), as an image blob.
CREATE TABLE frame (
    camera_id   INTEGER NOT NULL REFERENCES camera (camera_id) ON DELETE RESTRICT,
    frame       INTEGER NOT NULL CHECK (frame >= 0),
    sha256      TEXT    NOT NULL REFERENCES blob (sha256) ON DELETE RESTRICT,
    width_px    INTEGER NOT NULL CHECK (width_px > 0),
    height_px   INTEGER NOT NULL CHECK (height_px > 0),
    PRIMARY KEY (camera_id, frame)
) WITHOUT ROWID;

-- An expert segmentation: the pixels of one wing in one camera and frame (nonzero = wing),
-- as a PNG blob at the camera's resolution.
CREATE TABLE mask (
    camera_id   INTEGER NOT NULL REFERENCES camera (camera_id) ON DELETE RESTRICT,
    wing        TEXT    NOT NULL CHECK (length(wing) BETWEEN 1 AND 100),
    frame       INTEGER NOT NULL CHECK (frame >= 0),
    sha256      TEXT    NOT NULL REFERENCES blob (sha256) ON DELETE RESTRICT,
    created_by  INTEGER REFERENCES user (user_id) ON DELETE SET NULL,
    created_at  INTEGER NOT NULL,
    PRIMARY KEY (camera_id, wing, frame)
) WITHOUT ROWID;

-- A wing template of a trial (METHOD.md's JSON form: control mesh, edge tags, markers).
CREATE TABLE wing_template (
    wing_template_id INTEGER PRIMARY KEY,
    trial_id         INTEGER NOT NULL REFERENCES trial (trial_id) ON DELETE RESTRICT,
    name             TEXT    NOT NULL CHECK (length(name) BETWEEN 1 AND 100),
    template_json    TEXT    NOT NULL,
    version          INTEGER NOT NULL DEFAULT 1,
    created_at       INTEGER NOT NULL,
    updated_at       INTEGER NOT NULL,
    UNIQUE (trial_id, name)
);
