//! Request bodies, checked before any action: the body guard (size, time,
//! media type) every route with a body passes through, and the checker of
//! a JSON body against its [`BodySpec`]. The same spec writes the body's
//! JSON Schema into the OpenAPI document ([`BodySpec::schema`]), so what
//! the document promises and what the server accepts cannot drift.
//!
//! Status codes: a body that is not JSON, not an object, lacks a required
//! field, has an unknown one or a value of the wrong JSON type is 400; a
//! value of the right type outside its range, set or pattern is 422 (404
//! for a name that must be one of the configured set, where the spec says
//! so); a body over `http.max_body_bytes` is 413, one that takes longer
//! than `http.body_timeout_ms` 408, one that is not `application/json` 415.
//! Every error has the API's error shape (`{"error", "field"?, "limit"?,
//! "min"?, "max"?, "available"?}`).

use axum::body::{Body, Bytes};
use axum::extract::{Request, State};
use axum::http::{StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use futures_util::StreamExt;
use serde_json::{Map, Value, json};
use std::time::Duration;

/// What a JSON value of one field may be.
#[derive(Debug, Clone, PartialEq)]
pub enum Kind {
    /// A JSON number (never `null`) in the range; `None` for an open end.
    Number {
        /// Lowest value and whether it is excluded.
        min: Option<(f64, bool)>,
        /// Highest value and whether it is excluded.
        max: Option<(f64, bool)>,
    },
    /// A string from a fixed set; a value outside it is answered with
    /// `unknown` (422, or 404 for a configured name such as a profile).
    OneOf {
        /// The accepted values.
        values: Vec<String>,
        /// Status of a value outside the set.
        unknown: StatusCode,
    },
    /// One plain file name: 1 to `max_len` characters from
    /// `[A-Za-z0-9._-]`, not starting with a dot (no separators, no NUL,
    /// no `..`).
    FileName {
        /// Longest name accepted (characters).
        max_len: usize,
    },
}

/// One field of a JSON object body.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    /// Its key.
    pub name: &'static str,
    /// Whether the body must have it.
    pub required: bool,
    /// What its value may be.
    pub kind: Kind,
    /// Unit and meaning, for the document.
    pub description: String,
    /// The config key a range comes from (e.g. `limits.quad_max_n`), named
    /// in a 422 as `limit`.
    pub limit_min: Option<&'static str>,
    /// The config key of the upper end of the range, if it comes from one.
    pub limit_max: Option<&'static str>,
}

impl Field {
    /// A field of `kind` described by `description`, from no config key.
    pub fn new(name: &'static str, required: bool, kind: Kind, description: impl Into<String>) -> Self {
        Field {
            name,
            required,
            kind,
            description: description.into(),
            limit_min: None,
            limit_max: None,
        }
    }

    /// The same with the config keys its range's ends come from.
    pub fn limits(mut self, min: Option<&'static str>, max: Option<&'static str>) -> Self {
        self.limit_min = min;
        self.limit_max = max;
        self
    }
}

/// The fields of one object shape (no other key is accepted).
#[derive(Debug, Clone, PartialEq)]
pub struct Shape {
    /// Its fields, in document order.
    pub fields: Vec<Field>,
}

/// What a request body must be.
#[derive(Debug, Clone, PartialEq)]
pub enum BodySpec {
    /// A JSON object of this shape.
    Object(Shape),
    /// A JSON object whose string field `tag` selects one of the shapes
    /// (each shape lists `tag` itself, with its one value), e.g. a fault
    /// injection whose `kind` sets the range of its `magnitude`.
    Tagged {
        /// The selecting field.
        tag: &'static str,
        /// Each tag value and the shape it selects.
        variants: Vec<(String, Shape)>,
    },
}

/// A body that failed its spec: the status and the error document.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyError {
    /// 400, 404 or 422 (see the module doc).
    pub status: StatusCode,
    /// The error document (`{"error": …, "field"?: …, …}`).
    pub body: Value,
}

