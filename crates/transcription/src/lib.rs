//! Direct transcription of optimal-control problems into sparse NLPs.

pub mod nlp;

pub use nlp::Nlp;
