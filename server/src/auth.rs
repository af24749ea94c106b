//! Who is asking: a bearer token names a tenant, and a tenant sees only its own jobs (another
//! tenant's job answers 404, not 403). With `--auth off` (loopback only) every request is the
//! `local` tenant.

use crate::AppState;
use crate::error::ApiError;
use axum::extract::FromRequestParts;
use axum::http::request::Parts;

/// Whether requests need a token.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AuthMode {
    Required,
    Off,
}

/// The tenant every request belongs to when authentication is off.
pub const LOCAL_TENANT: &str = "local";

/// The requesting tenant, taken from `Authorization: Bearer <token>`.
#[derive(Debug, Clone)]
pub struct Tenant(pub String);

impl FromRequestParts<AppState> for Tenant {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, Self::Rejection> {
        if state.auth == AuthMode::Off {
            return Ok(Tenant(LOCAL_TENANT.into()));
        }
        let header = parts.headers.get(axum::http::header::AUTHORIZATION).and_then(|v| v.to_str().ok());
        let bearer =
            header.and_then(|h| h.strip_prefix("Bearer ").or_else(|| h.strip_prefix("bearer "))).map(str::trim);
        // Browsers cannot put a bearer token on a websocket or a download link: for reads
        // (GET only, so a forged cross-site form cannot change anything) the page's
        // `scanforge_token` cookie stands in.
        let cookie = (parts.method == axum::http::Method::GET).then(|| cookie_token(&parts.headers)).flatten();
        let token = bearer.or(cookie.as_deref()).ok_or_else(|| {
            ApiError::Unauthorized(
                "this server needs `Authorization: Bearer <token>` (see `scanforge token create`)".into(),
            )
        })?;
        match state.tokens.tenant_of(token).await? {
            Some(tenant) => Ok(Tenant(tenant)),
            None => Err(ApiError::Unauthorized("the token is unknown or revoked".into())),
        }
    }
}

fn cookie_token(headers: &axum::http::HeaderMap) -> Option<String> {
    headers
        .get_all(axum::http::header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .find_map(|kv| kv.trim().strip_prefix("scanforge_token=").map(str::to_string))
}
