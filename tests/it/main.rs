//! Black-box tests of the `nodus` binary.
