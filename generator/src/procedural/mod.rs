//! Procedural ShapeNet-like objects (in progress).
