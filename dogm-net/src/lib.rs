//! dogm-net