impl BodyError {
    fn new(status: StatusCode, field: Option<&str>, message: String) -> Self {
        let mut body = json!({ "error": message });
        if let Some(f) = field {
            body["field"] = json!(f);
        }
        BodyError { status, body }
    }
}

impl IntoResponse for BodyError {
    fn into_response(self) -> Response {
        (self.status, axum::Json(self.body)).into_response()
    }
}

fn fmt_bound(v: f64) -> String {
    format!("{v}")
}

impl Shape {
    fn check(&self, obj: &Map<String, Value>, what: &str) -> Result<(), BodyError> {
        if let Some(k) = obj.keys().find(|k| !self.fields.iter().any(|f| f.name == k.as_str())) {
            let known: Vec<&str> = self.fields.iter().map(|f| f.name).collect();
            return Err(BodyError::new(
                StatusCode::BAD_REQUEST,
                Some(k),
                format!("{what}: unknown field {k:?}; the fields are {known:?}"),
            ));
        }
        for f in &self.fields {
            match obj.get(f.name) {
                None if f.required => {
                    return Err(BodyError::new(
                        StatusCode::BAD_REQUEST,
                        Some(f.name),
                        format!("{what}: missing field {:?}", f.name),
                    ));
                }
                None => {}
                Some(v) => f.check(v, what)?,
            }
        }
        Ok(())
    }

    fn schema(&self) -> Value {
        let mut props = Map::new();
        for f in &self.fields {
            props.insert(f.name.to_string(), f.schema());
        }
        let required: Vec<&str> = self.fields.iter().filter(|f| f.required).map(|f| f.name).collect();
        let mut s = json!({"type": "object", "additionalProperties": false, "properties": props});
        if !required.is_empty() {
            s["required"] = json!(required);
        }
        s
    }
}

impl Field {
    fn check(&self, v: &Value, what: &str) -> Result<(), BodyError> {
        let name = self.name;
        let wrong_type = |ty: &str| {
            BodyError::new(
                StatusCode::BAD_REQUEST,
                Some(name),
                format!("{what}: {name} must be {ty}, not {v}"),
            )
        };
        match &self.kind {
            Kind::Number { min, max } => {
                let x = v.as_f64().ok_or_else(|| wrong_type("a number"))?;
                let below = min.is_some_and(|(m, excl)| if excl { x <= m } else { x < m });
                let above = max.is_some_and(|(m, excl)| if excl { x >= m } else { x > m });
                if below || above {
                    let range = format!(
                        "{}{}, {}{}",
                        match min {
                            Some((_, true)) => "(",
                            _ => "[",
                        },
                        min.map_or("-inf".to_string(), |(m, _)| fmt_bound(m)),
                        max.map_or("inf".to_string(), |(m, _)| fmt_bound(m)),
                        match max {
                            Some((_, true)) => ")",
                            _ => "]",
                        },
                    );
                    let limit = if below { self.limit_min } else { self.limit_max };
                    let mut e = BodyError::new(
                        StatusCode::UNPROCESSABLE_ENTITY,
                        Some(name),
                        format!(
                            "{what}: {name} = {x} is outside {range}{}",
                            limit.map_or(String::new(), |l| format!(" ({l})"))
                        ),
                    );
                    if let Some(l) = limit {
                        e.body["limit"] = json!(l);
                    }
                    if let Some((m, _)) = min {
                        e.body["min"] = json!(m);
                    }
                    if let Some((m, _)) = max {
                        e.body["max"] = json!(m);
                    }
                    return Err(e);
                }
            }
            Kind::OneOf { values, unknown } => {
                let s = v.as_str().ok_or_else(|| wrong_type("a string"))?;
                if !values.iter().any(|x| x == s) {
                    let mut e = BodyError::new(
                        *unknown,
                        Some(name),
                        format!("{what}: {name} = {s:?} is not one of {values:?}"),
                    );
                    e.body["available"] = json!(values);
                    return Err(e);
                }
            }
            Kind::FileName { max_len } => {
                let s = v.as_str().ok_or_else(|| wrong_type("a string"))?;
                if !plain_file_name(s, *max_len) {
                    let mut e = BodyError::new(
                        StatusCode::UNPROCESSABLE_ENTITY,
                        Some(name),
                        format!(
                            "{what}: {name} = {s:?} must be one plain file name: 1–{max_len} characters of \
                             A-Z a-z 0-9 . _ -, not starting with a dot"
                        ),
                    );
                    e.body["max"] = json!(max_len);
                    return Err(e);
                }
            }
        }
        Ok(())
    }

