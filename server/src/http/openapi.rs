//! The OpenAPI 3.1 description, built from the same routers the server runs.
//!
//! [`api_router`] registers every route through `utoipa_axum`, so a handler cannot be served
//! without being described. [`CommonResponses`] then adds the answers any operation can give
//! (400, 401, 403, 408, 413, 415, 500), so the spec lists every status the server can send.
//! The committed `openapi/openapi.json` must equal [`spec_json`] (a test checks it).

use utoipa::openapi::security::{ApiKey, ApiKeyValue, HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa::openapi::{ContentBuilder, OpenApi as Spec, RefOr, Required, ResponseBuilder};
use utoipa::{Modify, OpenApi};
use utoipa_axum::router::OpenApiRouter;

use super::error::{PROBLEM_JSON, Problem};
use super::{
    AppState, bundles, calibrations, cameras, digitizations, exports, frame_offsets, frames,
    health, jobs, masks, mesosurface, recordings, results, session, studies, templates, tokens,
    trials, users,
};

#[derive(OpenApi)]
#[openapi(
    info(
        title = "Nodus",
        description = "3D wing surfaces, twist and camber from multi-camera high-speed footage of \
                       free-flying insects (Koehler et al. 2012). Lengths in mm, image \
                       coordinates in px, angles in degrees. Errors are RFC 9457 problem details.",
        license(name = "MIT OR Apache-2.0"),
    ),
    components(schemas(Problem, jobs::JobState)),
    modifiers(&SecuritySchemes),
    security(("bearer" = []), ("session" = [])),
    tags(
        (name = "health", description = "Liveness and readiness"),
        (name = "auth", description = "Browser login and API tokens"),
        (name = "users", description = "Accounts and roles"),
        (name = "studies", description = "Groups of trials"),
        (name = "trials", description = "Filmed flights"),
        (name = "cameras", description = "The cameras of a trial"),
        (name = "calibrations", description = "DLT calibrations, triangulation and epipolar lines"),
        (name = "templates", description = "Wing templates: control meshes and marker correspondences"),
        (name = "digitizations", description = "Operators' clicks: import and export of DLTdv files"),
        (name = "jobs", description = "Background work: reconstructions, their progress and results"),
        (name = "frames", description = "Camera frames, frame offsets and expert masks"),
    )
)]
struct ApiDoc;

/// The API's router and its description.
pub fn api_router() -> (axum::Router<AppState>, Spec) {
    let v1 = OpenApiRouter::new()
        .merge(session::router())
        .merge(tokens::router())
        .merge(users::router())
        .merge(studies::router())
        .merge(trials::router())
        .merge(cameras::router())
        .merge(calibrations::router())
        .merge(digitizations::router())
        .merge(bundles::router())
        .merge(templates::router())
        .merge(jobs::router())
        .merge(results::router())
        .merge(exports::router())
        .merge(mesosurface::router())
        .merge(frames::router())
        .merge(recordings::router())
        .merge(frame_offsets::router())
        .merge(masks::router());
    let (router, mut spec) = OpenApiRouter::with_openapi(ApiDoc::openapi())
        .merge(health::router())
        .nest("/api/v1", v1)
        .split_for_parts();
    // Modifiers in `#[openapi(...)]` run before the routes are merged in, so this one, which
    // walks the operations, runs here.
    CommonResponses.modify(&mut spec);
    spec.info.version = env!("CARGO_PKG_VERSION").to_string();
    (router, spec)
}

/// The spec as committed in `openapi/openapi.json`: pretty JSON with a final newline.
pub fn spec_json() -> String {
    let (_, spec) = api_router();
    let mut s = spec.to_pretty_json().expect("the spec serializes");
    s.push('\n');
    s
}

struct SecuritySchemes;

impl Modify for SecuritySchemes {
    fn modify(&self, spec: &mut Spec) {
        let components = spec.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(
                HttpBuilder::new()
                    .scheme(HttpAuthScheme::Bearer)
                    .description(Some("An API token (`nodus_…`), from `nodus token create` or POST /api/v1/tokens"))
                    .build(),
            ),
        );
        components.add_security_scheme(
            "session",
            SecurityScheme::ApiKey(ApiKey::Cookie(ApiKeyValue::with_description(
                "nodus_session",
                "The browser session from POST /api/v1/auth/login; writes also need X-CSRF-Token",
            ))),
        );
    }
}

/// Adds the problem responses every operation can give, unless it documents them itself.
struct CommonResponses;

impl Modify for CommonResponses {
    fn modify(&self, spec: &mut Spec) {
        for item in spec.paths.paths.values_mut() {
            for op in [
                &mut item.get,
                &mut item.post,
                &mut item.put,
                &mut item.patch,
                &mut item.delete,
            ]
            .into_iter()
            .flatten()
            {
                // Error bodies are problem documents (handlers declare them with the default
                // JSON content type).
                for (status, resp) in op.responses.responses.iter_mut() {
                    if let (true, RefOr::T(resp)) = (status.starts_with(['4', '5']), resp)
                        && let Some(content) = resp.content.shift_remove("application/json")
                    {
                        resp.content.insert(PROBLEM_JSON.to_string(), content);
                    }
                }
                let public = op.security.as_ref().is_some_and(|s| {
                    s.iter().all(|req| {
                        serde_json::to_value(req)
                            .is_ok_and(|v| v.as_object().is_some_and(|o| o.is_empty()))
                    })
                });
                let has_body = op.request_body.is_some();
                let mut add = |status: &str, description: &str| {
                    op.responses
                        .responses
                        .entry(status.to_string())
                        .or_insert_with(|| RefOr::T(problem_response(description)));
                };
                add("400", "The path, query or body cannot be parsed");
                if !public {
                    add(
                        "401",
                        "Not authenticated: no, unknown, revoked or expired credentials",
                    );
                    add(
                        "403",
                        "Authenticated, but the role or CSRF token does not allow this",
                    );
                }
                if has_body {
                    add("413", "The body is larger than this route accepts");
                    add("415", "The body is not JSON");
                    add(
                        "422",
                        "The body is well-formed but invalid; `errors` names the fields",
                    );
                }
                add("408", "The request took too long");
                add(
                    "500",
                    "The server failed; the request id locates the cause in its log",
                );
                if let Some(RefOr::T(body)) = op.request_body.as_mut() {
                    body.required = Some(Required::True);
                }
            }
        }
    }
}

fn problem_response(description: &str) -> utoipa::openapi::Response {
    ResponseBuilder::new()
        .description(description)
        .content(
            PROBLEM_JSON,
            ContentBuilder::new()
                .schema(Some(utoipa::openapi::Ref::from_schema_name("Problem")))
                .build(),
        )
        .build()
}
