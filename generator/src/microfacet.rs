//! Beckmann microfacet distribution (in progress).