    fn schema(&self) -> Value {
        let mut s = match &self.kind {
            Kind::Number { min, max } => {
                let mut s = json!({"type": "number"});
                match min {
                    Some((m, false)) => s["minimum"] = json!(m),
                    Some((m, true)) => s["exclusiveMinimum"] = json!(m),
                    None => {}
                }
                match max {
                    Some((m, false)) => s["maximum"] = json!(m),
                    Some((m, true)) => s["exclusiveMaximum"] = json!(m),
                    None => {}
                }
                s
            }
            Kind::OneOf { values, .. } => json!({"type": "string", "enum": values}),
            Kind::FileName { max_len } => json!({
                "type": "string", "minLength": 1, "maxLength": max_len,
                "pattern": FILE_NAME_PATTERN,
            }),
        };
        s["description"] = json!(self.description);
        s
    }
}

/// The pattern of [`Kind::FileName`] in the document (ECMA-262 regex).
pub const FILE_NAME_PATTERN: &str = "^[A-Za-z0-9_-][A-Za-z0-9._-]*$";

/// Whether `s` is one plain file name of at most `max_len` characters (see
/// [`Kind::FileName`]).
pub fn plain_file_name(s: &str, max_len: usize) -> bool {
    let ok = |c: char| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-');
    !s.is_empty() && s.len() <= max_len && !s.starts_with('.') && s.chars().all(ok)
}

impl BodySpec {
    /// Check `body` (raw bytes, already size- and type-checked by
    /// [`guard_body`]) against the spec; `what` names the body in messages
    /// (e.g. `PUT /api/v1/setpoint body {"quad_force_n": number}`).
    /// Returns the parsed object.
    pub fn check(&self, body: &[u8], what: &str) -> Result<Value, BodyError> {
        if body.iter().all(u8::is_ascii_whitespace) {
            return Err(BodyError::new(
                StatusCode::BAD_REQUEST,
                self.first_required(),
                format!("{what}: a JSON object is required, the body is empty"),
            ));
        }
        let v: Value = serde_json::from_slice(body).map_err(|e| {
            BodyError::new(
                StatusCode::BAD_REQUEST,
                self.first_required(),
                format!("{what}: not JSON: {e}"),
            )
        })?;
        let Value::Object(obj) = &v else {
            return Err(BodyError::new(
                StatusCode::BAD_REQUEST,
                self.first_required(),
                format!("{what}: must be a JSON object, not {v}"),
            ));
        };
        match self {
            BodySpec::Object(shape) => shape.check(obj, what)?,
            BodySpec::Tagged { tag, variants } => {
                let t = match obj.get(*tag) {
                    None => {
                        return Err(BodyError::new(
                            StatusCode::BAD_REQUEST,
                            Some(tag),
                            format!("{what}: missing field {tag:?}"),
                        ));
                    }
                    Some(t) => t.as_str().ok_or_else(|| {
                        BodyError::new(
                            StatusCode::BAD_REQUEST,
                            Some(tag),
                            format!("{what}: {tag} must be a string, not {t}"),
                        )
                    })?,
                };
                let Some((_, shape)) = variants.iter().find(|(name, _)| name == t) else {
                    let available: Vec<&str> = variants.iter().map(|(n, _)| n.as_str()).collect();
                    let mut e = BodyError::new(
                        StatusCode::UNPROCESSABLE_ENTITY,
                        Some(tag),
                        format!("{what}: unknown {tag} {t:?}"),
                    );
                    e.body["available"] = json!(available);
                    return Err(e);
                };
                shape.check(obj, &format!("{what} ({tag} {t})"))?;
            }
        }
        Ok(v)
    }

