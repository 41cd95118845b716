//! estimator (to be written)
