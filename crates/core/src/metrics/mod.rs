//! WOSAC realism metrics at parity with the official implementation.