    /// Check `body` and deserialize it as `T` (a type of the same shape).
    pub fn parse<T: serde::de::DeserializeOwned>(&self, body: &[u8], what: &str) -> Result<T, BodyError> {
        let v = self.check(body, what)?;
        serde_json::from_value(v).map_err(|e| BodyError::new(StatusCode::BAD_REQUEST, None, format!("{what}: {e}")))
    }

    fn first_required(&self) -> Option<&'static str> {
        match self {
            BodySpec::Object(s) => s.fields.iter().find(|f| f.required).map(|f| f.name),
            BodySpec::Tagged { tag, .. } => Some(tag),
        }
    }

    /// The JSON Schema of the body, as the OpenAPI document shows it.
    pub fn schema(&self) -> Value {
        match self {
            BodySpec::Object(s) => s.schema(),
            BodySpec::Tagged { tag, variants } => json!({
                "type": "object",
                "required": [tag],
                "oneOf": variants.iter().map(|(_, s)| s.schema()).collect::<Vec<_>>(),
            }),
        }
    }
}

/// Size and time a request body may take (`http.max_body_bytes`,
/// `http.body_timeout_ms`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BodyLimits {
    /// Largest body accepted (bytes).
    pub max_bytes: usize,
    /// Longest the whole body may take to arrive.
    pub timeout: Duration,
}

/// An error in the API's error shape; `close` asks the client to close the
/// connection (the rest of its body is not read).
pub fn error_response(code: StatusCode, message: String, close: bool) -> Response {
    let mut r = (code, axum::Json(json!({ "error": message }))).into_response();
    if close {
        r.headers_mut()
            .insert(header::CONNECTION, header::HeaderValue::from_static("close"));
    }
    r
}

/// Whether a `content-type` value is JSON (`application/json`, with or
/// without parameters).
pub fn is_json(content_type: Option<&header::HeaderValue>) -> bool {
    content_type
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .is_some_and(|m| m.trim().eq_ignore_ascii_case("application/json"))
}

