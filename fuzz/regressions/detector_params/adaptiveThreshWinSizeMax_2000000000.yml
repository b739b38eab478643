%YAML:1.0
---
adaptiveThreshWinSizeMax: 2000000000
