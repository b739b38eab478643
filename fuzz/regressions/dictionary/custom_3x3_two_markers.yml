%YAML:1.0
---
nmarkers: 2
markersize: 3
maxCorrectionBits: 0
marker_0: "101010101"
marker_1: "110011001"
