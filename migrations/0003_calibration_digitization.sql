-- Calibrations, markers and digitizations: how cameras map the world, which dots are tracked,
-- and where each operator clicked them.

-- A set of DLT coefficients for (some of) a trial's cameras, made from a calibration rig or
-- imported. Coefficients are held in the trial's image convention. `report_json` is the
-- calibration report (residuals, leave-one-out, decomposition, rig discrepancy) as computed
-- when the calibration was made; imports without rig points have none.
CREATE TABLE calibration (
    calibration_id INTEGER PRIMARY KEY,
    trial_id       INTEGER NOT NULL REFERENCES trial (trial_id) ON DELETE RESTRICT,
    name           TEXT    NOT NULL CHECK (length(name) BETWEEN 1 AND 200),
    source         TEXT    NOT NULL CHECK (source IN ('rig', 'import')),
    solver         TEXT    CHECK (solver IN ('normalized', 'dltdv')),
    report_json    TEXT,
    created_by     INTEGER REFERENCES user (user_id) ON DELETE SET NULL,
    version        INTEGER NOT NULL DEFAULT 1,
    created_at     INTEGER NOT NULL,
    updated_at     INTEGER NOT NULL,
    UNIQUE (trial_id, name)
);
CREATE INDEX calibration_trial ON calibration (trial_id);

-- One camera's coefficients L1…L11 (JSON array of 11 numbers, exactly as given) and, when
-- imported from an easyWand/Argus profile, its lens distortion (JSON).
CREATE TABLE calibration_camera (
    calibration_id INTEGER NOT NULL REFERENCES calibration (calibration_id) ON DELETE CASCADE,
    camera_id      INTEGER NOT NULL REFERENCES camera (camera_id) ON DELETE RESTRICT,
    dlt_json       TEXT    NOT NULL,
    profile_json   TEXT,
    PRIMARY KEY (calibration_id, camera_id)
) WITHOUT ROWID;

-- A tracked dot on the animal (DLTdv's "point"), by name: `pt1`, or a name given in DLTdv 8.4+.
CREATE TABLE marker (
    marker_id  INTEGER PRIMARY KEY,
    trial_id   INTEGER NOT NULL REFERENCES trial (trial_id) ON DELETE RESTRICT,
    name       TEXT    NOT NULL CHECK (length(name) BETWEEN 1 AND 100),
    ordinal    INTEGER NOT NULL,
    UNIQUE (trial_id, name)
);

-- One operator's clicks on one trial: every digitization belongs to one operator, and each
-- operator has at most one per trial (the unit the error bars across operators are made of).
CREATE TABLE digitization (
    digitization_id INTEGER PRIMARY KEY,
    trial_id        INTEGER NOT NULL REFERENCES trial (trial_id) ON DELETE RESTRICT,
    operator_id     INTEGER NOT NULL REFERENCES user (user_id) ON DELETE RESTRICT,
    state           TEXT    NOT NULL DEFAULT 'new'
                            CHECK (state IN ('new', 'in_progress', 'completed')),
    blind           INTEGER NOT NULL DEFAULT 0 CHECK (blind IN (0, 1)),
    source          TEXT    NOT NULL DEFAULT 'manual' CHECK (source IN ('manual', 'import')),
    version         INTEGER NOT NULL DEFAULT 1,
    created_at      INTEGER NOT NULL,
    updated_at      INTEGER NOT NULL,
    UNIQUE (trial_id, operator_id)
);

-- A click: marker `marker_id` seen by camera `camera_id` in frame `frame` (0-based) at
-- (u, v) px in the trial's image convention. A marker not seen has no row.
CREATE TABLE point2d (
    digitization_id INTEGER NOT NULL REFERENCES digitization (digitization_id) ON DELETE CASCADE,
    marker_id       INTEGER NOT NULL REFERENCES marker (marker_id) ON DELETE RESTRICT,
    camera_id       INTEGER NOT NULL REFERENCES camera (camera_id) ON DELETE RESTRICT,
    frame           INTEGER NOT NULL CHECK (frame >= 0),
    u               REAL    NOT NULL,
    v               REAL    NOT NULL,
    PRIMARY KEY (digitization_id, frame, marker_id, camera_id)
) WITHOUT ROWID;
