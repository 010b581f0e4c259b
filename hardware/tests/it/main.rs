//! Integration tests of hvs-hardware (client against the emulator).
