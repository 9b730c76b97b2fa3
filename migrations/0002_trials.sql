-- Studies, trials and cameras: what was filmed, and with what.
--
-- Foreign keys are ON DELETE RESTRICT: a study with trials, or a trial with cameras, cannot be
-- deleted by accident; the API answers 409 and names what is still attached. `version`
-- counts updates and is the resource's ETag ("v<version>").

-- A series of trials that belong together (one species, one rig, one campaign).
CREATE TABLE study (
    study_id     INTEGER PRIMARY KEY,
    name         TEXT    NOT NULL UNIQUE CHECK (length(name) BETWEEN 1 AND 200),
    description  TEXT    NOT NULL DEFAULT '',
    created_by   INTEGER REFERENCES user (user_id) ON DELETE SET NULL,
    version      INTEGER NOT NULL DEFAULT 1,
    created_at   INTEGER NOT NULL,
    updated_at   INTEGER NOT NULL
);

-- One filmed flight. The image convention (METHOD.md, "Units and frames") applies to every 2D
-- point and DLT coefficient stored for the trial: origin corner and the coordinate of the first
-- pixel's centre. `up_axis` is the world axis pointing up, used to tell downstroke from
-- upstroke.
CREATE TABLE trial (
    trial_id      INTEGER PRIMARY KEY,
    study_id      INTEGER NOT NULL REFERENCES study (study_id) ON DELETE RESTRICT,
    name          TEXT    NOT NULL CHECK (length(name) BETWEEN 1 AND 200),
    species       TEXT    NOT NULL DEFAULT '',
    frame_rate_hz REAL    NOT NULL CHECK (frame_rate_hz > 0),
    frame_count   INTEGER NOT NULL CHECK (frame_count >= 0),
    image_origin  TEXT    NOT NULL DEFAULT 'upper-left'
                          CHECK (image_origin IN ('upper-left', 'lower-left')),
    first_pixel   INTEGER NOT NULL DEFAULT 0 CHECK (first_pixel IN (0, 1)),
    up_axis       TEXT    NOT NULL DEFAULT '+Z'
                          CHECK (up_axis IN ('+X', '-X', '+Y', '-Y', '+Z', '-Z')),
    notes         TEXT    NOT NULL DEFAULT '',
    created_by    INTEGER REFERENCES user (user_id) ON DELETE SET NULL,
    version       INTEGER NOT NULL DEFAULT 1,
    created_at    INTEGER NOT NULL,
    updated_at    INTEGER NOT NULL,
    UNIQUE (study_id, name)
);
CREATE INDEX trial_study ON trial (study_id);

-- A camera of a trial, with the size of its images in px.
CREATE TABLE camera (
    camera_id   INTEGER PRIMARY KEY,
    trial_id    INTEGER NOT NULL REFERENCES trial (trial_id) ON DELETE RESTRICT,
    name        TEXT    NOT NULL CHECK (length(name) BETWEEN 1 AND 100),
    width_px    INTEGER NOT NULL CHECK (width_px > 0),
    height_px   INTEGER NOT NULL CHECK (height_px > 0),
    version     INTEGER NOT NULL DEFAULT 1,
    created_at  INTEGER NOT NULL,
    updated_at  INTEGER NOT NULL,
    UNIQUE (trial_id, name)
);
CREATE INDEX camera_trial ON camera (trial_id);
