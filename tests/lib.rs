//! Cross-crate validation tests live beside this file, one target per subject.
