%YAML:1.0
---
adaptiveThreshWinSizeMax: 1023
adaptiveThreshWinSizeStep: 1
