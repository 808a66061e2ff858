//! Motion and map tokenization for SMART (k-disks vocabulary, closed-loop matching).
