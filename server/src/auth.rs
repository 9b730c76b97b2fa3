//! Credentials: roles, API tokens, browser-session secrets and passwords.
//!
//! - **API tokens** look like `nodus_<prefix>_<secret>`: 8 random alphanumeric characters of public
//!   prefix (the token's id in listings and URLs) and 32 random bytes of secret (256 bits,
//!   43 base64url characters). The database keeps SHA-256 of the whole token. Lookup is by that
//!   hash through a UNIQUE index, so no secret-dependent comparison happens in this process.
//! - **Sessions** (browser login) have a 32-byte random cookie secret, stored hashed the same
//!   way, and a separate random CSRF token the browser echoes in `X-CSRF-Token`.
//! - **Passwords** are hashed with argon2id (RFC 9106) at the crate's default parameters
//!   (19 MiB, 2 passes), as a PHC string.

use argon2::Argon2;
use argon2::password_hash::phc::PasswordHash;
use argon2::password_hash::{PasswordHasher, PasswordVerifier};
use base64::Engine;
use base64::engine::general_purpose::URL_SAFE_NO_PAD;
use rand::{Rng, RngCore};
use sha2::{Digest, Sha256};

/// What a user may do. Ordered: every role may do what the roles below it may.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Role {
    /// Reads and exports.
    Viewer,
    /// Also digitizes their own assignments.
    Operator,
    /// Also manages users, tokens of others, studies, trials and calibrations.
    Admin,
}

impl Role {
    /// The name stored in the database and shown in the API.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Viewer => "viewer",
            Role::Operator => "operator",
            Role::Admin => "admin",
        }
    }

    /// Parses a stored or requested role name.
    pub fn parse(s: &str) -> Option<Role> {
        match s {
            "viewer" => Some(Role::Viewer),
            "operator" => Some(Role::Operator),
            "admin" => Some(Role::Admin),
            _ => None,
        }
    }
}

/// The prefix every API token starts with, so that leaked tokens are easy to scan for.
pub const TOKEN_SCHEME: &str = "nodus_";

/// Length of a token's public prefix, in characters of `A–Z a–z 0–9` (47 random bits).
const PREFIX_CHARS: usize = 8;

/// A freshly made API token: the secret to show once, and what to store.
pub struct NewToken {
    /// The whole token, shown to the user once and never stored.
    pub token: String,
    /// The public part, stored and shown in listings.
    pub prefix: String,
    /// SHA-256 of `token`, stored.
    pub sha256: [u8; 32],
}

/// Makes a new random API token.
pub fn new_api_token() -> NewToken {
    // Alphanumeric only, so that the prefix never contains the `_` that separates it.
    let prefix: String = rand::rng()
        .sample_iter(rand::distr::Alphanumeric)
        .take(PREFIX_CHARS)
        .map(char::from)
        .collect();
    let token = format!("{TOKEN_SCHEME}{prefix}_{}", random_b64(32));
    let sha256 = sha256(&token);
    NewToken {
        token,
        prefix,
        sha256,
    }
}

/// A new session: the cookie secret, its hash to store, and the CSRF token.
pub struct NewSession {
    pub secret: String,
    pub sha256: [u8; 32],
    pub csrf_token: String,
}

/// Makes a new random browser session.
pub fn new_session() -> NewSession {
    let secret = random_b64(32);
    let sha256 = sha256(&secret);
    NewSession {
        secret,
        sha256,
        csrf_token: random_b64(24),
    }
}

/// SHA-256 of a token or cookie secret, as stored.
pub fn sha256(secret: &str) -> [u8; 32] {
    Sha256::digest(secret.as_bytes()).into()
}

/// Hashes a password with argon2id and a random salt, as a PHC string.
pub fn hash_password(password: &str) -> anyhow::Result<String> {
    let hash = Argon2::default()
        .hash_password(password.as_bytes())
        .map_err(|e| anyhow::anyhow!("argon2: {e}"))?;
    Ok(hash.to_string())
}

/// Whether `password` matches the stored PHC string. A malformed hash never matches.
pub fn verify_password(password: &str, phc: &str) -> bool {
    match PasswordHash::new(phc) {
        Ok(parsed) => Argon2::default()
            .verify_password(password.as_bytes(), &parsed)
            .is_ok(),
        Err(_) => false,
    }
}

/// `n` random bytes from the thread's CSPRNG, base64url without padding.
fn random_b64(n: usize) -> String {
    let mut bytes = vec![0u8; n];
    rand::rng().fill_bytes(&mut bytes);
    URL_SAFE_NO_PAD.encode(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_have_the_documented_shape() {
        let t = new_api_token();
        assert!(t.token.starts_with("nodus_"));
        assert_eq!(t.prefix.len(), PREFIX_CHARS);
        assert!(t.prefix.chars().all(|c| c.is_ascii_alphanumeric()));
        assert_eq!(t.token.split('_').nth(1), Some(t.prefix.as_str()));
        assert_eq!(t.token.len(), "nodus_".len() + 8 + 1 + 43);
        assert_eq!(sha256(&t.token), t.sha256);
        assert_ne!(new_api_token().token, t.token);
    }

    #[test]
    fn passwords_verify_only_themselves() {
        let h = hash_password("correct horse").unwrap();
        assert!(h.starts_with("$argon2id$"));
        assert!(verify_password("correct horse", &h));
        assert!(!verify_password("correct horsf", &h));
        assert!(!verify_password("correct horse", "not a phc string"));
    }

    #[test]
    fn roles_are_ordered() {
        assert!(Role::Viewer < Role::Operator && Role::Operator < Role::Admin);
        for r in [Role::Viewer, Role::Operator, Role::Admin] {
            assert_eq!(Role::parse(r.as_str()), Some(r));
        }
    }
}
