%YAML:1.0
---
nmarkers: 2
markersize: 1000000
maxCorrectionBits: 0
marker_0: "101010101"
marker_1: "110011001"
