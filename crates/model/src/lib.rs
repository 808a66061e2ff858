//! SMART in Burn (see issue "SMART in Burn"); the model arrives with that work.
