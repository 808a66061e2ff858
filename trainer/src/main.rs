//! stopgo command line.
fn main() {}
