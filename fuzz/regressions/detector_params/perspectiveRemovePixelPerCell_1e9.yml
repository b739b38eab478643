%YAML:1.0
---
perspectiveRemovePixelPerCell: 1000000000
