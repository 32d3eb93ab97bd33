//! BSDF (in progress).
