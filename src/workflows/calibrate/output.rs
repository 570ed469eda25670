//! The files a calibration writes.
