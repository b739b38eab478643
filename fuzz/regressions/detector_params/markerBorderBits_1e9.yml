%YAML:1.0
---
markerBorderBits: 1000000000
