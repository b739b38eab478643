//! Unit tests of the three formats: bad input (each message names the file and the problem)
//! and in-memory round trips.
use super::*;
