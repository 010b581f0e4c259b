//! End-to-end tests of the whole hvs pipeline live in `tests/`; this library is empty.
