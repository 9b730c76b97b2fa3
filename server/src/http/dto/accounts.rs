//! Users, API tokens, login and the session's own account.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::timestamp;
use crate::auth::Role;
use crate::http::error::ApiError;
use crate::store;

/// A user's role.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum RoleDto {
    Viewer,
    Operator,
    Admin,
}

impl From<RoleDto> for Role {
    fn from(r: RoleDto) -> Role {
        match r {
            RoleDto::Viewer => Role::Viewer,
            RoleDto::Operator => Role::Operator,
            RoleDto::Admin => Role::Admin,
        }
    }
}

impl From<Role> for RoleDto {
    fn from(r: Role) -> RoleDto {
        match r {
            Role::Viewer => RoleDto::Viewer,
            Role::Operator => RoleDto::Operator,
            Role::Admin => RoleDto::Admin,
        }
    }
}

/// A user account.
#[derive(Debug, Serialize, ToSchema)]
pub struct UserDto {
    pub id: i64,
    pub username: String,
    pub display_name: String,
    pub role: RoleDto,
    /// Whether the account can log in with a password.
    pub has_password: bool,
    /// Disabled accounts cannot authenticate; their work keeps their name.
    pub disabled: bool,
    pub version: i64,
    pub created_at: String,
    pub updated_at: String,
}

impl TryFrom<store::users::User> for UserDto {
    type Error = ApiError;
    fn try_from(u: store::users::User) -> Result<Self, ApiError> {
        let role = Role::parse(&u.role)
            .ok_or_else(|| anyhow::anyhow!("user {} has unknown role {:?}", u.user_id, u.role))?;
        Ok(Self {
            id: u.user_id,
            username: u.username,
            display_name: u.display_name,
            role: role.into(),
            has_password: u.password_hash.is_some(),
            disabled: u.disabled,
            version: u.version,
            created_at: timestamp(u.created_at),
            updated_at: timestamp(u.updated_at),
        })
    }
}

/// A new user.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UserCreate {
    /// 1–64 characters of letters, digits, `.`, `_` and `-`; unique ignoring case.
    #[schema(pattern = "^[A-Za-z0-9._-]{1,64}$")]
    pub username: String,
    #[serde(default)]
    #[schema(max_length = 200)]
    pub display_name: String,
    pub role: RoleDto,
    /// At least 10 characters; omit for a token-only account.
    #[serde(default)]
    #[schema(min_length = 10, max_length = 1024)]
    pub password: Option<String>,
}

/// Changes to a user; absent or null fields stay as they are.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UserPatch {
    #[schema(max_length = 200)]
    pub display_name: Option<String>,
    /// Admins only.
    pub role: Option<RoleDto>,
    /// Admins only.
    pub disabled: Option<bool>,
    /// At least 10 characters.
    #[schema(min_length = 10, max_length = 1024)]
    pub password: Option<String>,
}

/// An API token as listed (never with its secret).
#[derive(Debug, Serialize, ToSchema)]
pub struct TokenDto {
    /// The token's public prefix, also the start of the token after `nodus_`.
    pub id: String,
    pub name: String,
    pub user_id: i64,
    pub created_at: String,
    pub expires_at: Option<String>,
    pub last_used_at: Option<String>,
    pub revoked_at: Option<String>,
}

impl From<store::tokens::Token> for TokenDto {
    fn from(t: store::tokens::Token) -> Self {
        Self {
            id: t.prefix,
            name: t.name,
            user_id: t.user_id,
            created_at: timestamp(t.created_at),
            expires_at: t.expires_at.map(timestamp),
            last_used_at: t.last_used_at.map(timestamp),
            revoked_at: t.revoked_at.map(timestamp),
        }
    }
}

/// A new API token.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TokenCreate {
    /// What the token is for, e.g. `analysis laptop`.
    #[schema(min_length = 1, max_length = 100)]
    pub name: String,
    /// Days until it expires (1–3650); omit for a token that does not expire.
    #[schema(minimum = 1, maximum = 3650)]
    pub expires_in_days: Option<u32>,
    /// Admins may make a token for another user.
    pub user_id: Option<i64>,
}

/// A token just made: the only time its secret is shown.
#[derive(Debug, Serialize, ToSchema)]
pub struct TokenCreated {
    #[serde(flatten)]
    pub info: TokenDto,
    /// The secret. Store it now: Nodus keeps only its hash.
    pub token: String,
}

/// Username and password for a browser login.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LoginRequest {
    pub username: String,
    pub password: String,
}

/// A started browser session.
#[derive(Debug, Serialize, ToSchema)]
pub struct LoginResponse {
    pub user: UserDto,
    /// Send this in `X-CSRF-Token` with every write made with the session cookie.
    pub csrf_token: String,
    pub expires_at: String,
}

/// The signed-in user and how they authenticated.
#[derive(Debug, Serialize, ToSchema)]
pub struct MeResponse {
    pub user: UserDto,
    /// `token` or `session`.
    pub via: String,
}
