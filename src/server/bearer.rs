//! The bearer token check shared by the API's guard and the page's
//! `GET /api/v1/session`: one parser, so the two cannot disagree on what a
//! right token is.

use axum::http::{HeaderMap, header};

/// The credentials of an `Authorization: Bearer <token>` value; the scheme
/// is case-insensitive (RFC 7235 §2.1), the token is not.
pub fn bearer_token(v: &str) -> Option<&str> {
    let (scheme, token) = v.split_once(' ')?;
    scheme
        .eq_ignore_ascii_case("bearer")
        .then(|| token.trim_start_matches(' '))
}

/// The bearer token `headers` carry, if any.
pub fn given(headers: &HeaderMap) -> Option<&str> {
    headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(bearer_token)
}

/// Whether the bearer token in `headers` is the configured one (always,
/// when none is configured).
pub fn authorized(token: Option<&str>, headers: &HeaderMap) -> bool {
    token.is_none_or(|t| given(headers) == Some(t))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scheme_is_case_insensitive_and_the_token_is_not() {
        assert_eq!(bearer_token("Bearer abc"), Some("abc"));
        assert_eq!(bearer_token("bearer abc"), Some("abc"));
        assert_eq!(bearer_token("BEARER  abc"), Some("abc"));
        assert_eq!(bearer_token("Basic abc"), None);
        let mut h = HeaderMap::new();
        h.insert(header::AUTHORIZATION, "bEaReR s3cret".parse().unwrap());
        assert!(authorized(Some("s3cret"), &h));
        assert!(!authorized(Some("S3CRET"), &h));
        assert!(authorized(None, &HeaderMap::new()));
        assert!(!authorized(Some("s3cret"), &HeaderMap::new()));
    }
}
