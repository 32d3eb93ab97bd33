//! Textures (in progress).
