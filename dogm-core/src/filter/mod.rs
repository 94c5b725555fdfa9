//! The radar-centric DOGM filter.
