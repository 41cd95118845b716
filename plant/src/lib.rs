//! plant (to be written)
