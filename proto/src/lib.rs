//! Wire messages for everything that crosses a Glidepath process boundary.
//!
//! Empty until the training-service issue (issue 4) defines the protobuf schema; nothing
//! here is used yet, and nothing pretends to be.
