//! The rig emulator.