/// Middleware: read the whole body within the limits before the handler
/// runs (413 beyond `max_bytes`, 408 beyond `timeout`, both closing the
/// connection), and refuse a non-empty body that is not JSON (415).
pub async fn guard_body(State(limits): State<BodyLimits>, req: Request, next: Next) -> Response {
    let (parts, body) = req.into_parts();
    let too_large = || {
        error_response(
            StatusCode::PAYLOAD_TOO_LARGE,
            format!(
                "the request body exceeds {} bytes (http.max_body_bytes)",
                limits.max_bytes
            ),
            true,
        )
    };
    let declared = parts
        .headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    if declared.is_some_and(|n| n > limits.max_bytes as u64) {
        return too_large();
    }
    let read = async {
        let mut buf = Vec::new();
        let mut stream = body.into_data_stream();
        while let Some(chunk) = stream.next().await {
            let chunk = chunk.map_err(|e| Some(e.to_string()))?;
            if buf.len() + chunk.len() > limits.max_bytes {
                return Err(None::<String>);
            }
            buf.extend_from_slice(&chunk);
        }
        Ok(buf)
    };
    let bytes = match tokio::time::timeout(limits.timeout, read).await {
        Err(_) => {
            return error_response(
                StatusCode::REQUEST_TIMEOUT,
                format!(
                    "the request body did not arrive within {} ms (http.body_timeout_ms)",
                    limits.timeout.as_millis()
                ),
                true,
            );
        }
        Ok(Err(None)) => return too_large(),
        Ok(Err(Some(e))) => {
            return error_response(StatusCode::BAD_REQUEST, format!("reading the request body: {e}"), true);
        }
        Ok(Ok(b)) => b,
    };
    if !bytes.is_empty() && !is_json(parts.headers.get(header::CONTENT_TYPE)) {
        let got = parts
            .headers
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("none");
        return error_response(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            format!("a request body must be application/json (content-type: {got})"),
            false,
        );
    }
    next.run(Request::from_parts(parts, Body::from(Bytes::from(bytes))))
        .await
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> BodySpec {
        BodySpec::Object(Shape {
            fields: vec![
                Field::new(
                    "f",
                    true,
                    Kind::Number {
                        min: Some((0.0, false)),
                        max: Some((10.0, false)),
                    },
                    "N",
                )
                .limits(Some("limits.lo"), Some("limits.hi")),
                Field::new("out", false, Kind::FileName { max_len: 8 }, "file"),
            ],
        })
    }

    #[test]
    fn shapes_types_and_ranges_get_their_codes() {
        let s = spec();
        assert!(s.check(br#"{"f": 3}"#, "b").is_ok());
        for (body, code) in [
            (&b"[3]"[..], 400),
            (b"", 400),
            (b"{", 400),
            (br#"{"f": null}"#, 400),
            (br#"{"f": "3"}"#, 400),
            (br#"{}"#, 400),
            (br#"{"f": 1, "g": 2}"#, 400),
            (br#"{"f": 11}"#, 422),
            (br#"{"f": 1, "out": "a/b"}"#, 422),
            (br#"{"f": 1, "out": "a\u0000b"}"#, 422),
            (br#"{"f": 1, "out": ".."}"#, 422),
            (br#"{"f": 1, "out": "123456789"}"#, 422),
            (br#"{"f": 1, "out": ""}"#, 422),
        ] {
            let e = s.check(body, "b").unwrap_err();
            assert_eq!(e.status.as_u16(), code, "{}: {}", String::from_utf8_lossy(body), e.body);
        }
        let e = s.check(br#"{"f": -1}"#, "b").unwrap_err();
        assert_eq!(e.body["limit"], "limits.lo");
        assert_eq!(e.body["field"], "f");
        assert_eq!(e.body["min"], 0.0);
    }

    #[test]
    fn the_schema_says_what_the_checker_checks() {
        let s = spec().schema();
        assert_eq!(s["required"], json!(["f"]));
        assert_eq!(s["additionalProperties"], false);
        assert_eq!(s["properties"]["f"]["minimum"], 0.0);
        assert_eq!(s["properties"]["f"]["maximum"], 10.0);
        assert_eq!(s["properties"]["out"]["maxLength"], 8);
        assert_eq!(s["properties"]["out"]["pattern"], FILE_NAME_PATTERN);
    }

    #[test]
    fn a_tagged_body_takes_the_ranges_of_its_tag() {
        let shape = |max: f64, k: &str| Shape {
            fields: vec![
                Field::new(
                    "kind",
                    true,
                    Kind::OneOf {
                        values: vec![k.to_string()],
                        unknown: StatusCode::UNPROCESSABLE_ENTITY,
                    },
                    "",
                ),
                Field::new(
                    "m",
                    false,
                    Kind::Number {
                        min: Some((0.0, true)),
                        max: Some((max, false)),
                    },
                    "",
                ),
            ],
        };
        let s = BodySpec::Tagged {
            tag: "kind",
            variants: vec![("a".into(), shape(1.0, "a")), ("b".into(), shape(5.0, "b"))],
        };
        assert!(s.check(br#"{"kind": "b", "m": 4}"#, "x").is_ok());
        assert_eq!(
            s.check(br#"{"kind": "a", "m": 4}"#, "x").unwrap_err().status.as_u16(),
            422
        );
        assert_eq!(
            s.check(br#"{"kind": "a", "m": 0}"#, "x").unwrap_err().status.as_u16(),
            422
        );
        assert_eq!(
            s.check(br#"{"kind": "c"}"#, "x").unwrap_err().body["available"],
            json!(["a", "b"])
        );
        assert_eq!(s.check(br#"{"m": 1}"#, "x").unwrap_err().status.as_u16(), 400);
        assert_eq!(s.schema()["oneOf"].as_array().unwrap().len(), 2);
    }

    #[test]
    fn plain_file_names() {
        assert!(plain_file_name("sim-30.toml", 64));
        for bad in ["", ".hidden", "a/b", "a\\b", "a\0b", "..", "é"] {
            assert!(!plain_file_name(bad, 64), "{bad:?}");
        }
        assert!(!plain_file_name(&"a".repeat(65), 64));
    }
}
