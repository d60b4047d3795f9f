//! Linear robust analysis with exact delays (placeholder).
