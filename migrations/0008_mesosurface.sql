-- The mesosurface of a wing template (issue 10; METHOD.md "Mesosurface"): its height map
-- (corrugation) and its venation texture, one of each per template, versioned.

-- A template's height map h(u, v). `description_json` is recon's versioned
-- `HeightMapDescription` (its `version` field is the description format); `version` here
-- counts uploads (1 on the first, +1 on every replacement, kept across a delete), so a
-- cached output names the height map it was made from. `sha256` is the uploaded 16-bit PNG
-- (kind `png`) or profiles CSV (kind `profiles`); NULL for the procedural profile.
CREATE TABLE template_height_map (
    wing_template_id INTEGER PRIMARY KEY
                     REFERENCES wing_template (wing_template_id) ON DELETE CASCADE,
    kind             TEXT    NOT NULL CHECK (kind IN ('png', 'profiles', 'procedural')),
    description_json TEXT    NOT NULL,
    sha256           TEXT    REFERENCES blob (sha256) ON DELETE RESTRICT,
    version          INTEGER NOT NULL CHECK (version >= 1),
    present          INTEGER NOT NULL DEFAULT 1 CHECK (present IN (0, 1)),
    updated_by       INTEGER REFERENCES user (user_id) ON DELETE SET NULL,
    updated_at       INTEGER NOT NULL
);

-- A template's venation: the uploaded top-down image, the RGBA texture in UV space computed
-- from it (ridge filter → colour + transparency), the parameters used (JSON: image placement,
-- filter scales, style, texture size) and the template version the texture's UV map was made
-- on. `version` counts uploads as above.
CREATE TABLE template_venation (
    wing_template_id INTEGER PRIMARY KEY
                     REFERENCES wing_template (wing_template_id) ON DELETE CASCADE,
    source_sha256    TEXT    NOT NULL REFERENCES blob (sha256) ON DELETE RESTRICT,
    texture_sha256   TEXT    NOT NULL REFERENCES blob (sha256) ON DELETE RESTRICT,
    params_json      TEXT    NOT NULL,
    template_version INTEGER NOT NULL,
    version          INTEGER NOT NULL CHECK (version >= 1),
    updated_by       INTEGER REFERENCES user (user_id) ON DELETE SET NULL,
    updated_at       INTEGER NOT NULL
);
