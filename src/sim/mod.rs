//! Simulation: a scene renderer with exact ground truth (markers seen through a distorted
//! camera), used by the tests and, later, the localization experiment.
