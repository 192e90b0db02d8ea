//! Rerun logging of rgmp traces.
