%YAML:1.0
---
adaptiveThreshWinSizeMax: 2047
adaptiveThreshWinSizeStep: 1
