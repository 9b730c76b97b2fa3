-- Camera recordings as filmed (issue 23): a camera's original file (a Phantom .cine, a
-- Photron .mraw with its .cih/.cihx header, a multi-page TIFF or a video) stored once as blobs
-- and decoded frame by frame on demand, instead of one image blob per frame.

-- A camera's recording and what its header says. Its frames are the camera frames 0 …
-- frames − 1 (0-based positions in the file, the numbering of uploaded frame images); a
-- camera has either a recording or uploaded frame images, not both.
CREATE TABLE recording (
    camera_id      INTEGER PRIMARY KEY REFERENCES camera (camera_id) ON DELETE RESTRICT,
    format         TEXT    NOT NULL
                           CHECK (format IN ('photron-mraw', 'phantom-cine', 'tiff-stack', 'video')),
    -- The recording's bytes (the .mraw for Photron) and, for Photron, its header.
    sha256         TEXT    NOT NULL REFERENCES blob (sha256) ON DELETE RESTRICT,
    header_sha256  TEXT    REFERENCES blob (sha256) ON DELETE RESTRICT,
    file_name      TEXT    NOT NULL DEFAULT '' CHECK (length(file_name) <= 255),
    frames         INTEGER NOT NULL CHECK (frames > 0),
    width_px       INTEGER NOT NULL CHECK (width_px > 0),
    height_px      INTEGER NOT NULL CHECK (height_px > 0),
    bit_depth      INTEGER NOT NULL CHECK (bit_depth BETWEEN 1 AND 16),
    frame_rate_hz  REAL    CHECK (frame_rate_hz > 0),
    -- The camera's own number of the first stored frame (Phantom's first image number,
    -- Photron's start frame; 0 for formats without one).
    first_frame    INTEGER NOT NULL,
    exposure_s     REAL,
    -- When the camera was triggered: Unix seconds and nanoseconds within the second.
    trigger_unix_s INTEGER,
    trigger_nanos  INTEGER CHECK (trigger_nanos BETWEEN 0 AND 999999999),
    grey           TEXT    NOT NULL
                           CHECK (grey IN ('mono', 'bayer-green', 'rgb-green', 'luma', 'converted')),
    created_by     INTEGER REFERENCES user (user_id) ON DELETE SET NULL,
    created_at     INTEGER NOT NULL
);

-- A resumable upload of a camera's recording under way: its bytes so far are the file
-- `<data dir>/uploads/recording-<camera_id>.part` (whose length is what was received); this
-- row keeps what the whole will be.
CREATE TABLE recording_upload (
    camera_id    INTEGER PRIMARY KEY REFERENCES camera (camera_id) ON DELETE CASCADE,
    total_bytes  INTEGER NOT NULL CHECK (total_bytes > 0),
    created_by   INTEGER REFERENCES user (user_id) ON DELETE SET NULL,
    started_at   INTEGER NOT NULL,
    updated_at   INTEGER NOT NULL
);
