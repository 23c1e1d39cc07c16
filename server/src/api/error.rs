//! [`ApiError`]: what answers a message that could not be read or applied, naming the field.

use twill_proto::v1 as pb;

use pb::ErrorCode;

/// A refusal: the code, the field to blame (dotted path, may be empty) and
/// what was wrong.
#[derive(Clone, Debug, PartialEq)]
pub struct ApiError {
    pub code: ErrorCode,
    pub field: String,
    pub message: String,
}

impl ApiError {
    pub fn new(code: ErrorCode, field: impl Into<String>, message: impl Into<String>) -> ApiError {
        ApiError {
            code,
            field: field.into(),
            message: message.into(),
        }
    }

    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::InvalidArgument, field, message)
    }

    pub fn range(field: impl Into<String>, message: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::OutOfRange, field, message)
    }

    pub fn missing(field: impl Into<String>) -> ApiError {
        let field = field.into();
        let message = format!("{field} is required");
        ApiError::new(ErrorCode::Missing, field, message)
    }

    pub fn not_found(field: impl Into<String>, message: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::NotFound, field, message)
    }

    pub fn to_proto(&self, seq: u32) -> pb::Error {
        pb::Error {
            seq,
            code: self.code as i32,
            field: self.field.clone(),
            message: self.message.clone(),
        }
    }
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.code)?;
        if !self.field.is_empty() {
            write!(f, " {}", self.field)?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for ApiError {}

impl From<twill_sim::CommandError> for ApiError {
    fn from(e: twill_sim::CommandError) -> ApiError {
        use twill_sim::CommandError as E;
        let message = e.to_string();
        match e {
            E::PointOutOfRange { .. } => ApiError::range("s,t", message),
            E::LinkOutOfRange { .. } => ApiError::range("links", message),
            E::Absent { field, .. } => ApiError::range(field, message),
            E::NotFinite { field } => ApiError::invalid(field, message),
            E::OutOfRange { field, .. } => ApiError::range(field, message),
            E::UnknownPin(_) => ApiError::not_found("pin_id", message),
            E::CutTooShort => ApiError::invalid("cut.points", message),
            E::CutTooCostly { .. } => {
                ApiError::new(ErrorCode::LimitExceeded, "tear.cut.points", message)
            }
            E::StateMismatch(_) | E::Unsupported(_) => {
                ApiError::new(ErrorCode::FailedPrecondition, "", message)
            }
            E::Spec(s) => ApiError::invalid(s.field, s.message),
        }
    }
}

impl From<twill_sim::SpecError> for ApiError {
    fn from(e: twill_sim::SpecError) -> ApiError {
        ApiError::invalid(e.field, e.message)
    }
}

pub type ApiResult<T> = Result<T, ApiError>;
